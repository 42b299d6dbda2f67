//! Prints every facing candidate's figures for one identity and pose (what `--facing auto` chooses
//! from), to see how clearly a model separates them:
//!
//!     cargo run --release -p npt-runtime --example facing_scores -- IDENTITY POSE [WEIGHTS]

use npt_core::facing::{choose_facing, score_facings};
use npt_core::transfer::TransferOptions;
use npt_geom::facing::FacingChoice;
use npt_mesh::load_mesh;
use npt_mesh::UpAxis;
use npt_runtime::{load_weights, open_backend, BackendKind};
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let [identity, pose, rest @ ..] = args.as_slice() else {
        return Err("usage: facing_scores IDENTITY POSE [WEIGHTS]".into());
    };
    let weights = load_weights(rest.first().map(PathBuf::as_path), None)?;
    let mut backend = open_backend(BackendKind::Cpu, None, &weights.weights.network, None)?;
    let id = load_mesh(identity)?;
    let po = load_mesh(pose)?;
    let opts = TransferOptions {
        identity_up: UpAxis::of_file(identity),
        pose_up: UpAxis::of_file(pose),
        ..TransferOptions::default()
    };
    let (auto, tris) = (FacingChoice::Auto, &id.triangles);
    let all = score_facings(
        backend.as_mut(),
        &id.positions,
        tris,
        &po.positions,
        &opts,
        auto,
        auto,
    )?;
    println!("{}", weights.path.display());
    println!("identity  pose  edge distortion  identity self  pose distance  pose self");
    for f in &all {
        println!(
            "{:>8}  {:>4}  {:>15}  {:13.6}  {:>13}  {:9.6}",
            f.identity.name(),
            f.pose.name(),
            f.edge_distortion.map_or("-".into(), |d| format!("{d:.4}")),
            f.identity_self,
            f.pose_distance.map_or("-".into(), |d| format!("{d:.5}")),
            f.pose_self
        );
    }
    match choose_facing(&all, auto, auto) {
        Some(found) => println!("chosen: identity {}, pose {}", found.identity, found.pose),
        None => println!("no candidate could be scored"),
    }
    Ok(())
}

//! Calibrates the network route's facing margins on the kit: for benchmark pairs with the pose
//! file turned each quarter way (the identity as the kit has it, facing +z), the candidates' scores
//! as `npt_core::facing::choose_facing` compares them. Per line: pair, set, the pose's true turn,
//! the pose-score ratio (true turn / convention +z), the best wrong pose turn's ratio (best wrong /
//! true), and the identity's best wrong ratio (best wrong turn / +z).
//!
//!     cargo run --release -p npt-cli --example facing_margins -- [EVERY]

use glam::Vec3;
use npt_body::Kit;
use npt_core::facing::{score_facings, FacingFound};
use npt_core::transfer::TransferOptions;
use npt_geom::facing::{quarter_turns, Facing, FacingChoice};
use npt_runtime::{load_weights, open_backend, BackendKind};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let every: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let kit = Kit::load(std::path::Path::new("assets/kit/anny_kit.safetensors"))?;
    let w = load_weights(None, None)?;
    let mut be = open_backend(BackendKind::Cpu, None, &w.weights.network, None)?;
    let tris = kit.triangles();
    let opts = TransferOptions::reference();
    println!("pair set turn pose_true_over_conv pose_wrong_over_true identity_wrong_over_conv");
    for (k, pair) in kit.benchmark().iter().enumerate().step_by(every) {
        let m = kit.pair_meshes(pair)?;
        let turns: u8 = std::env::var("TURNS")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(4);
        for t in 0..turns {
            // The pose file turned so that it faces the candidate with `t` turns.
            let turned: Vec<Vec3> = m
                .pose
                .positions
                .iter()
                .map(|&p| quarter_turns(p, (4 - t) % 4))
                .collect();
            let truth = Facing::ALL
                .into_iter()
                .find(|f| f.turns() == t)
                .ok_or("turn")?;
            let auto = FacingChoice::Auto;
            let s = score_facings(
                be.as_mut(),
                &m.identity.positions,
                tris,
                &turned,
                &opts,
                auto,
                auto,
            )?;
            let of_id = |f: Facing| -> Vec<FacingFound> {
                s.iter().copied().filter(|x| x.identity == f).collect()
            };
            let plus = of_id(Facing::PlusZ);
            let pose_score = |p: Facing| {
                plus.iter()
                    .find(|x| x.pose == p)
                    .map_or(f64::INFINITY, FacingFound::pose_score)
            };
            let wrong_pose = Facing::ALL
                .into_iter()
                .filter(|&f| f != truth)
                .map(pose_score)
                .fold(f64::INFINITY, f64::min);
            let id_score = |f: Facing| {
                let v = of_id(f);
                v.iter().map(FacingFound::identity_score).sum::<f64>() / v.len().max(1) as f64
            };
            let wrong_id = [Facing::MinusZ, Facing::PlusX, Facing::MinusX]
                .into_iter()
                .map(id_score)
                .fold(f64::INFINITY, f64::min);
            println!(
                "{k} {} {t} {:.3} {:.3} {:.3}",
                pair.set.as_str(),
                pose_score(truth) / pose_score(Facing::PlusZ),
                wrong_pose / pose_score(truth),
                wrong_id / id_score(Facing::PlusZ)
            );
        }
    }
    Ok(())
}

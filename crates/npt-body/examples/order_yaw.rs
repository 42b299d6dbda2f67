//! Prints the robust vertex-order yaw fit (`npt_geom::facing::yaw_by_order`) for every benchmark
//! pair of the kit, with the pose turned each quarter way: how clearly the fit names the turn.
//!
//!     cargo run --release -p npt-body --example order_yaw -- [KIT]

use glam::Vec3;
use npt_body::Kit;
use npt_geom::facing::{quarter_turns, yaw_by_order_with};
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args_os().nth(1).map_or_else(
        || PathBuf::from("assets/kit/anny_kit.safetensors"),
        PathBuf::from,
    );
    let kit = Kit::load(&path)?;
    let width: f32 = std::env::var("WIDTH")
        .ok()
        .and_then(|w| w.parse().ok())
        .unwrap_or(0.05);
    let only0 = std::env::var("ONLY0").is_ok();
    let centred = |p: &[Vec3]| -> Vec<Vec3> {
        let (lo, hi) = p
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(a, b), q| {
                (a.min(*q), b.max(*q))
            });
        let c = (lo + hi) * 0.5;
        p.iter().map(|q| *q - c).collect()
    };
    println!("pair set turns yaw_deg found_turns ratio decided");
    for (k, pair) in kit.benchmark().iter().enumerate() {
        let m = kit.pair_meshes(pair)?;
        let id = centred(&m.identity.positions);
        let pose = centred(&m.pose.positions);
        for t in 0..if only0 { 1 } else { 4u8 } {
            // The pose file turned by -t quarter turns: t turns bring it back.
            let turned: Vec<Vec3> = pose
                .iter()
                .map(|&p| quarter_turns(p, (4 - t) % 4))
                .collect();
            let f = yaw_by_order_with(&id, &turned, kit.triangles(), width).ok_or("no fit")?;
            println!(
                "{k} {} {t} {:.1} {} {:.3} {}",
                pair.set.as_str(),
                f.yaw_deg,
                f.turns,
                f.ratio,
                f.decided()
            );
        }
    }
    Ok(())
}

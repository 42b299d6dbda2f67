//! Deformation Transfer on the body kit's benchmark: the first pairs of each set (8 unless told),
//! PMD × 1e-4 (`npt_core::metrics::pmd`: both meshes centred on their bounding-box centres) and
//! timings.
//!
//! `cargo run --release -p npt-dt --example dt_kit [kit] [pairs per set]`
//!
//! DT roles for a pair: S0 = the third mesh (pose identity in the identity pose), S1 = the pose
//! mesh, T0 = the identity mesh; the result is compared with the identity in the pose. Two
//! variants run: plain Sumner (default options: errors on degenerate triangles) and one that skips
//! slivers of quality <= `SLIVER_TOLERANCE` in T0 and S0.

use std::path::PathBuf;
use std::time::Instant;

use glam::Vec3;
use npt_body::{BenchmarkSet, Kit};
use npt_dt::{DeformationTransfer, DtError, Options, SLIVER_TOLERANCE};

/// PMD × 1e-4, `None` when the transfer failed (it prints why).
fn score(result: Result<Vec<Vec3>, DtError>, gt: &[Vec3]) -> Option<f64> {
    match result {
        Ok(t1) => npt_core::metrics::pmd(&t1, gt).map(|p| p * 1e4),
        Err(e) => {
            println!("    DT failed: {e}");
            None
        }
    }
}

fn fmt(v: Option<f64>) -> String {
    v.map_or_else(|| "failed".into(), |v| format!("{v:.3}"))
}

#[derive(Default)]
struct Mean {
    sum: f64,
    count: usize,
}

impl Mean {
    fn add(&mut self, v: Option<f64>) {
        if let Some(v) = v {
            self.sum += v;
            self.count += 1;
        }
    }

    fn get(&self) -> f64 {
        self.sum / self.count.max(1) as f64
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args.next().map_or_else(
        || PathBuf::from("assets/kit/anny_kit.safetensors"),
        PathBuf::from,
    );
    let per_set: usize = args.next().map_or(Ok(8), |s| s.parse())?;
    let kit = Kit::load(&path)?;
    let triangles = kit.triangles();
    println!(
        "kit: {} vertices, {} triangles",
        kit.vertex_count(),
        triangles.len()
    );

    let (mut t_new, mut t_transfer, mut t_skip) =
        (Mean::default(), Mean::default(), Mean::default());
    for set in BenchmarkSet::ALL {
        let pairs: Vec<_> = kit
            .benchmark()
            .iter()
            .filter(|p| p.set == set)
            .take(per_set)
            .collect();
        let (mut plain, mut skip, mut rest) = (Mean::default(), Mean::default(), Mean::default());
        println!("[{}]", set.as_str());
        for pair in &pairs {
            let (third_identity, third_pose) = pair.third_mesh();
            let s0 = kit.posed(third_identity, third_pose)?.positions;
            let s1 = kit.posed(pair.pose_identity, pair.pose)?.positions;
            let t0 = kit.posed(pair.identity, pair.identity_pose)?.positions;
            let (gt_identity, gt_pose) = pair.ground_truth();
            let gt = kit.posed(gt_identity, gt_pose)?.positions;

            let t = Instant::now();
            let dt = DeformationTransfer::new(triangles, &t0);
            t_new.add(Some(t.elapsed().as_secs_f64()));
            let t = Instant::now();
            let pmd_plain = score(dt.and_then(|dt| dt.transfer(&s0, &s1)), &gt);
            t_transfer.add(Some(t.elapsed().as_secs_f64()));

            let dt =
                DeformationTransfer::with_options(triangles, &t0, Options::skip(SLIVER_TOLERANCE))?;
            let t = Instant::now();
            let out = dt.transfer_detailed(&s0, &s1)?;
            t_skip.add(Some(t.elapsed().as_secs_f64()));
            let pmd_skip = npt_core::metrics::pmd(&out.positions, &gt).map(|p| p * 1e4);

            // The identity mesh left in its pose, for scale: what doing nothing would score.
            let pmd_rest = npt_core::metrics::pmd(&t0, &gt).map(|p| p * 1e4);
            plain.add(pmd_plain);
            skip.add(pmd_skip);
            rest.add(pmd_rest);
            println!(
                "  identity {:>3} pose {:<16} PMD x1e-4: DT {:>9}  DT-skip {:>7} (skipped {} T0, {} S0)  untransferred {:>8}",
                pair.identity,
                format!("{}#{}", pair.pose.set.as_str(), pair.pose.index),
                fmt(pmd_plain),
                fmt(pmd_skip),
                dt.skipped_target().len(),
                out.skipped_source.len(),
                fmt(pmd_rest),
            );
        }
        println!(
            "  mean PMD x1e-4 over {} pairs: DT {:.3} ({} ok)  DT-skip {:.3}  untransferred {:.3}",
            pairs.len(),
            plain.get(),
            plain.count,
            skip.get(),
            rest.get()
        );
    }
    println!(
        "mean time: new (assembly + Cholesky) {:.1} ms, transfer {:.1} ms, DT-skip transfer {:.1} ms (re-factors when S0 has slivers)",
        t_new.get() * 1e3,
        t_transfer.get() * 1e3,
        t_skip.get() * 1e3
    );
    Ok(())
}

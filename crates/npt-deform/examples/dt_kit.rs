//! Deformation Transfer on the body kit's benchmark: the first pairs of each set (8 unless told),
//! PMD × 1e-4 (`npt_geom::metrics::pmd`: both meshes centred on their bounding-box centres) and
//! timings.
//!
//! `cargo run --release -p npt-deform --example dt_kit [kit] [pairs per set]`
//!
//! DT roles for a pair: S0 = the third mesh (pose identity in the identity pose), S1 = the pose
//! mesh, T0 = the identity mesh; the result is compared with the identity in the pose. Two
//! variants run: plain Sumner (default options: errors on degenerate triangles) and one that skips
//! slivers of quality <= `SLIVER_TOLERANCE` in T0 and S0.

use std::path::PathBuf;
use std::time::Instant;

use glam::Vec3;
use npt_body::{BenchmarkSet, Kit, Score};
use npt_deform::dt::{DeformationTransfer, DtError, Options, SLIVER_TOLERANCE};

/// Scores one result into `into` (a failed transfer counts as a failure and prints why); returns
/// this pair's PMD × 1e-4 for the per-pair line.
fn score(
    into: &mut Score,
    result: Result<Vec<Vec3>, DtError>,
    gt: &[Vec3],
) -> Result<Option<f64>, Box<dyn std::error::Error>> {
    match result {
        Ok(t1) => {
            let mut one = Score::default();
            one.add(&t1, gt)?;
            into.add(&t1, gt)?;
            Ok(one.pmd_e4())
        }
        Err(e) => {
            println!("    DT failed: {e}");
            into.add_failure();
            Ok(None)
        }
    }
}

fn fmt(v: Option<f64>) -> String {
    v.map_or_else(|| "failed".into(), |v| format!("{v:.3}"))
}

/// Mean seconds of one step.
#[derive(Default)]
struct Timer {
    sum: f64,
    count: usize,
}

impl Timer {
    fn add(&mut self, t: Instant) {
        self.sum += t.elapsed().as_secs_f64();
        self.count += 1;
    }

    fn mean_ms(&self) -> f64 {
        self.sum / self.count.max(1) as f64 * 1e3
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
        (Timer::default(), Timer::default(), Timer::default());
    for set in BenchmarkSet::ALL {
        let pairs: Vec<_> = kit
            .benchmark()
            .iter()
            .filter(|p| p.set == set)
            .take(per_set)
            .collect();
        let (mut plain, mut skip, mut rest) =
            (Score::default(), Score::default(), Score::default());
        println!("[{}]", set.as_str());
        for pair in &pairs {
            let (third_identity, third_pose) = pair.third_mesh();
            let s0 = kit.posed(third_identity, third_pose)?.positions;
            let m = kit.pair_meshes(pair)?;
            let (s1, t0, gt) = (
                &m.pose.positions,
                &m.identity.positions,
                &m.ground_truth.positions,
            );

            let t = Instant::now();
            let dt = DeformationTransfer::new(triangles, t0);
            t_new.add(t);
            let t = Instant::now();
            let pmd_plain = score(&mut plain, dt.and_then(|dt| dt.transfer(&s0, s1)), gt)?;
            t_transfer.add(t);

            let dt =
                DeformationTransfer::with_options(triangles, t0, Options::skip(SLIVER_TOLERANCE))?;
            let t = Instant::now();
            let out = dt.transfer_detailed(&s0, s1)?;
            t_skip.add(t);
            let pmd_skip = score(&mut skip, Ok(out.positions.clone()), gt)?;
            // The identity mesh left in its pose, for scale: what doing nothing would score.
            let pmd_rest = score(&mut rest, Ok(t0.clone()), gt)?;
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
            "  mean PMD x1e-4 over {} pairs: DT {} ({} ok)  DT-skip {}  untransferred {}",
            pairs.len(),
            fmt(plain.pmd_e4()),
            plain.scored(),
            fmt(skip.pmd_e4()),
            fmt(rest.pmd_e4())
        );
    }
    println!(
        "mean time: new (assembly + Cholesky) {:.1} ms, transfer {:.1} ms, DT-skip transfer {:.1} ms (re-factors when S0 has slivers)",
        t_new.mean_ms(),
        t_transfer.mean_ms(),
        t_skip.mean_ms()
    );
    Ok(())
}

//! Timings of the shared factorization and of the solvers on one kit body (13,718 vertices):
//! faer's simplicial against its supernodal Cholesky, the refiner and the rotation transfer
//! (`new`, one frame, frames in parallel).
//!
//! `cargo run --release -p npt-deform --example deform_timings [kit]`

use std::path::PathBuf;
use std::time::Instant;

use glam::{DVec3, Vec3};
use npt_body::{Kit, PoseRef, PoseSet};
use npt_deform::factor::{Method, SpdSystem};
use npt_deform::refine::{Refiner, DEFAULT_SMOOTHING};
use npt_deform::rotation::{RotationOptions, RotationTransfer};
use npt_geom::metrics::unique_edges;

/// The median of `runs` timings of `f`, in milliseconds.
fn median_ms<T>(runs: usize, mut f: impl FnMut() -> T) -> f64 {
    let mut times: Vec<f64> = (0..runs)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(f());
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).map_or_else(
        || PathBuf::from("assets/kit/anny_kit.safetensors"),
        PathBuf::from,
    );
    let kit = Kit::load(&path)?;
    let triangles = kit.triangles();
    let posed = |identity: usize, pose: usize| -> Result<Vec<Vec3>, npt_body::KitError> {
        Ok(kit
            .posed(identity, PoseRef::new(PoseSet::TrainExt, pose))?
            .positions)
    };
    let identity = posed(30, 0)?;
    let frames: Vec<Vec<Vec3>> = (1..17).map(|p| posed(33, p)).collect::<Result<_, _>>()?;
    let refs: Vec<&[Vec3]> = frames.iter().map(Vec::as_slice).collect();
    println!(
        "{} vertices, {} triangles, {} rayon threads",
        identity.len(),
        triangles.len(),
        rayon::current_num_threads()
    );

    let n = identity.len();
    let edges = unique_edges(triangles, n);
    let diagonal = vec![2.7e-3; n];
    let rhs: Vec<DVec3> = identity.iter().map(|p| p.as_dvec3()).collect();
    for method in [Method::Simplicial, Method::Supernodal, Method::Auto] {
        let system = SpdSystem::laplacian(n, &edges, &diagonal, method)?;
        let factor = median_ms(7, || SpdSystem::laplacian(n, &edges, &diagonal, method));
        let refactor = median_ms(7, || system.with_diagonal(&system.diagonal()));
        let solve = median_ms(21, || system.solve3(&rhs));
        println!(
            "L + lambda I, {method:?} (supernodal: {}): factor {factor:.1} ms, numeric re-factor {refactor:.1} ms, solve (3 right-hand sides) {solve:.2} ms",
            system.is_supernodal()
        );
    }

    let refiner = Refiner::new(&identity, triangles, DEFAULT_SMOOTHING)?;
    let new = median_ms(5, || Refiner::new(&identity, triangles, DEFAULT_SMOOTHING));
    let one = median_ms(5, || refiner.refine(&frames[0]));
    let many = median_ms(3, || refiner.refine_many(&refs)) / refs.len() as f64;
    println!(
        "Refiner: new {new:.1} ms, refine {one:.1} ms per frame, refine_many {many:.1} ms per frame ({} frames)",
        refs.len()
    );

    for rings in 1..=3 {
        let options = RotationOptions {
            rings,
            ..RotationOptions::default()
        };
        let rt = RotationTransfer::new(&identity, triangles, options)?;
        let new = median_ms(5, || RotationTransfer::new(&identity, triangles, options));
        let one = median_ms(7, || rt.transfer(&frames[0], None));
        let many = median_ms(3, || rt.transfer_many(&refs)) / refs.len() as f64;
        let confidence: Vec<f32> = (0..n).map(|i| if i % 5 == 0 { 0.0 } else { 1.0 }).collect();
        let t = Instant::now();
        rt.transfer(&frames[0], Some(&confidence))?;
        let first = t.elapsed().as_secs_f64() * 1e3;
        let cached = median_ms(5, || rt.transfer(&frames[0], Some(&confidence)));
        println!(
            "RotationTransfer, {rings} ring(s): new {new:.1} ms, transfer {one:.1} ms per frame, transfer_many {many:.1} ms per frame; with new confidences {first:.1} ms, same confidences again {cached:.1} ms"
        );
    }
    Ok(())
}

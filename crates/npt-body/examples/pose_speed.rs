//! Times posing: `cargo run --release -p npt-body --example pose_speed [kit]`.

use std::path::PathBuf;
use std::time::Instant;

use npt_body::{Kit, PoseRef, PoseSet};

fn main() -> Result<(), npt_body::KitError> {
    let path = std::env::args().nth(1).map_or_else(
        || PathBuf::from("assets/kit/anny_kit.safetensors"),
        PathBuf::from,
    );
    let t = Instant::now();
    let kit = Kit::load(&path)?;
    println!("load: {:.0} ms", t.elapsed().as_secs_f64() * 1e3);
    let n = 256;
    let requests: Vec<(usize, PoseRef)> = (0..n)
        .map(|k| (k % kit.identity_count(), PoseRef::new(PoseSet::TrainExt, k)))
        .collect();
    let t = Instant::now();
    for &(i, p) in &requests {
        std::hint::black_box(kit.posed(i, p)?);
    }
    let single = t.elapsed().as_secs_f64() / n as f64;
    let t = Instant::now();
    // Chunks of 32, as a trainer would ask; one batch of 256 mostly measures page faults.
    for chunk in requests.chunks(32) {
        std::hint::black_box(kit.posed_batch(chunk)?);
    }
    let batch = t.elapsed().as_secs_f64() / n as f64;
    println!(
        "posed: {:.3} ms/mesh one thread; posed_batch: {:.3} ms/mesh on {} threads",
        single * 1e3,
        batch * 1e3,
        rayon::current_num_threads()
    );
    Ok(())
}

//! How far two animations' frames lie apart, as npt reads them (skinned, node or morph
//! animations, sampled at FPS): per file pair the largest and mean vertex distance over all
//! frames, and the frame of the largest. How docs/FIT.md measures `--rigged` files against the
//! morph-target output of the same transfer:
//!
//!     cargo run --release -p npt-mesh --example sequence_distance -- A.glb B.glb [FPS]

use npt_mesh::{load_pose_sequence, SequenceOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [a, b, rest @ ..] = args.as_slice() else {
        return Err("usage: sequence_distance A B [FPS]".into());
    };
    let opts = SequenceOptions {
        fps: Some(rest.first().map_or(Ok(30.0), |s| s.parse())?),
        ..Default::default()
    };
    let (a, b) = (
        load_pose_sequence(a.as_ref(), &opts)?,
        load_pose_sequence(b.as_ref(), &opts)?,
    );
    if a.len() != b.len() || a.frames[0].len() != b.frames[0].len() {
        return Err(format!(
            "{} frames of {} vertices against {} of {}",
            a.len(),
            a.frames[0].len(),
            b.len(),
            b.frames[0].len()
        )
        .into());
    }
    let (mut worst, mut at, mut sum) = (0.0f64, 0, 0.0f64);
    for (k, (x, y)) in a.frames.iter().zip(&b.frames).enumerate() {
        for (p, q) in x.iter().zip(y) {
            let d = f64::from(p.distance(*q));
            sum += d;
            if d > worst {
                (worst, at) = (d, k);
            }
        }
    }
    let n = (a.len() * a.frames[0].len()) as f64;
    println!(
        "{} frames: max {:.4} mm (frame {at}), mean {:.5} mm",
        a.len(),
        worst * 1e3,
        sum / n * 1e3
    );
    Ok(())
}

//! Chooses the rotation transfer's defaults: PMD x 1e-4 against the ground truth and edge-length
//! distortion against the identity, for every neighbourhood size and smoothing length, on kit
//! validation identities (the kit's `val` set; never the benchmark's test identities) in extra
//! training poses, with the true correspondence (same topology).
//!
//! `cargo run --release -p npt-deform --example rotation_sweep [kit] [pairs]`
//!
//! Pair s: identity mesh `val[s % 8]` in `train_ext` pose 2s, pose mesh `val[(s + 1 + s / 8) % 8]`
//! in `train_ext` pose 2s + 1, ground truth the identity in that pose. A second pair of columns
//! repeats each case with every target moved by up to 1 cm per coordinate (uniform, seeded): a
//! stand-in for a correspondence that is right on the whole but not to the vertex.

use std::path::PathBuf;

use glam::Vec3;
use npt_body::{Kit, PoseRef, PoseSet};
use npt_deform::rotation::{RotationOptions, RotationTransfer, MAX_RINGS};
use npt_geom::metrics::{edge_distortion, pmd};
use npt_mesh::random::SplitMix64;

const SMOOTHING: [f64; 10] = [0.05, 0.1, 0.15, 0.3, 0.5, 1.0, 2.0, 5.0, 20.0, 100.0];

struct Pair {
    identity: Vec<Vec3>,
    pose: Vec<Vec3>,
    noisy: Vec<Vec3>,
    truth: Vec<Vec3>,
}

fn jitter(points: &[Vec3], amount: f32, seed: u64) -> Vec<Vec3> {
    let mut rng = SplitMix64::new(seed);
    let mut u = || (rng.uniform() as f32 * 2.0 - 1.0) * amount;
    points
        .iter()
        .map(|p| *p + Vec3::new(u(), u(), u()))
        .collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args.next().map_or_else(
        || PathBuf::from("assets/kit/anny_kit.safetensors"),
        PathBuf::from,
    );
    let count: usize = args.next().map_or(Ok(16), |s| s.parse())?;
    let kit = Kit::load(&path)?;
    let val = kit
        .identity_set("val")
        .ok_or("the kit has no val identities")?;
    let triangles = kit.triangles();
    let posed = |identity: usize, pose: usize| -> Result<Vec<Vec3>, npt_body::KitError> {
        Ok(kit
            .posed(identity, PoseRef::new(PoseSet::TrainExt, pose))?
            .positions)
    };
    let pairs: Vec<Pair> = (0..count)
        .map(|s| {
            let (a, b) = (val[s % val.len()], val[(s + 1 + s / val.len()) % val.len()]);
            let pose = posed(b, 2 * s + 1)?;
            Ok(Pair {
                identity: posed(a, 2 * s)?,
                noisy: jitter(&pose, 0.01, s as u64),
                pose,
                truth: posed(a, 2 * s + 1)?,
            })
        })
        .collect::<Result<_, npt_body::KitError>>()?;
    let mean = |f: &dyn Fn(&Pair) -> f64| pairs.iter().map(f).sum::<f64>() / pairs.len() as f64;
    println!(
        "{} pairs of val identities {:?} in train_ext poses; {} vertices",
        pairs.len(),
        val,
        kit.vertex_count()
    );
    println!(
        "pose mesh itself: PMD x1e-4 {:.2}, edge distortion {:.4}",
        mean(&|p| pmd(&p.pose, &p.truth).unwrap_or(f64::NAN) * 1e4),
        mean(&|p| edge_distortion(triangles, &p.pose, &p.identity).unwrap_or(f64::NAN)),
    );
    println!(
        "ground truth: edge distortion {:.4}",
        mean(&|p| edge_distortion(triangles, &p.truth, &p.identity).unwrap_or(f64::NAN)),
    );
    println!(
        "1 cm target noise, pose mesh itself: PMD x1e-4 {:.2}",
        mean(&|p| pmd(&p.noisy, &p.truth).unwrap_or(f64::NAN) * 1e4),
    );
    println!("| rings | smoothing | PMD x1e-4 | edge distortion | PMD x1e-4, 1 cm noise | edge distortion, 1 cm noise |");
    println!("|---|---|---|---|---|---|");
    for rings in 1..=MAX_RINGS {
        for smoothing in SMOOTHING {
            let options = RotationOptions {
                rings,
                smoothing,
                ..RotationOptions::default()
            };
            let mut sums = [0.0f64; 4];
            for p in &pairs {
                let rt = RotationTransfer::new(&p.identity, triangles, options)?;
                for (k, targets) in [&p.pose, &p.noisy].into_iter().enumerate() {
                    let out = rt.transfer(targets, None)?;
                    sums[2 * k] += pmd(&out, &p.truth).unwrap_or(f64::NAN) * 1e4;
                    sums[2 * k + 1] +=
                        edge_distortion(triangles, &out, &p.identity).unwrap_or(f64::NAN);
                }
            }
            let [a, b, c, d] = sums.map(|s| s / pairs.len() as f64);
            println!("| {rings} | {smoothing} | {a:.2} | {b:.4} | {c:.2} | {d:.4} |");
        }
    }
    Ok(())
}

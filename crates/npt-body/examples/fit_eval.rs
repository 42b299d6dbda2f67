//! Measures the fit route on the kit's benchmark pairs, with the true template order (kit meshes are
//! in template order) or that order moved by a smooth random field:
//! `cargo run --release -p npt-body --example fit_eval -- [--kit PATH] [--per-set N] [--k K]
//!  [--samples S] [--noise-cm X]`.
//! Each pair: both meshes fitted, the identity re-skinned into the pose mesh's fitted pose, scored
//! against the ground truth as `npt eval` scores (PMD x1e-4, `npt_body::Score`).

use std::path::PathBuf;
use std::time::Instant;

use glam::Vec3;
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use npt_body::{fit_body, reskin, BenchmarkSet, BodyModel, FitOptions, Kit, SetScores};

struct Args {
    kit: PathBuf,
    per_set: usize,
    k: usize,
    samples: usize,
    noise_cm: f64,
}

fn parse() -> Result<Args, Box<dyn std::error::Error>> {
    let mut a = Args {
        kit: "assets/kit/anny_kit.safetensors".into(),
        per_set: 4,
        k: 20,
        samples: FitOptions::default().samples,
        noise_cm: 0.0,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--kit" => a.kit = value()?.into(),
            "--per-set" => a.per_set = value()?.parse()?,
            "--k" => a.k = value()?.parse()?,
            "--samples" => a.samples = value()?.parse()?,
            "--noise-cm" => a.noise_cm = value()?.parse()?,
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    Ok(a)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = parse()?;
    let kit = Kit::load(&args.kit)?;
    let t = Instant::now();
    let model = BodyModel::build(&kit, args.k)?;
    println!(
        "model: K = {}, {} training identities, built in {:.1} s; {} samples, noise {} cm",
        args.k,
        model.identities().len(),
        t.elapsed().as_secs_f64(),
        args.samples,
        args.noise_cm
    );
    let options = FitOptions {
        samples: args.samples,
        ..FitOptions::default()
    };
    let mut scores = SetScores::default();
    let mut residuals: Vec<(BenchmarkSet, f64, f64, f64)> = Vec::new();
    println!("pair set identity pose_identity | PMD x1e-4 | fit RMS mm identity / pose | iterations | s");
    for set in BenchmarkSet::ALL {
        let pairs: Vec<_> = kit.benchmark().iter().filter(|p| p.set == set).collect();
        for (n, pair) in pairs.iter().take(args.per_set).enumerate() {
            let meshes = kit.pair_meshes(pair)?;
            let t = Instant::now();
            let seed = n as u64;
            let ci = correspondence(&meshes.identity.positions, kit.triangles(), args.noise_cm, 11 + seed);
            let cp = correspondence(&meshes.pose.positions, kit.triangles(), args.noise_cm, 7 + seed);
            let fi = fit_body(&model, &meshes.identity.positions, &ci, &options)?;
            let fp = fit_body(&model, &meshes.pose.positions, &cp, &options)?;
            let out = reskin(&model, &meshes.identity.positions, &ci, &fi, &fp)?;
            let secs = t.elapsed().as_secs_f64();
            let score = scores.at(set);
            score.add(&out, &meshes.ground_truth.positions)?;
            score.add_edge(kit.triangles(), &out, &meshes.identity.positions);
            let pmd = npt_core::metrics::pmd(&out, &meshes.ground_truth.positions).unwrap_or(f64::NAN) * 1e4;
            println!(
                "{n} {} {} {} | {pmd:.3} | {:.2} / {:.2} | {} / {} | {secs:.2}",
                set.as_str(),
                pair.identity,
                pair.pose_identity,
                fi.rms * 1e3,
                fp.rms * 1e3,
                fi.iterations,
                fp.iterations
            );
            residuals.push((set, fi.rms * 1e3, fp.rms * 1e3, secs));
        }
    }
    println!("\n| set | pairs | PMD x1e-4 | mean vertex mm | edge distortion | fit RMS mm (identity / pose) | s per pair |");
    println!("|---|---|---|---|---|---|---|");
    for set in BenchmarkSet::ALL {
        let Some(s) = scores.get(set) else { continue };
        let rows: Vec<_> = residuals.iter().filter(|r| r.0 == set).collect();
        let mean = |f: &dyn Fn(&(BenchmarkSet, f64, f64, f64)) -> f64| {
            rows.iter().map(|r| f(r)).sum::<f64>() / rows.len().max(1) as f64
        };
        println!(
            "| {} | {} | {:.3} | {:.2} | {:.4} | {:.2} / {:.2} | {:.2} |",
            set.as_str(),
            s.scored(),
            s.pmd_e4().unwrap_or(f64::NAN),
            s.mm().unwrap_or(f64::NAN),
            s.edge_distortion().unwrap_or(f64::NAN),
            mean(&|r| r.1),
            mean(&|r| r.2),
            mean(&|r| r.3)
        );
    }
    Ok(())
}

/// The template vertex of each point: the true order, or (noise > 0) the vertex nearest to the point
/// moved by a smooth random field of that RMS.
fn correspondence(points: &[Vec3], triangles: &[[u32; 3]], noise_cm: f64, seed: u64) -> Vec<u32> {
    if noise_cm <= 0.0 {
        return (0..points.len() as u32).collect();
    }
    let field = smooth_field(points.len(), triangles, noise_cm / 100.0, seed);
    let pts: Vec<[f32; 3]> = points.iter().map(|p| p.to_array()).collect();
    let tree: ImmutableKdTree<f32, u32, 3, 32> = ImmutableKdTree::new_from_slice(&pts);
    points
        .iter()
        .zip(&field)
        .map(|(p, f)| {
            tree.nearest_one::<kiddo::SquaredEuclidean>(&(*p + *f).to_array())
                .item
        })
        .collect()
}

/// White noise smoothed by 60 steps of neighbour averaging, centred and scaled to `rms` metres (the
/// numpy spike's field).
fn smooth_field(n: usize, triangles: &[[u32; 3]], rms: f64, seed: u64) -> Vec<Vec3> {
    let mut neighbours = vec![Vec::new(); n];
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t[k] as usize, t[(k + 1) % 3] as usize);
            neighbours[a].push(b);
            neighbours[b].push(a);
        }
    }
    for list in &mut neighbours {
        list.sort_unstable();
        list.dedup();
    }
    let mut state = seed;
    let mut uniform = || {
        state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut gauss = || {
        let (u, v) = (uniform().max(1e-300), uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    };
    let mut x: Vec<[f64; 3]> = (0..n).map(|_| [gauss(), gauss(), gauss()]).collect();
    for _ in 0..60 {
        x = neighbours
            .iter()
            .map(|list| {
                let mut s = [0.0; 3];
                for &j in list {
                    for a in 0..3 {
                        s[a] += x[j][a];
                    }
                }
                let d = list.len().max(1) as f64;
                [s[0] / d, s[1] / d, s[2] / d]
            })
            .collect();
    }
    let mut mean = [0.0; 3];
    for p in &x {
        for a in 0..3 {
            mean[a] += p[a] / n as f64;
        }
    }
    let ms: f64 = x
        .iter()
        .map(|p| (0..3).map(|a| (p[a] - mean[a]).powi(2)).sum::<f64>())
        .sum::<f64>()
        / n as f64;
    let scale = rms / ms.sqrt().max(1e-300);
    x.iter()
        .map(|p| {
            Vec3::new(
                ((p[0] - mean[0]) * scale) as f32,
                ((p[1] - mean[1]) * scale) as f32,
                ((p[2] - mean[2]) * scale) as f32,
            )
        })
        .collect()
}

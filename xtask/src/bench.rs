//! `cargo xtask bench [BACKEND... | pipeline]`: the network's forward pass beside PyTorch's on the
//! same sizes (one table row per size and backend), then the whole pipeline: `npt transfer` process
//! times with default flags beside `--facing +z --no-refine` (the network alone), on the samples,
//! with the stage times `--timings` reports (`pipeline` alone: only that table). Benchmarks, not
//! tests; the machine is whatever runs them.

use crate::{cargo, output, python, root, run, target_dir};
use anyhow::Result;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

pub fn main() -> Result<()> {
    run(cargo().args(["build", "--release", "-p", "npt-cli"]))?;
    if std::env::args().nth(2).as_deref() != Some("pipeline") {
        network()?;
    }
    pipeline()
}

/// One row: our backend and PyTorch on the same sizes, in the same run.
fn network() -> Result<()> {
    let npt = target_dir().join("release/npt");
    let backends: Vec<String> = std::env::args().skip(2).collect();
    let backends = if backends.is_empty() {
        vec!["gpu".to_string()]
    } else {
        backends
    };
    println!("| config | V | batch | backend | adapter | npt ms | PyTorch ms | ratio (npt/PyTorch) | npt GFLOP/s | npt peak MiB | PyTorch peak MiB |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for config in ["paper", "slim"] {
        for v in ["6890", "27554"] {
            for b in ["1", "8"] {
                let torch: serde_json::Value =
                    serde_json::from_str(&output(Command::new(python()).args([
                        "-m",
                        "npt_train.bench_torch",
                        "--config",
                        config,
                        "--vertices",
                        v,
                        "--batch",
                        b,
                        "--threads",
                        "2",
                        "--repeats",
                        "3",
                        "--json",
                    ]))?)?;
                for be in &backends {
                    let ours: serde_json::Value =
                        serde_json::from_str(&output(Command::new(&npt).args([
                            "bench",
                            "--config",
                            config,
                            "--vertices",
                            v,
                            "--batch",
                            b,
                            "--repeats",
                            "3",
                            "--backend",
                            be,
                            "--json",
                        ]))?)?;
                    let (o, t) = (
                        ours["median_ms"].as_f64().unwrap_or(f64::NAN),
                        torch["median_ms"].as_f64().unwrap_or(f64::NAN),
                    );
                    println!(
                        "| {config} | {v} | {b} | {} | {} | {o:.0} | {t:.0} | {:.2} | {:.1} | {:.0} | {:.0} |",
                        ours["backend"].as_str().unwrap_or("?"),
                        ours["adapter"].as_str().unwrap_or("?"),
                        o / t,
                        ours["gflops"].as_f64().unwrap_or(f64::NAN),
                        ours["peak_rss_mb"].as_f64().unwrap_or(f64::NAN),
                        torch["peak_rss_mb"].as_f64().unwrap_or(f64::NAN),
                    );
                }
            }
        }
    }
    Ok(())
}

/// Jobs of the pipeline table: (label, pose, identity). The remeshed identity shares no topology
/// with the pose, so the network runs; the plain one shares the kit's and takes the vertex-order
/// route.
const JOBS: [(&str, &str, &str); 4] = [
    (
        "pair, network path",
        "assets/samples/pose.obj",
        "assets/samples/identity_remeshed.obj",
    ),
    (
        "pair, shared topology",
        "assets/samples/pose.obj",
        "assets/samples/identity.obj",
    ),
    (
        "121-frame animation, network path",
        "assets/samples/pose_animation.glb",
        "assets/samples/identity_remeshed.obj",
    ),
    (
        "121-frame animation, shared topology",
        "assets/samples/pose_animation.glb",
        "assets/samples/identity.obj",
    ),
];

/// Median wall time of three whole `npt transfer` processes, and the `timings:` line of the last.
fn time_transfer(
    npt: &Path,
    pose: &str,
    identity: &str,
    extra: &[&str],
    out: &Path,
) -> Result<(f64, String)> {
    let mut times = Vec::new();
    let mut stages = String::new();
    for _ in 0..3 {
        let t = Instant::now();
        let text = output(
            Command::new(npt)
                .args(["transfer", "--pose", pose, "--identity", identity, "-o"])
                .arg(out)
                .arg("--timings")
                .args(extra),
        )?;
        times.push(t.elapsed().as_secs_f64());
        stages = text
            .lines()
            .find_map(|l| l.strip_prefix("timings: "))
            .unwrap_or("")
            .to_string();
    }
    times.sort_by(f64::total_cmp);
    Ok((times[1], stages))
}

fn pipeline() -> Result<()> {
    let npt = target_dir().join("release/npt");
    let scratch = target_dir().join("bench-pipeline");
    std::fs::create_dir_all(&scratch)?;
    println!();
    println!("Whole pipeline: `npt transfer` process wall time, median of 3 (default flags vs `--facing +z --no-refine`)");
    println!();
    println!("| job | default s | network alone s | ratio | default's stages (--timings) |");
    println!("|---|---|---|---|---|");
    for (label, pose, identity) in JOBS {
        let ext = if pose.ends_with(".glb") { "glb" } else { "obj" };
        let out = scratch.join(format!("out.{ext}"));
        let (pose, identity) = (root().join(pose), root().join(identity));
        let (pose, identity) = (pose.to_string_lossy(), identity.to_string_lossy());
        let (d, stages) = time_transfer(&npt, &pose, &identity, &[], &out)?;
        let (f, _) = time_transfer(
            &npt,
            &pose,
            &identity,
            &["--facing", "+z", "--no-refine"],
            &out,
        )?;
        println!("| {label} | {d:.2} | {f:.2} | {:.2} | {stages} |", d / f);
    }
    Ok(())
}

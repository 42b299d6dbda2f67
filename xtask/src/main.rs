//! `cargo xtask <chore>`: the project's chores in one place.
//!
//! - `ci`: format check, clippy with warnings denied, every Rust test, the Python tests;
//! - `bench`: the side-by-side benchmark table (npt backends vs PyTorch, one run);
//! - `screenshot`: the viewer under Xvfb on a kit pair, saved as a PNG (`docs/viewer.png`);
//! - `fuzz`: one `cargo fuzz` run of the OBJ or glTF reader (`docs/FUZZING.md`);

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The workspace root. `cargo run` sets `CARGO_MANIFEST_DIR` at run time too; reading it then,
/// not only at compile time, keeps a binary shared between two checkouts (one `CARGO_TARGET_DIR`)
/// from working on the checkout that happened to build it.
fn root() -> PathBuf {
    let manifest_dir = std::env::var_os("CARGO_MANIFEST_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")));
    manifest_dir
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// Where cargo put the binaries: `CARGO_TARGET_DIR` when set (e.g. shared between checkouts).
fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target"))
}

fn run(cmd: &mut Command) -> Result<()> {
    eprintln!("+ {cmd:?}");
    let status = cmd
        .current_dir(root())
        .status()
        .with_context(|| format!("cannot start {cmd:?}"))?;
    if !status.success() {
        bail!("{cmd:?} failed with {status}");
    }
    Ok(())
}

fn output(cmd: &mut Command) -> Result<String> {
    eprintln!("+ {cmd:?}");
    let out = cmd
        .current_dir(root())
        .output()
        .with_context(|| format!("cannot start {cmd:?}"))?;
    if !out.status.success() {
        bail!(
            "{cmd:?} failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

fn python() -> PathBuf {
    root().join("training/.venv/bin/python")
}

fn cargo() -> Command {
    Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
}

fn ci() -> Result<()> {
    run(cargo().args(["fmt", "--all", "--check"]))?;
    run(cargo().args([
        "clippy",
        "--workspace",
        "--all-targets",
        "--",
        "-D",
        "warnings",
    ]))?;
    let validator = root().join("tools/gltf-validator");
    if !validator.join("node_modules/gltf-validator").exists() {
        // The glTF tests run the Khronos validator (npm package, pinned by package-lock.json).
        run(Command::new("npm")
            .args(["ci", "--no-audit", "--no-fund", "--prefix"])
            .arg(&validator))
        .context("installing the glTF validator needs Node.js and npm")?;
    }
    run(cargo().args(["test", "--workspace"]))?;
    if !python().exists() {
        bail!(
            "training/.venv is missing: create it with `python3 -m venv training/.venv && \
             training/.venv/bin/pip install -e 'training[test]'` (or run .ci/run)"
        );
    }
    run(Command::new(python()).args(["-m", "pytest", "-q", "training/tests"]))?;
    Ok(())
}

/// One row: our backend and PyTorch on the same sizes, in the same run.
fn bench() -> Result<()> {
    run(cargo().args(["build", "--release", "-p", "npt-cli"]))?;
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

/// `cargo xtask screenshot [PATH] [VIEWER ARGS...]`: runs the release viewer in a virtual X server
/// (software Vulkan where there is no GPU), waits for the first transfer, saves the window as PNG
/// (default `docs/viewer.png`, benchmark pair 0 with its heat map).
fn screenshot() -> Result<()> {
    let mut args: Vec<String> = std::env::args().skip(2).collect();
    let path = if args.first().is_some_and(|a| !a.starts_with('-')) {
        args.remove(0)
    } else {
        "docs/viewer.png".to_string()
    };
    if !args
        .iter()
        .any(|a| a == "--sample" || a == "--pose" || a == "--identity")
    {
        // The benchmark's first pair (a seen pose) with its error heat map: the transfer, and how
        // far it is from the ground truth. `--sample random` draws another.
        args.extend(["--sample".into(), "0".into(), "--heat-map".into()]);
    }
    if Command::new("xvfb-run").arg("--help").output().is_err() {
        bail!("xvfb-run is missing: install it with `apt-get install -y xvfb`");
    }
    run(cargo().args(["build", "--release", "-p", "npt-viewer"]))?;
    let viewer = target_dir().join("release/npt-viewer");
    let out = root().join(&path);
    run(Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 1600x1000x24"])
        .arg(&viewer)
        .args(["--screenshot".as_ref(), out.as_os_str()])
        .args(&args))?;
    if !out.exists() {
        bail!("the viewer exited without writing {}", out.display());
    }
    eprintln!("wrote {}", out.display());
    Ok(())
}

/// `cargo xtask fuzz TARGET [SECONDS]`: one libFuzzer run of a reader (nightly + cargo-fuzz), from
/// the committed seeds plus the local corpus; crashes land in `fuzz/artifacts/TARGET/`.
fn fuzz() -> Result<()> {
    let target = std::env::args()
        .nth(2)
        .filter(|t| t == "obj" || t == "gltf")
        .context("usage: cargo xtask fuzz <obj|gltf> [SECONDS]")?;
    let seconds: u64 = match std::env::args().nth(3) {
        Some(s) => s.parse().context("SECONDS must be a whole number")?,
        None => 1800,
    };
    let fuzz = root().join("fuzz");
    let corpus = fuzz.join("corpus").join(&target);
    std::fs::create_dir_all(&corpus).context("cannot create the corpus folder")?;
    run(Command::new("cargo")
        .current_dir(&fuzz)
        .args(["+nightly", "fuzz", "run", "-O", &target])
        .arg(&corpus)
        .arg(fuzz.join("seeds").join(&target))
        .args([
            "--",
            &format!("-max_total_time={seconds}"),
            "-max_len=65536",
            "-rss_limit_mb=2048",
            "-timeout=20",
            "-print_final_stats=1",
        ]))
    .context("cargo fuzz needs the nightly toolchain and `cargo install cargo-fuzz`")
}

fn main() -> Result<()> {
    match std::env::args().nth(1).as_deref() {
        Some("ci") => ci(),
        Some("bench") => bench(),
        Some("screenshot") => screenshot(),
        Some("fuzz") => fuzz(),
        _ => {
            eprintln!(
                "usage: cargo xtask <ci | bench [BACKEND...] | screenshot [PATH] [VIEWER ARGS...] | fuzz <obj|gltf> [SECONDS]>"
            );
            std::process::exit(2);
        }
    }
}

//! `cargo xtask device-bench <prepare | slim | local>`: the one-shot GPU benchmark for a session
//! that is lent a GPU machine (docs/DEVICE_BENCH.md).
//!
//! That machine has PyTorch but no Rust toolchain, no network, and takes at most 64 MiB of working
//! tree, so everything is built and staged here: `prepare` builds the release `npt`, strips it into
//! `.device/` (ignored through `.git/info/exclude`, carried by the run), downloads the Vulkan loader
//! packages the machine lacks, and reports how much would travel. The committed checkpoints and the
//! kit make the tree far larger than 64 MiB; `slim` hides every tracked file the benchmark does not
//! need with a non-cone `git sparse-checkout` (ignored folders such as `target/` and the venv stay);
//! `git sparse-checkout disable` brings them back (a plain git command: without the crates the
//! workspace, and so `cargo xtask`, does not load). `local` rehearses the device's script here
//! (lavapipe, PyTorch CPU).

use crate::{cargo, output, root, run, target_dir};
use anyhow::{bail, Context, Result};
use std::path::Path;
use std::process::Command;

/// The device tool's limit on the working tree that travels (tracked and untracked files that git
/// does not ignore, plus carried paths).
const TRAVEL_LIMIT: u64 = 64 * 1024 * 1024;
const STAGE: &str = ".device";
/// The packages the device notes name for Vulkan through the NVIDIA driver's ICD.
const LOADERS: [&str; 7] = [
    "libvulkan1",
    "libegl1",
    "libglvnd0",
    "libopengl0",
    "libgl1",
    "libglx0",
    "libgles2",
];
/// What the benchmark needs on the device, as non-cone sparse-checkout patterns: top-level files,
/// the Python package and the script.
const SLIM_PATTERNS: [&str; 6] = [
    "/*",
    "!/*/",
    "/training/npt_train/",
    "/training/pyproject.toml",
    "/tools/device_bench.sh",
    "/docs/DEVICE_BENCH.md",
];

pub fn main() -> Result<()> {
    match std::env::args().nth(2).as_deref() {
        Some("prepare") => prepare(),
        Some("slim") => slim(),
        Some("local") => local(),
        _ => bail!("usage: cargo xtask device-bench <prepare | slim | local>"),
    }
}

fn git() -> Command {
    Command::new("git")
}

fn prepare() -> Result<()> {
    run(cargo().args(["build", "--release", "-p", "npt-cli"]))?;
    let stage = root().join(STAGE);
    std::fs::create_dir_all(stage.join("gl")).context("cannot create .device/gl")?;
    exclude_stage()?;
    // Debug info is half the binary and the tree's limit is tight.
    run(Command::new("strip")
        .arg("-o")
        .arg(stage.join("npt"))
        .arg(target_dir().join("release/npt")))
    .context("strip (binutils) makes the staged copy")?;
    download_loaders(&stage.join("gl"))?;
    report_travel()
}

/// `.device/` must not be committed, but must not be in the shared `.gitignore` either: the run
/// carries it by name.
fn exclude_stage() -> Result<()> {
    let path = root().join(".git/info/exclude");
    let line = format!("/{STAGE}/");
    let text = std::fs::read_to_string(&path).unwrap_or_default();
    if !text.lines().any(|l| l.trim() == line) {
        let mut text = text;
        if !text.is_empty() && !text.ends_with('\n') {
            text.push('\n');
        }
        text.push_str(&line);
        text.push('\n');
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// apt's package lists for amd64 in a scratch folder, so the host's own apt state is untouched.
fn download_loaders(dir: &Path) -> Result<()> {
    let lists = std::env::temp_dir().join("npt-device-apt");
    std::fs::create_dir_all(lists.join("partial")).context("cannot create apt's list folder")?;
    let opts = [
        "-oAPT::Architecture=amd64".to_string(),
        "-oAPT::Architectures=amd64".to_string(),
        // The download folder belongs to root, not to apt's unprivileged `_apt` user.
        "-oAPT::Sandbox::User=root".to_string(),
        format!("-oDir::State::Lists={}", lists.display()),
    ];
    run(Command::new("apt-get").args(&opts).arg("update"))?;
    run(Command::new("apt-get")
        .current_dir(dir)
        .args(&opts)
        .arg("download")
        .args(LOADERS))
    .context("apt-get download of the Vulkan loader packages")
}

/// Bytes that would travel: tracked files present on disk, untracked files git does not ignore,
/// and the staged folder.
fn travel_bytes() -> Result<(u64, Vec<(u64, String)>)> {
    let list = output(git().args([
        "ls-files",
        "-z",
        "--cached",
        "--others",
        "--exclude-standard",
    ]))?;
    let mut files: Vec<(u64, String)> = list
        .split('\0')
        .filter(|p| !p.is_empty())
        .filter_map(|p| {
            let m = std::fs::metadata(root().join(p)).ok()?;
            m.is_file().then(|| (m.len(), p.to_string()))
        })
        .collect();
    let stage: u64 = walkdir::WalkDir::new(root().join(STAGE))
        .into_iter()
        .flatten()
        .filter_map(|e| e.metadata().ok())
        .filter(|m| m.is_file())
        .map(|m| m.len())
        .sum();
    files.sort_unstable_by(|a, b| b.cmp(a));
    let total = files.iter().map(|f| f.0).sum::<u64>() + stage;
    Ok((total, files))
}

fn mib(b: u64) -> f64 {
    b as f64 / 1048576.0
}

fn report_travel() -> Result<()> {
    let (total, files) = travel_bytes()?;
    println!(
        "would travel: {:.1} MiB (limit {:.0} MiB, {STAGE}/ included)",
        mib(total),
        mib(TRAVEL_LIMIT)
    );
    if total > TRAVEL_LIMIT {
        println!("largest files:");
        for (len, path) in files.iter().take(6) {
            println!("  {:7.1} MiB  {path}", mib(*len));
        }
        println!("run `cargo xtask device-bench slim` (undo with `git sparse-checkout disable`)");
    } else {
        println!(
            "ready: device run with carry [\"{STAGE}\"] and the command `bash tools/device_bench.sh`; then `git sparse-checkout disable` if slimmed"
        );
    }
    Ok(())
}

fn slim() -> Result<()> {
    if !root().join(STAGE).join("npt").is_file() {
        bail!(
            "nothing staged: run `cargo xtask device-bench prepare` first (it needs the full tree)"
        );
    }
    run(git()
        .args(["sparse-checkout", "set", "--no-cone"])
        .args(SLIM_PATTERNS))?;
    report_travel()
}

/// The device's script here: lavapipe for npt, PyTorch on the CPU, one small row.
fn local() -> Result<()> {
    let out = target_dir().join("device-bench");
    run(Command::new("bash")
        .arg("tools/device_bench.sh")
        .args(["--torch-device", "cpu", "--quick", "--repeats", "2"])
        .env("OUT", &out)
        .env("NPT_PYTHON", crate::python()))?;
    println!("report: {}", out.join("device_bench.json").display());
    Ok(())
}

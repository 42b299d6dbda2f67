//! Helpers shared by the CLI's integration test binaries; each uses only part of it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A fresh, uniquely named directory for one test, removed when the returned guard drops.
pub fn tmpdir(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("npt-batch-tests-{name}-"))
        .tempdir()
        .unwrap()
}

/// The built `npt` in the checkout's root, on the CPU backend with the default weights.
pub fn npt_command() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_npt"));
    c.current_dir(root())
        .env_remove("NPT_WEIGHTS")
        .env("NPT_BACKEND", "cpu");
    c
}

pub fn npt(args: &[&str]) -> std::process::Output {
    npt_command().args(args).output().unwrap()
}

pub fn text(o: &std::process::Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `npt kit pose` of a kit body into `out` (.obj Z up, or .glb Y up).
pub fn kit_pose(identity: u32, pose: &str, out: &Path) {
    let o = npt(&[
        "kit",
        "pose",
        "--identity",
        &identity.to_string(),
        "--pose",
        pose,
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
}

/// `npt transfer --pose POSE --identity IDENTITY -o OUT EXTRA...`.
pub fn transfer(pose: &Path, identity: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "transfer",
        "--pose",
        pose.to_str().unwrap(),
        "--identity",
        identity.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    npt(&args)
}

/// The report of a command that must succeed.
pub fn ok(o: std::process::Output) -> String {
    assert!(o.status.success(), "{}", text(&o));
    text(&o)
}

/// The Khronos validator's report on `file` (tools/gltf-validator, installed by `.ci/run` /
/// `cargo xtask ci` with npm).
pub fn validator_report(file: &Path) -> serde_json::Value {
    let out = Command::new("node")
        .arg(root().join("tools/gltf-validator/validate.mjs"))
        .arg(file)
        .output()
        .expect("node runs (install Node.js, then `npm ci --prefix tools/gltf-validator`)");
    let line = String::from_utf8_lossy(&out.stdout)
        .lines()
        .next()
        .unwrap_or("")
        .to_owned();
    serde_json::from_str(&line).unwrap_or_else(|_| {
        panic!(
            "no validator report for {}: {line}{}",
            file.display(),
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

/// three.js's GLTFLoader on `file`, its first animation played to `time`: what it built and the
/// world positions of `vertices` (tools/gltf-validator/three_load.mjs).
pub fn three_js(file: &Path, time: f32, vertices: &[usize]) -> serde_json::Value {
    let out = Command::new("node")
        .arg(root().join("tools/gltf-validator/three_load.mjs"))
        .arg(file)
        .arg(time.to_string())
        .args(vertices.iter().map(|v| v.to_string()))
        .output()
        .expect("node runs (`npm ci --prefix tools/gltf-validator`)");
    let line = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(line.lines().next().unwrap_or(""))
        .unwrap_or_else(|_| panic!("three.js: {line}{}", String::from_utf8_lossy(&out.stderr)))
}

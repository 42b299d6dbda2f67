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

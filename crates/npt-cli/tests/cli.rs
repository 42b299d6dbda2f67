//! The `npt` binary end to end: on the shipped samples and kit, with a small random model.

use npt_core::mesh::load_mesh;
use npt_core::{ModelConfig, Network, Variant};
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A fresh directory for one test, removed when the returned guard drops.
fn tmpdir() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("npt-cli-tests-")
        .tempdir()
        .unwrap()
}

/// A small random model written as a weights file in `dir`.
fn weights(dir: &Path, variant: Variant) -> PathBuf {
    let cfg = ModelConfig {
        variant,
        encoder_widths: [8, 16, 32],
        decoder_widths: [35, 16, 8],
    };
    let net = Network::random(cfg, 4);
    let bytes =
        npt_core::weights::to_safetensors(&net, &serde_json::json!({"note": "test"}), &[]).unwrap();
    let p = dir.join(format!("{variant}.safetensors"));
    std::fs::write(&p, bytes).unwrap();
    p
}

fn npt(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_npt"))
        .args(args)
        .current_dir(root())
        .env_remove("NPT_WEIGHTS")
        .env_remove("NPT_BACKEND")
        .output()
        .unwrap()
}

#[test]
fn transfer_writes_identity_topology_and_reports_adapter() {
    let dir = tmpdir();
    for v in [Variant::MaxPool, Variant::InstanceNorm] {
        let w = weights(dir.path(), v);
        let out = dir.path().join(format!("result-{v}.glb"));
        let backend = match v {
            Variant::MaxPool => "gpu",
            Variant::InstanceNorm => "cpu",
        };
        let o = npt(&[
            "transfer",
            "--backend",
            backend,
            "--pose",
            "assets/samples/pose.obj",
            "--identity",
            "assets/samples/identity.obj",
            "-o",
            out.to_str().unwrap(),
            "--weights",
            w.to_str().unwrap(),
        ]);
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(
            stdout.contains("backend") && stdout.contains(" ms"),
            "{stdout}"
        );
        let identity = load_mesh(&root().join("assets/samples/identity.obj")).unwrap();
        let result = load_mesh(&out).unwrap();
        assert_eq!(result.vertex_count(), identity.vertex_count());
        assert_eq!(result.triangles, identity.triangles);
        assert_ne!(result.positions, identity.positions);
    }
}

#[test]
fn missing_input_fails_with_its_name() {
    let dir = tmpdir();
    let w = weights(dir.path(), Variant::MaxPool);
    let out = dir.path().join("x.obj");
    let o = npt(&[
        "transfer",
        "--pose",
        "no/such/pose.obj",
        "--identity",
        "assets/samples/identity.obj",
        "-o",
        out.to_str().unwrap(),
        "--weights",
        w.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no/such/pose.obj"), "{err}");
}

#[test]
fn bad_weights_fail_clearly() {
    let dir = tmpdir();
    let p = dir.path().join("truncated.safetensors");
    let good = std::fs::read(weights(dir.path(), Variant::MaxPool)).unwrap();
    std::fs::write(&p, &good[..good.len() / 2]).unwrap();
    let o = npt(&["info", p.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("truncated.safetensors"), "{err}");
}

#[test]
fn eval_oracle_is_zero_and_noop_is_not() {
    let dir = tmpdir();
    let w = weights(dir.path(), Variant::MaxPool);
    let run = |extra: &[&str]| -> serde_json::Value {
        let mut args = vec![
            "eval",
            "--json",
            "--limit",
            "2",
            "--weights",
            w.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = npt(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let oracle = run(&["--oracle"]);
    for set in ["seen", "unseen", "wide_unseen"] {
        assert_eq!(oracle[format!("{set}_pmd_e4")], 0.0, "{oracle}");
        let noop = oracle["noop"][format!("{set}_pmd_e4")].as_f64().unwrap();
        assert!(noop > 1.0 && noop.is_finite(), "no-op PMD {noop}");
        assert_eq!(oracle["pairs"][set], 2);
        // The ground truth's own edge distortion (posing stretches skin a little) is what the
        // oracle scores on that figure, and it is small but not zero.
        let ed = oracle[format!("{set}_edge_distortion")].as_f64().unwrap();
        assert_eq!(ed, oracle["ground_truth"][format!("{set}_edge_distortion")]);
        assert!(
            ed > 1e-4 && ed < 0.1,
            "{set}: ground-truth edge distortion {ed}"
        );
        // The density rows compare with the right ground truth (the identity subset's vertices).
        for row in ["density_identity", "density_pose", "subdivided_pose"] {
            assert_eq!(oracle[row][format!("{set}_pmd_e4")], 0.0, "{row}: {oracle}");
        }
    }
    // The WGSL engine (lavapipe in CI) and the native CPU backend agree on the benchmark.
    let gpu = run(&["--backend", "gpu"]);
    assert!(
        gpu["adapter"].as_str().unwrap().starts_with("gpu:"),
        "{gpu}"
    );
    let cpu = run(&["--backend", "cpu"]);
    assert!(
        cpu["adapter"].as_str().unwrap().starts_with("cpu:"),
        "{cpu}"
    );
    for set in ["seen", "unseen", "wide_unseen"] {
        let (g, c) = (
            gpu[format!("{set}_pmd_e4")].as_f64().unwrap(),
            cpu[format!("{set}_pmd_e4")].as_f64().unwrap(),
        );
        assert!(g > 0.0 && g.is_finite());
        assert!((g - c).abs() <= 1e-3 * g, "{set}: gpu {g} vs cpu {c}");
    }
}

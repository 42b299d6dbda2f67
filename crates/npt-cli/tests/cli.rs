//! The `npt` binary end to end: on the shipped samples and kit, with a small random model.

use npt_core::{ModelConfig, Network, Variant};
use npt_mesh::load_mesh;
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

/// The shipped model on the shipped samples, with and without the refinement: the refined
/// result keeps the identity's edge lengths (where the raw one is ragged) and stays where the
/// network put the body; the report line's figure is the written file's, and the raw network's
/// (the plausibility figure warnings judge) is given beside it, labelled.
#[test]
fn refinement_gives_the_identity_surface_back_and_a_bad_smoothing_is_refused() {
    let dir = tmpdir();
    let identity = load_mesh(&root().join("assets/samples/identity.obj")).unwrap();
    let figure = |line: &str, label: &str| {
        line.split(label).nth(1).and_then(|r| {
            r.split(|c: char| !(c.is_ascii_digit() || c == '.'))
                .next()?
                .parse::<f64>()
                .ok()
        })
    };
    let run = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let mut args = vec![
            "transfer",
            // The samples share the kit's topology: the network's route is the one refined.
            "--correspondence",
            "none",
            "--backend",
            "cpu",
            "--pose",
            "assets/samples/pose.obj",
            "--identity",
            "assets/samples/identity.obj",
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = npt(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
        let reported = figure(&stdout, "edge distortion ").expect("an edge distortion line");
        let raw = figure(&stdout, "(raw network ");
        (load_mesh(&out).unwrap().positions, reported, raw)
    };
    let (refined, reported_refined, raw_of_refined) = run("refined.obj", &[]);
    let (raw, reported_raw, raw_of_raw) = run("raw.obj", &["--no-refine"]);
    let distortion = |p: &[glam::Vec3]| {
        npt_geom::metrics::edge_distortion(&identity.triangles, p, &identity.positions).unwrap()
    };
    let (d_refined, d_raw) = (distortion(&refined), distortion(&raw));
    assert!(
        d_refined < 0.1 && d_refined < 0.4 * d_raw,
        "edge distortion refined {d_refined}, raw {d_raw}"
    );
    // Each line's figure is its own written file's (printed to 3 decimals).
    assert!(
        (reported_refined - d_refined).abs() <= 5e-4 + 1e-6,
        "reported {reported_refined}, the written file measures {d_refined}"
    );
    assert!((reported_raw - d_raw).abs() <= 5e-4 + 1e-6);
    // The refined run names the raw network's figure, labelled; the unrefined one has one figure.
    let raw_of_refined = raw_of_refined.expect("the refined run's line names the raw figure");
    assert!((raw_of_refined - d_raw).abs() <= 5e-4 + 1e-6);
    assert_eq!(
        raw_of_raw, None,
        "--no-refine writes the raw result: one figure"
    );
    let mean_move = refined
        .iter()
        .zip(&raw)
        .map(|(a, b)| a.distance(*b))
        .sum::<f32>()
        / raw.len() as f32;
    assert!(
        mean_move < 0.05,
        "the refinement moved vertices by {mean_move} m on average"
    );

    let o = npt(&[
        "transfer",
        "--pose",
        "assets/samples/pose.obj",
        "--identity",
        "assets/samples/identity.obj",
        "-o",
        dir.path().join("x.obj").to_str().unwrap(),
        "--smoothing",
        "0",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("smoothing"), "{err}");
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
fn gltf_only_options_on_an_obj_pose_are_refused() {
    let dir = tmpdir();
    let out = dir.path().join("x.obj");
    let o = npt(&[
        "transfer",
        "--pose",
        "assets/samples/pose.obj",
        "--identity",
        "assets/samples/identity.obj",
        "-o",
        out.to_str().unwrap(),
        "--animation",
        "Walk",
        "--end",
        "2",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--animation, --end only apply to glTF pose sources")
            && err.contains("pose.obj"),
        "{err}"
    );
    assert!(!out.exists(), "nothing is written");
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
            // The stylized rows run every pair again (tested in npt-body and by npt eval runs).
            "--no-stylized",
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
    // The learned rows run the correspondence network twice per pair, minutes on lavapipe: the
    // GPU run skips them (the engines' parity is tested in npt-gpu), the CPU run checks them.
    let gpu = run(&["--backend", "gpu", "--no-learned"]);
    assert!(gpu.get("learned").is_none(), "{gpu}");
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
        let key = format!("{set}_pmd_e4");
        let (g, c) = (
            gpu["refined"][&key].as_f64().unwrap(),
            cpu["refined"][&key].as_f64().unwrap(),
        );
        assert!(g > 0.0 && g.is_finite());
        assert!((g - c).abs() <= 1e-3 * g, "{set}: gpu {g} vs cpu {c}");
        // The top level is the tools' default: without the correspondence network the network
        // refined; with it the fit from canonical coordinates, the refined network for pairs
        // whose fit stays far, so a mix of the two rows, pair by pair.
        assert_eq!(gpu[&key], gpu["refined"][&key]);
        let top = cpu[&key].as_f64().unwrap();
        let fit = cpu["fit"][&key].as_f64().unwrap();
        if cpu["fit_untrusted"] == 0 {
            assert_eq!(top, fit, "{set}: every fit trusted");
        } else {
            // Each pair's figure is its fit's or its refined one's, so at most their sum.
            assert!(
                top > 0.0 && top <= fit + c,
                "{set}: top {top}, fit {fit}, refined {c}"
            );
        }
        let raw = cpu["raw"][format!("{set}_pmd_e4")].as_f64().unwrap();
        assert!(raw > 0.0 && raw != c, "{set}: raw {raw} vs refined {c}");
        // The test's model is untrained, so only the routes that do not start from its result
        // must beat the no-op by far; the network-guess row only has to be there.
        let guess = cpu["learned_network_guess"][format!("{set}_pmd_e4")]
            .as_f64()
            .unwrap();
        assert!(guess.is_finite() && guess > 0.0, "{guess}");
        for row in ["learned", "shared_topology"] {
            let v = cpu[row][format!("{set}_pmd_e4")].as_f64().unwrap();
            let noop = cpu["noop"][format!("{set}_pmd_e4")].as_f64().unwrap();
            assert!(v > 0.0 && v < noop / 3.0, "{row} {set}: {v} (no-op {noop})");
        }
    }
    assert_eq!(gpu["pipeline"], "network + refinement");
    assert_eq!(cpu["pipeline"], "fit, network where the fit stays far");
}

#[test]
fn info_describes_the_shipped_correspondence_network() {
    let o = npt(&["info", "assets/weights/npt-corr.safetensors", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["network"], "correspondence", "{v}");
    assert!(v["config"]["architecture"]
        .as_str()
        .unwrap()
        .starts_with("corr-v"));
    assert!(v["parameters"].as_u64().unwrap() > 100_000, "{v}");
    assert_eq!(v["provenance"]["trainer"], "npt_train.corr_train", "{v}");
}

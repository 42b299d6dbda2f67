//! `--rigged`: the fit route's result as a skinned glTF with a skeletal animation. The file passes
//! the Khronos validator, is a twentieth of the morph-target file of the same animation, and
//! plays back the transfer's every frame in npt's own glTF reader (linear blend skinning), in
//! three.js (a skinned mesh with a skeleton and a clip) and, where Blender is installed, in
//! Blender (an armature with an action). Meshes that do not take the fit route are refused with
//! the route and the reason.

use glam::Vec3;
use npt_mesh::{load_pose_sequence, PoseSequence, SequenceOptions};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

mod common;
use common::{ok, root, text, three_js, tmpdir, transfer, validator_report};

fn sample(name: &str) -> std::path::PathBuf {
    root().join("assets/samples").join(name)
}

fn frames(path: &Path) -> PoseSequence {
    load_pose_sequence(
        path,
        &SequenceOptions {
            fps: Some(30.0),
            ..Default::default()
        },
    )
    .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn point(p: &Value) -> Vec3 {
    let c = |k: usize| p[k].as_f64().expect("a coordinate") as f32;
    Vec3::new(c(0), c(1), c(2))
}

/// How many skin influences template vertex `v` has (the built-in body model's).
fn influences(v: usize) -> usize {
    let model = npt_runtime::load_body_model(&npt_runtime::EMBEDDED_BODY_MODEL.path()).unwrap();
    model.influences(v).count()
}

#[test]
fn rigged_output_replays_the_fit_route_in_npt_three_js_and_blender() {
    let dir = tmpdir("rigged");
    let (pose, identity) = (sample("pose_animation.glb"), sample("identity.obj"));
    let morph = dir.path().join("morph.glb");
    let rig = dir.path().join("rig.glb");
    ok(transfer(&pose, &identity, &morph, &[]));
    let report = ok(transfer(&pose, &identity, &rig, &["--rigged"]));
    assert!(report.contains("body model fitted"), "{report}");

    // (a) Khronos-valid, nothing to report.
    let v = validator_report(&rig);
    assert_eq!(
        (&v["numErrors"], &v["numWarnings"], &v["numInfos"]),
        (&Value::from(0), &Value::from(0), &Value::from(0)),
        "{v}"
    );

    // (e) A twentieth of the morph-target file of the same animation (both quantized, the
    // default for animations).
    let (m, r) = (
        std::fs::metadata(&morph).unwrap().len(),
        std::fs::metadata(&rig).unwrap().len(),
    );
    eprintln!(
        "morph targets {m} bytes, rigged {r} bytes: {:.1}x",
        m as f64 / r as f64
    );
    assert!(m >= 20 * r, "morph targets {m} bytes, rigged {r}");

    // (b) npt's own reading (skins and samples the animation) gives every frame of the transfer:
    // the morph-target file holds it within 15 um, the rigged one by 8 skin influences of 9.
    let want = frames(&morph);
    let got = frames(&rig);
    assert_eq!(got.len(), 121);
    assert_eq!(got.len(), want.len());
    let mut worst = (0.0f32, 0);
    for (k, (a, b)) in got.frames.iter().zip(&want.frames).enumerate() {
        let d = a
            .iter()
            .zip(b)
            .map(|(p, q)| p.distance(*q))
            .fold(0.0f32, f32::max);
        if d > worst.0 {
            worst = (d, k);
        }
    }
    eprintln!(
        "npt's reading of the rigged file: at most {:.3} mm from the transfer (frame {})",
        worst.0 * 1e3,
        worst.1
    );
    assert!(worst.0 < 5e-4, "frame {}: {} m", worst.1, worst.0);

    // (c) three.js: a skinned mesh on the 104 joints, a clip, and the frame's pose. three.js reads
    // one JOINTS/WEIGHTS set (the strongest 4 influences, renormalised): vertices with at most 4
    // are exact, the others within the truncation (docs/FIT.md, "Rigged output").
    let picks: Vec<usize> = (0..60).map(|k| k * 13717 / 59).collect();
    let k = 50;
    let t = three_js(&rig, want.times[k], &picks);
    assert_eq!(t["skinned"], true, "{t}");
    assert_eq!(t["bones"], 104, "{t}");
    assert_eq!(t["boneNames"][0], "root", "{t}");
    let clip = &t["animations"][0];
    assert!(clip["tracks"].as_u64() > Some(50), "{t}");
    assert!(
        (clip["duration"].as_f64().unwrap() - 4.0).abs() < 1e-3,
        "{t}"
    );
    let (mut exact, mut truncated) = (0.0f32, 0.0f32);
    for (i, &v) in picks.iter().enumerate() {
        let d = point(&t["points"][i]).distance(want.frames[k][v]);
        if influences(v) <= 4 {
            exact = exact.max(d);
        } else {
            truncated = truncated.max(d);
        }
    }
    eprintln!(
        "three.js at frame {k}: {:.3} mm (4 influences or fewer), {:.2} mm (more)",
        exact * 1e3,
        truncated * 1e3
    );
    assert!(exact < 5e-4 && truncated < 0.025, "{exact} / {truncated} m");
    // The still frames show a pose: the animation moved them.
    let t0 = three_js(&rig, 0.0, &picks);
    let moved = (0..picks.len())
        .map(|i| point(&t0["points"][i]).distance(point(&t["points"][i])))
        .fold(0.0f32, f32::max);
    assert!(moved > 0.05, "frame {k} is frame 0 in three.js ({moved} m)");

    // (d) Blender, where installed: an armature with an action, and the frames' poses.
    blender_check(&rig, &want, &picks);
}

/// Blender's glTF importer on `rig` (tools/blender/check_rigged.py); skipped without `blender`.
fn blender_check(rig: &Path, want: &PoseSequence, picks: &[usize]) {
    let Ok(found) = Command::new("blender").arg("--version").output() else {
        eprintln!("blender is not on PATH: the Blender import check is SKIPPED");
        return;
    };
    assert!(found.status.success());
    // The source's frames 0, 10 and 50, at their times (the script finds Blender's frames).
    let keys = [0usize, 10, 50];
    let times: Vec<String> = keys
        .iter()
        .map(|&k| format!("{:?}", want.times[k]))
        .collect();
    let vertices: Vec<String> = picks.iter().map(|v| v.to_string()).collect();
    let out = Command::new("blender")
        .args(["-b", "--factory-startup", "--python"])
        .arg(root().join("tools/blender/check_rigged.py"))
        .arg("--")
        .arg(rig)
        .arg(times.join(","))
        .arg(vertices.join(","))
        .output()
        .unwrap();
    let all = text(&out);
    let line = all
        .lines()
        .find_map(|l| l.strip_prefix("NPT_RIGGED "))
        .unwrap_or_else(|| panic!("no report from Blender: {all}"));
    let b: Value = serde_json::from_str(line).unwrap();
    assert_eq!(b["armatures"], 1, "{b}");
    assert_eq!(b["bones"], 104, "{b}");
    assert_eq!(b["fps"], 24.0, "{b}");
    assert!(b["active_action"].is_string(), "{b}");
    assert!(b["fcurves"].as_u64() > Some(100), "{b}");
    assert!(
        b["modifiers"]
            .as_array()
            .is_some_and(|m| m.contains(&Value::from("ARMATURE"))),
        "{b}"
    );
    let mut worst = 0.0f32;
    let reported = b["points"].as_array().expect("points per time");
    assert_eq!(reported.len(), keys.len(), "{b}");
    for (k, points) in keys.iter().zip(reported) {
        for (i, &v) in picks.iter().enumerate() {
            let d = point(&points[i]).distance(want.frames[*k][v]);
            worst = worst.max(d);
        }
    }
    eprintln!(
        "Blender: at most {:.3} mm from the transfer at frames 0, 10, 50",
        worst * 1e3
    );
    assert!(worst < 5e-4, "Blender's import is {worst} m off");
}

#[test]
fn rigged_needs_the_fit_route_and_says_which_ran_and_why() {
    let dir = tmpdir("rigged-refused");
    let out = dir.path().join("r.glb");
    let (pose, identity) = (sample("pose.obj"), sample("identity.obj"));
    let refused = |o: std::process::Output, needle: &str| {
        assert!(!o.status.success(), "{}", text(&o));
        assert!(
            text(&o).contains(needle),
            "{needle:?} missing: {}",
            text(&o)
        );
        assert!(!out.exists());
    };
    // An identity that is not a body of the template: refused before any transfer.
    refused(
        transfer(&pose, &sample("identity_remeshed.obj"), &out, &["--rigged"]),
        "identity_remeshed.obj (6177 vertices) is not one",
    );
    refused(
        transfer(
            &pose,
            &identity,
            &out,
            &["--rigged", "--correspondence", "index"],
        ),
        "--correspondence index leaves out",
    );
    // The network route asked for: refused before the transfer. (A pose mesh of another
    // topology goes by the fit from canonical coordinates now, which rigged output takes.)
    refused(
        transfer(
            &sample("identity_remeshed.obj"),
            &identity,
            &out,
            &[
                "--rigged",
                "--no-refine",
                "--facing",
                "+z",
                "--correspondence",
                "none",
            ],
        ),
        "--correspondence none leaves out",
    );
    let obj = dir.path().join("r.obj");
    let o = transfer(&pose, &identity, &obj, &["--rigged"]);
    assert!(
        text(&o).contains("--rigged needs .glb or .gltf output"),
        "{}",
        text(&o)
    );
    assert!(!obj.exists());
    let o = transfer(
        &pose,
        &identity,
        &dir.path().join("frames"),
        &["--rigged", "--split"],
    );
    assert!(text(&o).contains("not --split frames"), "{}", text(&o));
}

#[test]
fn batch_writes_rigged_outputs_too() {
    let dir = tmpdir("rigged-batch");
    let poses = dir.path().join("poses");
    std::fs::create_dir_all(&poses).unwrap();
    std::fs::copy(sample("pose.obj"), poses.join("a.obj")).unwrap();
    let out = dir.path().join("out");
    let report = ok(common::npt(&[
        "batch",
        "--identity",
        sample("identity.obj").to_str().unwrap(),
        "--poses",
        poses.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--format",
        "glb",
        "--rigged",
    ]));
    let file = out.join("a.glb");
    assert!(file.is_file(), "{report}");
    let meshes = npt_mesh::gltf::list_meshes(&file).unwrap();
    assert!(meshes.iter().any(|m| m.skinned), "{meshes:?}");
    let v = validator_report(&file);
    assert_eq!(v["numErrors"], 0, "{v}");
    assert_eq!(v["numWarnings"], 0, "{v}");
    // One frame: the skinned file is the transfer's result (`npt transfer` to OBJ, Z up).
    let reference = dir.path().join("ref.obj");
    ok(transfer(
        &sample("pose.obj"),
        &sample("identity.obj"),
        &reference,
        &[],
    ));
    let want = npt_mesh::load_mesh(&reference).unwrap();
    let got = frames(&file);
    assert_eq!(got.len(), 1);
    let d = got.frames[0]
        .iter()
        .zip(&want.positions)
        .map(|(p, q)| npt_mesh::UpAxis::Y.to_network(*p).distance(*q))
        .fold(0.0f32, f32::max);
    assert!(
        d < 5e-4,
        "the rigged batch output is {d} m from the transfer"
    );
}

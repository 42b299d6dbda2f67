//! `--progress json` of `npt transfer` and `npt batch`: every line of stderr parsed, the stages
//! in order, the counts and times that could go wrong checked, and the Blender add-on's recorded
//! stream (`blender/tests/data/`) checked to be what npt writes now.

mod common;

use common::{npt, npt_command, root, text, tmpdir};
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::Path;

/// Every field a progress line may have (docs/REPORTS.md, "Progress lines").
const FIELDS: [&str; 12] = [
    "npt_progress",
    "command",
    "stage",
    "elapsed_s",
    "item",
    "items",
    "input",
    "frame",
    "frames",
    "status",
    "error",
    "outputs",
];
const STAGES: [&str; 6] = ["open", "read", "transfer", "write", "item_end", "end"];

/// The progress lines of `stderr`, each checked against the schema; the other lines must be
/// npt's messages (`warning:`, `error:`, `failed:`, `skipped:`, or what `batch` says it runs).
fn lines(stderr: &[u8], command: &str) -> Vec<Value> {
    let text = String::from_utf8_lossy(stderr);
    let mut out: Vec<Value> = Vec::new();
    for line in text.lines() {
        if !line.starts_with('{') {
            assert!(
                !line.contains("npt_progress") && !line.contains('\u{1b}'),
                "a progress line or a bar mixed into a message: {line:?}"
            );
            continue;
        }
        let v: Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line}"));
        let o = v
            .as_object()
            .unwrap_or_else(|| panic!("not an object: {line}"));
        for k in o.keys() {
            assert!(
                FIELDS.contains(&k.as_str()),
                "undocumented field {k:?}: {line}"
            );
        }
        assert_eq!(v["npt_progress"], 1, "{line}");
        assert_eq!(v["command"], command, "{line}");
        let stage = v["stage"].as_str().unwrap_or_default();
        assert!(STAGES.contains(&stage), "unknown stage {stage:?}: {line}");
        let t = v["elapsed_s"].as_f64().expect("elapsed_s is a number");
        assert!(t.is_finite() && t >= 0.0, "{line}");
        if let Some(prev) = out.last() {
            assert!(
                t >= prev["elapsed_s"].as_f64().unwrap(),
                "time went back: {line}"
            );
        }
        out.push(v);
    }
    assert!(!out.is_empty(), "no progress lines in: {text}");
    out
}

fn stages(lines: &[Value]) -> Vec<&str> {
    lines.iter().map(|l| l["stage"].as_str().unwrap()).collect()
}

#[test]
fn transfer_of_an_animation_reports_each_stage_and_every_frame_in_order() {
    let tmp = tmpdir("progress-transfer");
    let out = tmp.path().join("a.glb");
    // Vertex order: fast in a debug build; the stages do not depend on the route.
    let o = npt(&[
        "transfer",
        "--pose",
        "assets/samples/pose_animation.glb",
        "--identity",
        "assets/samples/identity.obj",
        "-o",
        out.to_str().unwrap(),
        "--fps",
        "12",
        "--correspondence",
        "index",
        "--batch-size",
        "4",
        "--progress",
        "json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let l = lines(&o.stderr, "transfer");
    let s = stages(&l);
    assert_eq!(&s[..3], ["read", "open", "transfer"], "{s:?}");
    assert_eq!(&s[s.len() - 2..], ["write", "end"], "{s:?}");
    let frames: Vec<u64> = l
        .iter()
        .filter(|v| v["stage"] == "transfer")
        .map(|v| v["frame"].as_u64().unwrap())
        .collect();
    let n = l[2]["frames"].as_u64().unwrap();
    assert_eq!(n, 49, "4 s at 12 fps, both ends");
    // One line before the first batch, then one per batch of 4 frames.
    let want: Vec<u64> = std::iter::once(0)
        .chain((1..=n.div_ceil(4)).map(|k| (4 * k).min(n)))
        .collect();
    assert_eq!(frames, want);
    for v in &l[..l.len() - 1] {
        assert_eq!(
            (&v["item"], &v["items"]),
            (&Value::from(1), &Value::from(1))
        );
        assert_eq!(v["input"], "assets/samples/pose_animation.glb");
    }
    let end = l.last().unwrap();
    assert_eq!(end["status"], "ok");
    assert_eq!(end["outputs"][0], out.to_str().unwrap());
    // The report lines on stdout are as without the flag.
    assert!(String::from_utf8_lossy(&o.stdout).contains("49 frame(s)"));
}

#[test]
fn without_json_progress_stderr_has_no_progress_lines_and_no_bar() {
    let tmp = tmpdir("progress-off");
    for mode in [None, Some("bar"), Some("none")] {
        let out = tmp.path().join("a.obj");
        let mut args = vec![
            "transfer",
            "--pose",
            "assets/samples/pose.obj",
            "--identity",
            "assets/samples/identity.obj",
            "-o",
            out.to_str().unwrap(),
            "--correspondence",
            "index",
        ];
        if let Some(m) = mode {
            args.extend(["--progress", m]);
        }
        let o = npt(&args);
        assert!(o.status.success(), "{}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        // No terminal here: indicatif draws nothing, and nothing else is written.
        assert!(
            !err.contains("npt_progress") && !err.contains('\u{1b}'),
            "{mode:?}: {err}"
        );
    }
    let o = npt(&["transfer", "--help"]);
    let help = String::from_utf8_lossy(&o.stdout);
    assert!(help.contains("--progress <bar|json|none>"), "{help}");
    assert!(help.contains("docs/REPORTS.md"), "{help}");
}

#[test]
fn a_failed_transfer_ends_with_its_error() {
    let o = npt(&[
        "transfer",
        "--pose",
        "no/such/pose.glb",
        "--identity",
        "assets/samples/identity.obj",
        "-o",
        "never.glb",
        "--progress",
        "json",
    ]);
    assert!(!o.status.success());
    let l = lines(&o.stderr, "transfer");
    assert_eq!(stages(&l), ["read", "end"]);
    let end = &l[1];
    assert_eq!(end["status"], "failed");
    let error = end["error"].as_str().unwrap();
    assert!(
        error.contains("cannot read the pose source") && error.contains("no/such/pose.glb"),
        "{error}"
    );
    // The same words as the error line, which stays for people and older readers.
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(&format!("error: {error}")), "{err}");
}

#[test]
fn batch_reports_every_item_with_its_end() {
    let tmp = tmpdir("progress-batch");
    let dir = tmp.path();
    let poses = dir.join("poses");
    std::fs::create_dir_all(&poses).unwrap();
    std::fs::copy(root().join("assets/samples/pose.obj"), poses.join("a.obj")).unwrap();
    std::fs::write(poses.join("b.obj"), "v 0 0 0\n").unwrap();
    std::fs::copy(
        root().join("assets/samples/pose_animation.glb"),
        poses.join("c.glb"),
    )
    .unwrap();
    let out = dir.join("out");
    let run = || {
        npt_command()
            .args([
                "batch",
                "--identity",
                "assets/samples/identity.obj",
                "--poses",
            ])
            .arg(&poses)
            .arg("-o")
            .arg(&out)
            .args([
                "--correspondence",
                "index",
                "--fps",
                "6",
                "--progress",
                "json",
            ])
            .output()
            .unwrap()
    };
    let o = run();
    assert!(!o.status.success(), "b.obj is not a mesh: the job fails");
    let l = lines(&o.stderr, "batch");
    assert_eq!(l[0]["stage"], "open");
    let ends: Vec<(String, String)> = l
        .iter()
        .filter(|v| v["stage"] == "item_end")
        .map(|v| {
            assert_eq!(v["items"], 3);
            let input = v["input"].as_str().unwrap();
            let name = Path::new(input).file_name().unwrap().to_string_lossy();
            (name.into_owned(), v["status"].as_str().unwrap().to_owned())
        })
        .collect();
    let want = [("a.obj", "ok"), ("b.obj", "failed"), ("c.glb", "ok")];
    let want: Vec<(String, String)> = want.map(|(a, b)| (a.into(), b.into())).into();
    assert_eq!(ends, want);
    let failed = l
        .iter()
        .find(|v| v["stage"] == "item_end" && v["status"] == "failed")
        .unwrap();
    assert!(failed["error"].as_str().is_some_and(|e| !e.is_empty()));
    // Item 3, the animation (25 frames at 6 fps), counts its frames up to the end.
    let frames: Vec<u64> = l
        .iter()
        .filter(|v| v["stage"] == "transfer" && v["item"] == 3)
        .map(|v| v["frame"].as_u64().unwrap())
        .collect();
    assert_eq!((frames.first(), frames.last()), (Some(&0), Some(&25)));
    assert!(frames.windows(2).all(|w| w[0] < w[1]), "{frames:?}");
    let end = l.last().unwrap();
    assert_eq!(
        (&end["stage"], &end["status"]),
        (&"end".into(), &"failed".into())
    );
    assert!(end["error"]
        .as_str()
        .unwrap()
        .contains("1 of 3 item(s) failed"));
    // A rerun skips what is done.
    let o = run();
    let l = lines(&o.stderr, "batch");
    let skipped = l
        .iter()
        .filter(|v| v["stage"] == "item_end" && v["status"] == "skipped")
        .count();
    assert_eq!(skipped, 2, "{}", text(&o));
}

/// The stream the Blender add-on's tests feed its parser was recorded from npt
/// (blender/tests/data/README.md): each of its lines must still be one npt writes, the same
/// stage with the same fields, so the add-on is tested against what npt says today.
#[test]
fn the_blender_add_ons_recorded_streams_are_what_npt_writes() {
    let tmp = tmpdir("progress-recorded");
    let out = tmp.path().join("a.glb");
    // The add-on's command line (runner.transfer_command), on frames of the sample animation.
    let o = npt(&[
        "transfer",
        "--pose",
        "assets/samples/pose_animation.glb",
        "--identity",
        "assets/samples/identity.obj",
        "-o",
        out.to_str().unwrap(),
        "--compress",
        "none",
        "--progress",
        "json",
        "--correspondence",
        "index",
        "--fps",
        "6",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let shape = |v: &Value| {
        let keys: BTreeSet<String> = v.as_object().unwrap().keys().cloned().collect();
        (v["stage"].as_str().unwrap().to_owned(), keys)
    };
    let mut now: BTreeSet<_> = lines(&o.stderr, "transfer").iter().map(shape).collect();
    let failed = npt(&[
        "transfer",
        "--pose",
        "missing.glb",
        "--identity",
        "assets/samples/identity.obj",
        "-o",
        "never.glb",
        "--progress",
        "json",
    ]);
    now.extend(lines(&failed.stderr, "transfer").iter().map(shape));
    for name in ["progress_transfer.jsonl", "progress_failed.jsonl"] {
        let path = root().join("blender/tests/data").join(name);
        let recorded = std::fs::read(&path).unwrap();
        let recorded = lines(&recorded, "transfer");
        assert!(recorded.len() >= 2, "{}", path.display());
        for v in &recorded {
            assert!(
                now.contains(&shape(v)),
                "{}: npt no longer writes a line like {v} (record the stream again: \
                 blender/tests/data/README.md)",
                path.display()
            );
        }
    }
}

/// Every field and stage a progress line may have is named in docs/REPORTS.md.
#[test]
fn every_progress_field_and_stage_is_documented() {
    let doc = std::fs::read_to_string(root().join("docs/REPORTS.md")).unwrap();
    for name in FIELDS.iter().chain(&STAGES) {
        assert!(
            doc.contains(&format!("| `{name}` |")),
            "{name} is not in docs/REPORTS.md's tables"
        );
    }
}

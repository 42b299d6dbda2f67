//! Batch correctness under mixed inputs, shards and resumes, and outputs that are never garbage
//! (the reliability issue: each test failed before its fix).

mod common;
use common::{kit_pose, npt, root, text, tmpdir};
use npt_geom::metrics::mean_vertex_distance;
use npt_mesh::{load_mesh, save_mesh};
use serde_json::Value;
use std::path::Path;

fn summary(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// `npt batch` of the sample identity onto `poses`, into `out`, with `extra` options.
fn batch(poses: &[&str], out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "batch",
        "--identity",
        "assets/samples/identity.obj",
        "--poses",
    ];
    args.extend_from_slice(poses);
    let out = out.to_str().unwrap();
    args.extend_from_slice(&["-o", out]);
    args.extend_from_slice(extra);
    npt(&args)
}

fn transfer_alone(pose: &Path, out: &Path) {
    let o = npt(&[
        "transfer",
        "--pose",
        pose.to_str().unwrap(),
        "--identity",
        "assets/samples/identity.obj",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
}

#[test]
fn a_batch_of_mixed_up_axes_places_every_pose_by_its_own_file() {
    // a.obj is Z up, b.glb Y up, equal vertex counts: one network batch (a fixed pose facing lets
    // sources share one). b's result must equal a transfer of b alone (the up axis of a's path
    // used for both put it 330 mm away).
    let tmp = tmpdir("mixed-up");
    let poses = tmp.path().join("poses");
    std::fs::create_dir_all(&poses).unwrap();
    kit_pose(30, "seen:1", &poses.join("a.obj"));
    kit_pose(31, "unseen:2", &poses.join("b.glb"));
    let out = tmp.path().join("out");
    let o = batch(
        &[poses.to_str().unwrap()],
        &out,
        &["--format", "obj", "--pose-facing", "+z"],
    );
    assert!(o.status.success(), "{}", text(&o));
    for name in ["a", "b"] {
        let ext = if name == "a" { "obj" } else { "glb" };
        let alone = tmp.path().join(format!("{name}-alone.obj"));
        transfer_alone(&poses.join(format!("{name}.{ext}")), &alone);
        let batched = load_mesh(&out.join(format!("{name}.obj"))).unwrap();
        let single = load_mesh(&alone).unwrap();
        let d = mean_vertex_distance(&batched.positions, &single.positions).unwrap();
        assert!(
            d < 1e-5,
            "{name}: batched result {d} m from the single transfer"
        );
    }
}

#[test]
fn same_names_in_different_folders_get_different_outputs_across_shards() {
    let tmp = tmpdir("same-name");
    let poses = tmp.path().join("poses");
    for (sub, pose) in [("x", "seen:3"), ("y", "seen:4")] {
        std::fs::create_dir_all(poses.join(sub)).unwrap();
        kit_pose(30, pose, &poses.join(sub).join("walk.obj"));
    }
    let out = tmp.path().join("out");
    for shard in ["0/2", "1/2"] {
        let o = batch(
            &[poses.to_str().unwrap()],
            &out,
            &["--recursive", "--format", "obj", "--shard", shard],
        );
        assert!(o.status.success(), "{}", text(&o));
        let s = summary(&out.join(format!("npt-batch-summary-shard-{}-of-2.json", &shard[..1])));
        assert_eq!(s["ok"], 1, "{s:#}");
        assert_eq!(s["skipped"], 0, "{s:#}");
    }
    // The sub-folders are mirrored: two different results, each its own pose's.
    let (x, y) = (out.join("x/walk.obj"), out.join("y/walk.obj"));
    let (mx, my) = (load_mesh(&x).unwrap(), load_mesh(&y).unwrap());
    assert!(mean_vertex_distance(&mx.positions, &my.positions).unwrap() > 1e-3);
    let alone = tmp.path().join("y-alone.obj");
    transfer_alone(&poses.join("y/walk.obj"), &alone);
    let d = mean_vertex_distance(&my.positions, &load_mesh(&alone).unwrap().positions).unwrap();
    assert!(d < 1e-5, "{d}");

    // Named one by one, the two files would share `out2/walk.obj`: both fail, in every shard,
    // and nothing is written for them.
    let out2 = tmp.path().join("out2");
    for shard in ["0/2", "1/2"] {
        let (x, y) = (poses.join("x/walk.obj"), poses.join("y/walk.obj"));
        let o = batch(
            &[x.to_str().unwrap(), y.to_str().unwrap()],
            &out2,
            &["--format", "obj", "--shard", shard],
        );
        assert!(!o.status.success(), "a clash is a failure: {}", text(&o));
        assert!(
            text(&o).contains("would also be written from"),
            "{}",
            text(&o)
        );
    }
    assert!(!out2.join("walk.obj").exists());
}

fn split(out: &Path, end: &str, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["--split", "--format", "obj", "--fps", "2", "--end", end];
    args.extend_from_slice(extra);
    batch(&["assets/samples/pose_animation.glb"], out, &args)
}

fn frames_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("frame_"))
        .collect();
    v.sort();
    v
}

#[test]
fn split_outputs_resume_only_when_complete_and_overwrite_leaves_no_stale_frames() {
    let tmp = tmpdir("split");
    let out = tmp.path().join("out");
    let dir = out.join("pose_animation");
    let o = split(&out, "1.5", &[]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(frames_in(&dir).len(), 4, "0, 0.5, 1, 1.5 s");
    let o = split(&out, "1.5", &[]);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("0 ok, 1 skipped"),
        "a complete folder is skipped: {}",
        text(&o)
    );

    // A partial folder (a run killed by an older version, or frames deleted by hand) is not
    // taken for a finished one.
    std::fs::remove_file(dir.join("frame_00003.obj")).unwrap();
    std::fs::remove_file(dir.join(".npt-complete")).unwrap();
    let o = split(&out, "1.5", &[]);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("not a finished output"), "{}", text(&o));

    // --overwrite with fewer frames replaces the folder whole: no stale frame_00003.
    let o = split(&out, "0.5", &["--overwrite"]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(frames_in(&dir), ["frame_00000.obj", "frame_00001.obj"]);
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp") || n.contains(".old"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn transfer_split_never_replaces_a_folder_it_did_not_write() {
    let tmp = tmpdir("split-user");
    let mine = tmp.path().join("mine");
    std::fs::create_dir_all(&mine).unwrap();
    std::fs::write(mine.join("notes.txt"), "keep me").unwrap();
    let o = npt(&[
        "transfer",
        "--pose",
        "assets/samples/pose_animation.glb",
        "--identity",
        "assets/samples/identity.obj",
        "-o",
        mine.to_str().unwrap(),
        "--split",
        "--fps",
        "1",
        "--end",
        "1",
    ]);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("not an npt --split output"),
        "{}",
        text(&o)
    );
    assert_eq!(
        std::fs::read_to_string(mine.join("notes.txt")).unwrap(),
        "keep me"
    );
}

#[test]
fn coordinates_near_the_float_limit_fail_naming_the_file() {
    let tmp = tmpdir("huge");
    let mut id = load_mesh(&root().join("assets/samples/identity.obj")).unwrap();
    id.positions[0] = glam::Vec3::splat(3.0e38);
    let id_path = tmp.path().join("huge.obj");
    save_mesh(&id, &id_path).unwrap();
    let out = tmp.path().join("result.obj");
    let o = npt(&[
        "transfer",
        "--pose",
        "assets/samples/pose.obj",
        "--identity",
        id_path.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("huge.obj"), "{}", text(&o));
    assert!(text(&o).contains("floating-point limit"), "{}", text(&o));
    assert!(!out.exists(), "nothing is written");
}

#[test]
fn jobs_that_would_do_nothing_exit_nonzero() {
    let tmp = tmpdir("empty");
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = batch(&[empty.to_str().unwrap()], &tmp.path().join("out"), &[]);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("holds no mesh file"), "{}", text(&o));
    let o = npt(&["eval", "--limit", "0"]);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("no benchmark pairs"), "{}", text(&o));
}

#[test]
fn leftovers_of_killed_runs_are_cleaned_and_live_ones_kept() {
    use npt_mesh::temporaries::host_tag;
    let tmp = tmpdir("leftovers");
    let dir = tmp.path();
    let pose = dir.join("walk.obj");
    kit_pose(22, "unseen:7", &pose);
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    // A process that has exited: its PID is free.
    let mut child = std::process::Command::new("true").spawn().unwrap();
    let dead = child.id();
    child.wait().unwrap();
    let host = host_tag();
    let live = std::process::id();
    let stale = out.join(format!(".walk.glb.tmp-{host}-{dead}"));
    let running = out.join(format!(".walk.glb.tmp-{host}-{live}"));
    let elsewhere = out.join(format!(".walk.glb.tmp-another-host-{dead}"));
    // A folder output a killed run had moved aside before its replacement arrived: the only copy.
    let aside = out.join(format!(".frames.old-{host}-{dead}"));
    for f in [&stale, &running, &elsewhere] {
        std::fs::write(f, b"partial").unwrap();
    }
    std::fs::create_dir(&aside).unwrap();
    std::fs::write(aside.join("frame_00000.obj"), b"v 0 0 0\n").unwrap();
    let o = batch(&[pose.to_str().unwrap()], &out, &["--backend", "cpu"]);
    assert!(o.status.success(), "{}", text(&o));
    let said = text(&o);
    assert!(
        !stale.exists(),
        "a dead process's temporary is removed: {said}"
    );
    assert!(said.contains("no longer running"), "{said}");
    assert!(running.exists(), "a live job's temporary is kept");
    assert!(elsewhere.exists(), "another machine's temporary is kept");
    assert!(
        !aside.exists() && out.join("frames/frame_00000.obj").exists(),
        "restored: {said}"
    );
    assert!(out.join("walk.glb").is_file());
}

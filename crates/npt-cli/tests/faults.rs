//! `npt batch` under the faults users meet: two jobs pointed at one folder, a disk that fills
//! up, a folder that cannot be written. No output is written twice or half, every item is
//! reported, and the exit status says the job did not finish.
//!
//! Poses are kit bodies, which share the sample identity's topology: the transfers take the
//! vertex-order route (no network), so these tests spend their time on files, not on inference.

mod common;
use common::{kit_pose, npt, npt_command, root, text, tmpdir};
use npt_mesh::claim::claim;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

const POSES: [(u32, &str); 4] = [
    (20, "seen:3"),
    (21, "unseen:5"),
    (22, "seen:50"),
    (23, "unseen:7"),
];

/// `n` kit poses as OBJ files `p0.obj`.. in `dir`.
fn poses(dir: &Path, n: usize) -> Vec<PathBuf> {
    (0..n)
        .map(|k| {
            let (id, pose) = POSES[k % POSES.len()];
            let p = dir.join(format!("p{k}.obj"));
            kit_pose(id, pose, &p);
            p
        })
        .collect()
}

fn batch_args(poses: &[PathBuf], out: &Path, extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> = [
        "batch",
        "--identity",
        "assets/samples/identity.obj",
        "--poses",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    a.extend(poses.iter().map(|p| p.display().to_string()));
    a.extend(["-o".to_string(), out.display().to_string()]);
    a.extend(extra.iter().map(|s| s.to_string()));
    a
}

fn batch(poses: &[PathBuf], out: &Path, extra: &[&str]) -> Output {
    let args = batch_args(poses, out, extra);
    npt(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

fn summary(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

fn statuses(s: &Value) -> Vec<(String, String)> {
    s["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| {
            (
                i["input"].as_str().unwrap().to_string(),
                i["status"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

/// Hidden files npt leaves beside outputs (temporaries, moved-aside folders, claims).
fn leftovers(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect()
}

/// A test's folder with `n` poses and an empty output folder `out`.
fn job(name: &str, n: usize) -> (tempfile::TempDir, Vec<PathBuf>, PathBuf) {
    let dir = tmpdir(name);
    let poses = poses(dir.path(), n);
    let out = dir.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    (dir, poses, out)
}

#[test]
fn an_output_claimed_by_another_job_is_skipped_and_named() {
    let (_dir, poses, out) = job("faults-claimed", 3);
    // This test process stands in for a job that is making p1's output.
    let held = claim(&out.join("p1.glb")).unwrap();
    let o = batch(&poses, &out, &[]);
    assert!(o.status.success(), "{}", text(&o));
    let said = text(&o);
    assert!(
        said.contains("being written by another job")
            && said.contains(&std::process::id().to_string()),
        "{said}"
    );
    assert!(!out.join("p1.glb").exists());
    let s = summary(&out.join("npt-batch-summary.json"));
    let st = statuses(&s);
    assert_eq!(st.iter().filter(|(_, s)| s == "ok").count(), 2, "{st:?}");
    let p1 = &s["items"][1];
    assert_eq!(p1["status"], "skipped", "{p1}");
    assert!(
        p1["reason"].as_str().unwrap().contains("another job"),
        "{p1}"
    );
    drop(held);
    // Released: the next run makes it, and leaves nothing behind.
    let o = batch(&poses, &out, &[]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(out.join("p1.glb").is_file());
    let st = statuses(&summary(&out.join("npt-batch-summary.json")));
    assert_eq!(st.iter().filter(|(_, s)| s == "ok").count(), 1, "{st:?}");
    assert!(leftovers(&out).is_empty(), "{:?}", leftovers(&out));
}

#[test]
fn a_second_job_with_the_same_summary_refuses_to_start() {
    let (_dir, poses, out) = job("faults-summary", 1);
    let held = claim(&out.join("npt-batch-summary.json")).unwrap();
    let o = batch(&poses, &out, &[]);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("another job with this summary is running"),
        "{}",
        text(&o)
    );
    assert!(!out.join("p0.glb").exists());
    drop(held);
}

#[test]
fn two_jobs_at_once_on_one_folder_write_every_output_once() {
    let dir = tmpdir("faults-concurrent");
    let poses = poses(dir.path(), 6);
    let out = dir.path().join("out");
    let spawn = |name: &str| {
        let summary = dir.path().join(format!("{name}.json"));
        let args = batch_args(&poses, &out, &["--summary", summary.to_str().unwrap()]);
        let child = npt_command()
            .args(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        (child, summary)
    };
    let (a, sa) = spawn("a");
    let (b, sb) = spawn("b");
    for c in [a, b] {
        let o = c.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", text(&o));
    }
    let (a, b) = (statuses(&summary(&sa)), statuses(&summary(&sb)));
    for k in 0..poses.len() {
        let ok = [&a, &b].iter().filter(|s| s[k].1 == "ok").count();
        assert_eq!(
            ok, 1,
            "item {k} made {ok} times: a {:?}, b {:?}",
            a[k], b[k]
        );
        let made = out.join(format!("p{k}.glb"));
        npt_mesh::load_mesh(&made).unwrap_or_else(|e| panic!("{}: {e}", made.display()));
    }
    assert!(leftovers(&out).is_empty(), "{:?}", leftovers(&out));
    eprintln!(
        "job a made {}, job b {}",
        a.iter().filter(|s| s.1 == "ok").count(),
        b.iter().filter(|s| s.1 == "ok").count()
    );
}

/// Runs `script` (sh) in a private mount namespace, where it may mount a tmpfs: as root
/// (CI), or as a user through a user namespace. `None` where neither is allowed.
fn in_mount_namespace(script: &str) -> Option<Output> {
    for flags in [&["-m"][..], &["-r", "-m"][..]] {
        let probe = Command::new("unshare")
            .args(flags)
            .args([
                "sh",
                "-c",
                "d=$(mktemp -d) && mount -t tmpfs -o size=4k tmpfs \"$d\" && umount \"$d\" && rmdir \"$d\"",
            ])
            .output();
        if probe.is_ok_and(|o| o.status.success()) {
            return Some(
                Command::new("unshare")
                    .args(flags)
                    .args(["sh", "-c", script])
                    .current_dir(root())
                    .env_remove("NPT_WEIGHTS")
                    .env("NPT_BACKEND", "cpu")
                    .output()
                    .unwrap(),
            );
        }
    }
    eprintln!("SKIPPED: cannot mount a tmpfs here (unshare -m needs root or user namespaces)");
    None
}

fn shell_words(args: &[String]) -> String {
    args.iter()
        .map(|a| format!("'{}'", a.replace('\'', r"'\''")))
        .collect::<Vec<_>>()
        .join(" ")
}

/// A job onto `DIR/disk/out` (`DIR/disk`, empty, is where the test mounts its small disk) with its
/// summary outside it: the folder, the summary's path and the batch's arguments.
fn small_disk_job(dir: &Path, poses: &[PathBuf]) -> (PathBuf, PathBuf, Vec<String>) {
    let disk = dir.join("disk");
    std::fs::create_dir_all(&disk).unwrap();
    let summary_path = dir.join("summary.json");
    let args = batch_args(
        poses,
        &disk.join("out"),
        &["--summary", summary_path.to_str().unwrap()],
    );
    (disk, summary_path, args)
}

#[test]
fn a_full_disk_fails_the_items_that_do_not_fit_and_keeps_the_rest_whole() {
    let dir = tmpdir("faults-full");
    let poses = poses(dir.path(), 3);
    // One output's size, made on an ordinary disk: the small disk holds it and half another.
    let one = dir.path().join("one");
    let o = batch(&poses[..1], &one, &[]);
    assert!(o.status.success(), "{}", text(&o));
    let size = std::fs::metadata(one.join("p0.glb")).unwrap().len();
    let kept = dir.path().join("kept");
    std::fs::create_dir_all(&kept).unwrap();
    let (disk, summary_path, args) = small_disk_job(dir.path(), &poses);
    let script = format!(
        "mount -t tmpfs -o size={}k tmpfs '{d}' || exit 99
         '{npt}' {args}; rc=$?
         ls -a '{d}/out' > '{k}/listing'; cp '{d}'/out/*.glb '{k}/' 2>/dev/null
         exit $rc",
        (size + size / 2) / 1024 + 1,
        d = disk.display(),
        k = kept.display(),
        npt = env!("CARGO_BIN_EXE_npt"),
        args = shell_words(&args),
    );
    let Some(o) = in_mount_namespace(&script) else {
        return;
    };
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let said = text(&o);
    assert!(said.contains("No space left on device"), "{said}");
    let s = summary(&summary_path);
    let st = statuses(&s);
    assert_eq!(st.len(), 3, "{st:?}");
    assert_eq!(st[0].1, "ok", "{st:?}");
    for item in &s["items"].as_array().unwrap()[1..] {
        assert_eq!(item["status"], "failed", "{item}");
        let e = item["error"].as_str().unwrap();
        assert!(e.contains(".glb") && e.contains("No space left"), "{e}");
    }
    assert_eq!(s["complete"], true);
    // Only the finished output is there (no temporary, no claim, no half file), and it is whole.
    let listing = std::fs::read_to_string(kept.join("listing")).unwrap();
    let names: Vec<&str> = listing
        .lines()
        .filter(|n| *n != "." && *n != "..")
        .collect();
    assert_eq!(names, ["p0.glb"], "{listing}");
    assert_eq!(std::fs::metadata(kept.join("p0.glb")).unwrap().len(), size);
    npt_mesh::load_mesh(&kept.join("p0.glb")).unwrap();
}

#[test]
fn a_read_only_folder_fails_every_item_naming_its_output() {
    let dir = tmpdir("faults-readonly");
    let poses = poses(dir.path(), 2);
    let (disk, summary_path, args) = small_disk_job(dir.path(), &poses);
    let script = format!(
        "mount -t tmpfs -o size=1m tmpfs '{d}' && mkdir '{d}/out' && mount -o remount,ro '{d}' || exit 99
         exec '{npt}' {args}",
        d = disk.display(),
        npt = env!("CARGO_BIN_EXE_npt"),
        args = shell_words(&args),
    );
    let Some(o) = in_mount_namespace(&script) else {
        return;
    };
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let s = summary(&summary_path);
    for (k, item) in s["items"].as_array().unwrap().iter().enumerate() {
        assert_eq!(item["status"], "failed", "{item}");
        let e = item["error"].as_str().unwrap();
        assert!(
            e.contains(&format!("p{k}.glb")) && e.contains("Read-only file system"),
            "{e}"
        );
    }
}

//! Kill-and-resume soak: `npt batch` over mixed inputs (OBJ, single-frame and animated glTF, bad
//! files), as one animated file per source and as `--split` folders of frames, killed with SIGKILL at
//! random moments and resumed, round after round. After each round (a run that finished) the
//! outputs are byte for byte those of an uninterrupted run, the summary lists every item once
//! with its status, and no temporary, moved-aside folder or claim file is left.
//!
//! In the test suite it stops after `NPT_SOAK_KILLS` kills (default 20, about a minute);
//! `cargo xtask soak [KILLS]` runs it longer and prints the figures.
//!
//! Poses are kit bodies and the sample animation, which share the identity's topology: the
//! vertex-order route, deterministic and without a network, so runs are short and many.

mod common;
use common::{kit_pose, npt_command, root, text, tmpdir};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

/// A small deterministic generator for the kill times (SplitMix64).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The job's inputs: three kit poses as OBJ, one as single-frame glb, the sample animation, a
/// truncated OBJ and a file that is not glTF.
fn inputs(dir: &Path) -> PathBuf {
    let poses = dir.join("poses");
    std::fs::create_dir_all(&poses).unwrap();
    for (k, (id, pose)) in [(20, "seen:3"), (21, "unseen:5"), (22, "seen:50")]
        .into_iter()
        .enumerate()
    {
        kit_pose(id, pose, &poses.join(format!("p{k}.obj")));
    }
    kit_pose(23, "unseen:7", &poses.join("single.glb"));
    std::fs::copy(
        root().join("assets/samples/pose_animation.glb"),
        poses.join("walk.glb"),
    )
    .unwrap();
    std::fs::write(poses.join("broken.obj"), "v 0 0 0\nv 1 0\n").unwrap();
    std::fs::write(poses.join("notgltf.glb"), b"glTF but not really").unwrap();
    poses
}

/// What a finished job left: every file below `out` with its bytes, the summary left out
/// (it records times). Hidden names other than the `--split` marker are leftovers and fail the soak.
fn tree(out: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut files = BTreeMap::new();
    let mut todo = vec![out.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            // `.npt-complete` marks a finished --split folder; any other hidden name is a leftover.
            assert!(
                !name.starts_with('.') || name == ".npt-complete",
                "leftover {}",
                p.display()
            );
            if p.is_dir() {
                todo.push(p);
            } else if name != "npt-batch-summary.json" {
                files.insert(
                    p.strip_prefix(out).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    files
}

fn command(poses: &Path, out: &Path, extra: &[&str]) -> Command {
    let mut c = npt_command();
    c.args([
        "batch",
        "--identity",
        "assets/samples/identity.obj",
        "--poses",
    ])
    .arg(poses)
    .arg("-o")
    .arg(out)
    .args(extra)
    .stdout(Stdio::null())
    .stderr(Stdio::piped());
    c
}

/// Every item once, bad ones failed, good ones made or skipped as made; the job complete.
fn check_summary(out: &Path, inputs: usize) {
    let s: Value =
        serde_json::from_slice(&std::fs::read(out.join("npt-batch-summary.json")).unwrap())
            .unwrap();
    assert_eq!(s["complete"], true, "{s}");
    let items = s["items"].as_array().unwrap();
    assert_eq!(items.len(), inputs, "{s}");
    let mut seen = std::collections::HashSet::new();
    for i in items {
        let input = i["input"].as_str().unwrap();
        assert!(seen.insert(input.to_string()), "{input} listed twice");
        let bad = input.ends_with("broken.obj") || input.ends_with("notgltf.glb");
        let status = i["status"].as_str().unwrap();
        if bad {
            assert_eq!(status, "failed", "{i}");
        } else {
            assert!(status == "ok" || status == "skipped", "{i}");
        }
    }
}

/// SIGKILL unless the run has ended; whether it was killed.
fn kill_if_running(child: &mut std::process::Child) -> bool {
    match child.try_wait().unwrap() {
        Some(_) => false,
        None => {
            child.kill().unwrap(); // SIGKILL on Unix
            true
        }
    }
}

/// Whether a temporary (`.NAME.tmp-HOST-PID`, a file or a --split folder) is in `out` or one
/// level below it: an output is being written.
fn writing(out: &Path) -> bool {
    let Ok(entries) = std::fs::read_dir(out) else {
        return false;
    };
    entries.flatten().any(|e| {
        let name = e.file_name().to_string_lossy().into_owned();
        name.contains(".tmp-")
            || (e.path().is_dir()
                && std::fs::read_dir(e.path()).is_ok_and(|d| {
                    d.flatten()
                        .any(|e| e.file_name().to_string_lossy().contains(".tmp-"))
                }))
    })
}

struct Figures {
    kills: usize,
    rounds: usize,
    runs: usize,
}

/// Rounds of kill-and-resume on one job configuration until `kills` kills, each round checked.
fn soak(poses: &Path, dir: &Path, extra: &[&str], kills: usize, rng: &mut Rng) -> Figures {
    let reference = dir.join("reference");
    let t = Instant::now();
    let o = command(poses, &reference, extra).output().unwrap();
    let full = t.elapsed();
    assert_eq!(
        o.status.code(),
        Some(1),
        "bad inputs fail the job: {}",
        text(&o)
    );
    let expected = tree(&reference);
    assert!(expected.len() >= 5, "{:?}", expected.keys());
    let inputs = std::fs::read_dir(poses).unwrap().count();
    check_summary(&reference, inputs);
    let mut f = Figures {
        kills: 0,
        rounds: 0,
        runs: 0,
    };
    while f.kills < kills {
        let out = dir.join(format!("round-{}", f.rounds));
        let mut attempts = 0;
        loop {
            attempts += 1;
            f.runs += 1;
            let mut child = command(poses, &out, extra).spawn().unwrap();
            // Every other kill anywhere in a whole run's time; the others while an output is
            // being written (a temporary is in the folder), where a writer that is not atomic
            // or a run that does not clean up after killed ones would show. After 40 tries the
            // run is let finish (the animation alone may outlast most draws).
            let killed = if attempts >= 40 {
                false
            } else if f.runs.is_multiple_of(2) {
                std::thread::sleep(full.mul_f64(rng.unit()));
                kill_if_running(&mut child)
            } else {
                let until = Instant::now() + full;
                while Instant::now() < until
                    && child.try_wait().unwrap().is_none()
                    && !writing(&out)
                {
                    std::thread::sleep(std::time::Duration::from_micros(300));
                }
                std::thread::sleep(std::time::Duration::from_micros(
                    (rng.unit() * 3000.0) as u64,
                ));
                kill_if_running(&mut child)
            };
            let o = child.wait_with_output().unwrap();
            if killed {
                f.kills += 1;
                continue;
            }
            assert_eq!(o.status.code(), Some(1), "{}", text(&o));
            break;
        }
        let got = tree(&out);
        assert_eq!(
            got.keys().collect::<Vec<_>>(),
            expected.keys().collect::<Vec<_>>(),
            "round {}: other files than the uninterrupted run's",
            f.rounds
        );
        for (p, bytes) in &expected {
            assert!(
                got[p] == *bytes,
                "round {}: {} differs",
                f.rounds,
                p.display()
            );
        }
        check_summary(&out, inputs);
        std::fs::remove_dir_all(&out).unwrap();
        f.rounds += 1;
    }
    f
}

#[test]
fn killed_and_resumed_batches_end_as_an_uninterrupted_one() {
    let kills: usize = std::env::var("NPT_SOAK_KILLS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let dir = tmpdir("soak");
    let poses = inputs(dir.path());
    let mut rng = Rng(0x5eed);
    let t = Instant::now();
    // Half the kills on animated files, half on --split folders of frames.
    // The animation sampled at 4 frames per second (21 frames): enough frames to kill between.
    let files = soak(
        &poses,
        &dir.path().join("glb"),
        &["--fps", "4"],
        kills.div_ceil(2),
        &mut rng,
    );
    let split = soak(
        &poses,
        &dir.path().join("split"),
        &["--fps", "4", "--split"],
        kills / 2,
        &mut rng,
    );
    eprintln!(
        "soak: {} kills over {} rounds ({} runs) as files, {} kills over {} rounds ({} runs) \
         as --split folders, {:.0} s; 0 outputs differ, 0 leftovers, 0 summary errors",
        files.kills,
        files.rounds,
        files.runs,
        split.kills,
        split.rounds,
        split.runs,
        t.elapsed().as_secs_f64()
    );
}

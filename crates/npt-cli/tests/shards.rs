//! `npt batch` on a cluster (issue 26): shards from a Slurm array's or a Kubernetes Indexed Job's
//! environment, run as separate processes, write exactly what one unsharded run writes, and
//! `--merge` joins their summaries into that run's report (or says what is missing).

use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

mod common;
use common::{kit_pose, root, text, tmpdir};

/// Every variable `--shard auto` reads: removed from each run, so a test suite that itself runs
/// in a Slurm job or a Kubernetes pod tests what it means to.
const SCHEDULER_VARS: [&str; 8] = [
    "SLURM_JOB_ID",
    "SLURM_ARRAY_JOB_ID",
    "SLURM_ARRAY_TASK_ID",
    "SLURM_ARRAY_TASK_COUNT",
    "SLURM_ARRAY_TASK_MIN",
    "SLURM_ARRAY_TASK_MAX",
    "SLURM_ARRAY_TASK_STEP",
    "JOB_COMPLETION_INDEX",
];

/// `npt ARGS` with the scheduler variables `env` (and no others).
fn npt_in(args: &[&str], env: &[(&str, String)]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_npt"));
    c.args(args)
        .current_dir(root())
        .env_remove("NPT_WEIGHTS")
        .env("NPT_BACKEND", "cpu");
    for k in SCHEDULER_VARS {
        c.env_remove(k);
    }
    c.envs(env.iter().map(|(k, v)| (k, v)));
    c
}

/// `npt batch` of the poses in `poses` into `out`: OBJ, on the CPU, with the tiny model (kit
/// bodies share the identity's topology, so the vertex-order route runs and the model only
/// loads), plus `extra`.
fn batch_args<'a>(poses: &'a Path, out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec![
        "batch",
        "--identity",
        "assets/samples/identity.obj",
        "--poses",
        poses.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--format",
        "obj",
        "--weights",
        "assets/weights/npt-tiny-maxpool.safetensors",
    ];
    args.extend_from_slice(extra);
    args
}

/// Runs the shards at once, as a cluster would (one process each); their outputs, in order.
fn run_shards(commands: Vec<Command>) -> Vec<Output> {
    let children: Vec<_> = commands
        .into_iter()
        .map(|mut c| {
            c.stdout(Stdio::piped()).stderr(Stdio::piped());
            c.spawn().expect("npt starts")
        })
        .collect();
    children
        .into_iter()
        .map(|c| {
            let o = c.wait_with_output().unwrap();
            assert!(o.status.success(), "{}", text(&o));
            o
        })
        .collect()
}

fn json(path: &Path) -> Value {
    let bytes =
        std::fs::read(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_slice(&bytes).unwrap()
}

/// The files under `dir` (relative path -> bytes), summaries left out.
fn outputs(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                todo.push(p);
            } else if !e
                .file_name()
                .to_string_lossy()
                .starts_with("npt-batch-summary")
            {
                let rel = p.strip_prefix(dir).unwrap().to_path_buf();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

fn inputs(summary: &Value) -> Vec<String> {
    summary["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["input"].as_str().unwrap().to_owned())
        .collect()
}

/// The same files with the same bytes, compared file by file.
fn assert_same_outputs(sharded: &Path, whole: &Path) {
    let (a, b) = (outputs(sharded), outputs(whole));
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        b.keys().collect::<Vec<_>>(),
        "{} and {} hold different files",
        sharded.display(),
        whole.display()
    );
    for (name, bytes) in &a {
        assert!(
            *bytes == b[name],
            "{} differs from the unsharded run's",
            name.display()
        );
    }
}

/// Each shard's items, none twice, together the unsharded run's.
fn assert_items_once(summaries: &[Value], whole: &Value) {
    let mut seen: Vec<String> = summaries.iter().flat_map(inputs).collect();
    let n = seen.len();
    seen.sort();
    seen.dedup();
    assert_eq!(seen.len(), n, "an item ran in two shards: {seen:?}");
    let mut want = inputs(whole);
    want.sort();
    assert_eq!(
        seen, want,
        "the shards ran exactly the unsharded run's items"
    );
}

/// The merged report (of outputs in `merged_dir`) says what the unsharded run's summary (of
/// outputs in `whole_dir`) says.
fn assert_same_report(merged: &Value, merged_dir: &Path, whole: &Value, whole_dir: &Path) {
    for k in [
        "identity",
        "items_total",
        "ok",
        "skipped",
        "failed",
        "pending",
        "complete",
        "output_bytes",
        "items_fingerprint",
    ] {
        assert_eq!(merged[k], whole[k], "{k}: merged {merged:#}");
    }
    assert_eq!(merged["missing_shards"], serde_json::json!([]));
    // Item by item, in the job's order, all but the timings, outputs relative to their folder.
    let comparable = |s: &Value, dir: &Path| -> Vec<Value> {
        let mut items = s["items"].as_array().unwrap().clone();
        let relative = |outputs: &mut Value| {
            for o in outputs.as_array_mut().unwrap() {
                let rel = Path::new(o.as_str().unwrap()).strip_prefix(dir).unwrap();
                *o = rel.to_str().unwrap().into();
            }
        };
        for i in &mut items {
            let i = i.as_object_mut().unwrap();
            i.remove("seconds");
            relative(&mut i["outputs"]);
            // A finished item's report: the same but for its timings and where its folder is.
            if let Some(r) = i.get_mut("report").and_then(Value::as_object_mut) {
                r.remove("timings_s");
                relative(&mut r["outputs"]);
            }
        }
        items
    };
    assert_eq!(comparable(merged, merged_dir), comparable(whole, whole_dir));
}

/// Merges of the Slurm shards that are not a whole job: a shard missing (an incomplete report,
/// exit 1, naming the shard) and a shard given twice. Returns the report path they wrote to.
fn bad_merges_are_reported(dir: &Path, summaries: &[PathBuf], parts: &[Value]) -> PathBuf {
    // A shard that never reported: the merge says which, writes an incomplete report, exits 1.
    let partial = dir.join("partial.json");
    let o = npt_in(
        &[
            "batch",
            "--merge",
            summaries[0].to_str().unwrap(),
            summaries[2].to_str().unwrap(),
            "--summary",
            partial.to_str().unwrap(),
        ],
        &[],
    )
    .output()
    .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        text(&o).contains("no summary for shard(s) 1/3"),
        "{}",
        text(&o)
    );
    let p = json(&partial);
    assert_eq!(p["complete"], false, "{p:#}");
    assert_eq!(p["missing_shards"], serde_json::json!([1]));
    assert_eq!(
        p["missing_items"],
        parts[1]["items"].as_array().unwrap().len()
    );
    assert_eq!(
        p["ok"].as_u64().unwrap() + p["missing_items"].as_u64().unwrap(),
        5
    );
    // A shard given twice is not a job at all.
    let o = npt_in(
        &[
            "batch",
            "--merge",
            summaries[0].to_str().unwrap(),
            summaries[0].to_str().unwrap(),
            "--summary",
            partial.to_str().unwrap(),
        ],
        &[],
    )
    .output()
    .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("given twice"), "{}", text(&o));
    partial
}

#[test]
fn shards_from_slurm_and_kubernetes_write_what_one_run_writes_and_merge_into_its_report() {
    let tmp = tmpdir("cluster");
    let dir = tmp.path();
    let poses = dir.join("poses");
    std::fs::create_dir_all(&poses).unwrap();
    for k in 0..5 {
        kit_pose(31, &format!("seen:{k}"), &poses.join(format!("p{k}.obj")));
    }
    let whole_dir = dir.join("whole");
    let o = npt_in(&batch_args(&poses, &whole_dir, &[]), &[])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let whole = json(&whole_dir.join("npt-batch-summary.json"));
    assert_eq!(whole["ok"], 5, "{whole:#}");

    // A Slurm array numbered from 1 (sbatch --array=1-3): tasks 1, 2, 3 are shards 0, 1, 2.
    let slurm_dir = dir.join("slurm");
    let commands = (1..=3)
        .map(|id: usize| {
            let env = [
                ("SLURM_JOB_ID", format!("{}", 900 + id)),
                ("SLURM_ARRAY_JOB_ID", "900".into()),
                ("SLURM_ARRAY_TASK_ID", id.to_string()),
                ("SLURM_ARRAY_TASK_MIN", "1".into()),
                ("SLURM_ARRAY_TASK_MAX", "3".into()),
                ("SLURM_ARRAY_TASK_STEP", "1".into()),
                ("SLURM_ARRAY_TASK_COUNT", "3".into()),
            ];
            npt_in(&batch_args(&poses, &slurm_dir, &["--shard", "auto"]), &env)
        })
        .collect();
    let runs = run_shards(commands);
    for (i, o) in runs.iter().enumerate() {
        let said = format!(
            "shard {i}/3 from Slurm (SLURM_ARRAY_TASK_ID={}, SLURM_ARRAY_TASK_MIN=1, \
             SLURM_ARRAY_TASK_COUNT=3)",
            i + 1
        );
        assert!(text(o).contains(&said), "{}", text(o));
    }
    let summaries: Vec<PathBuf> = (0..3)
        .map(|i| slurm_dir.join(format!("npt-batch-summary-shard-{i}-of-3.json")))
        .collect();
    let parts: Vec<Value> = summaries.iter().map(|p| json(p)).collect();
    for (i, s) in parts.iter().enumerate() {
        assert_eq!(s["shard"], format!("{i}/3"));
        assert!(s["shard_from"].as_str().unwrap().contains("Slurm"), "{s:#}");
    }
    assert_items_once(&parts, &whole);
    assert_same_outputs(&slurm_dir, &whole_dir);
    // Merged beside the shard summaries (the default).
    let mut args = vec!["batch", "--merge"];
    args.extend(summaries.iter().map(|p| p.to_str().unwrap()));
    let o = npt_in(&args, &[]).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("5 ok, 0 skipped, 0 failed") && text(&o).contains("3 of 3 shard(s)"),
        "{}",
        text(&o)
    );
    let merged = json(&slurm_dir.join("npt-batch-summary.json"));
    assert_same_report(&merged, &slurm_dir, &whole, &whole_dir);
    assert_eq!(merged["shards"], 3);

    let partial = bad_merges_are_reported(dir, &summaries, &parts);

    // A Kubernetes Indexed Job of 2 completions: JOB_COMPLETION_INDEX and --shards 2.
    let kube_dir = dir.join("kube");
    let commands = (0..2)
        .map(|i: usize| {
            let env = [("JOB_COMPLETION_INDEX", i.to_string())];
            let extra = ["--shard", "auto", "--shards", "2"];
            npt_in(&batch_args(&poses, &kube_dir, &extra), &env)
        })
        .collect();
    let runs = run_shards(commands);
    for (i, o) in runs.iter().enumerate() {
        let said = format!("shard {i}/2 from Kubernetes (JOB_COMPLETION_INDEX={i}, --shards 2)");
        assert!(text(o).contains(&said), "{}", text(o));
    }
    let summaries: Vec<PathBuf> = (0..2)
        .map(|i| kube_dir.join(format!("npt-batch-summary-shard-{i}-of-2.json")))
        .collect();
    let parts: Vec<Value> = summaries.iter().map(|p| json(p)).collect();
    assert_items_once(&parts, &whole);
    assert_same_outputs(&kube_dir, &whole_dir);
    let report = dir.join("kube-report.json");
    let o = npt_in(
        &[
            "batch",
            "--merge",
            summaries[1].to_str().unwrap(),
            summaries[0].to_str().unwrap(),
            "--summary",
            report.to_str().unwrap(),
        ],
        &[],
    )
    .output()
    .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert_same_report(&json(&report), &kube_dir, &whole, &whole_dir);
    // Shards of two different jobs (3 and 2 shards) do not merge.
    let o = npt_in(
        &[
            "batch",
            "--merge",
            summaries[0].to_str().unwrap(),
            slurm_dir
                .join("npt-batch-summary-shard-1-of-3.json")
                .to_str()
                .unwrap(),
            "--summary",
            partial.to_str().unwrap(),
        ],
        &[],
    )
    .output()
    .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("not shards of one job"), "{}", text(&o));
}

#[test]
fn shard_auto_refuses_what_it_cannot_use_before_running_anything() {
    let tmp = tmpdir("cluster-refusals");
    let dir = tmp.path();
    // No pose sources are read before the shard is known: these paths need not exist.
    let poses = dir.join("poses");
    let out = dir.join("out");
    let run = |extra: &[&str], env: &[(&str, String)]| {
        let o = npt_in(&batch_args(&poses, &out, extra), env)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(1), "{}", text(&o));
        text(&o)
    };
    // No scheduler: the error names every variable it looked for.
    let e = run(&["--shard", "auto"], &[]);
    for k in &SCHEDULER_VARS[2..] {
        assert!(e.contains(k), "{e}");
    }
    // Kubernetes does not say how many shards: --shards is required.
    let e = run(
        &["--shard", "auto"],
        &[("JOB_COMPLETION_INDEX", "1".into())],
    );
    assert!(e.contains("--shards N"), "{e}");
    let e = run(
        &["--shard", "auto", "--shards", "2"],
        &[("JOB_COMPLETION_INDEX", "2".into())],
    );
    assert!(e.contains("out of range"), "{e}");
    // sbatch --array=0-15:2: IDs 0, 2, ... 14; numbering them 0..7 would be a guess.
    let stepped = [
        ("SLURM_ARRAY_TASK_ID", "4".to_string()),
        ("SLURM_ARRAY_TASK_MIN", "0".into()),
        ("SLURM_ARRAY_TASK_MAX", "14".into()),
        ("SLURM_ARRAY_TASK_STEP", "2".into()),
        ("SLURM_ARRAY_TASK_COUNT", "8".into()),
    ];
    let e = run(&["--shard", "auto"], &stepped);
    assert!(e.contains("SLURM_ARRAY_TASK_STEP=2"), "{e}");
    // An explicit --shard ignores the environment (and --shards must agree with it).
    let e = run(&["--shard", "1/2", "--shards", "3"], &stepped);
    assert!(e.contains("disagree"), "{e}");
    assert!(!out.exists(), "nothing was written");
}

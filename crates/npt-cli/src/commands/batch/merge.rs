//! `npt batch --merge`: the summaries of a job's shards, checked to be one job's, summed into one
//! report in the order of the unsharded job.

use super::shard::{parse_shard, Shard};
use super::summary::{ItemReport, Tally, Unlisted, SUMMARY_NAME};
use anyhow::{bail, Context, Result};
use npt_mesh::write_atomic;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// A shard's summary as `npt batch` writes it (`summary::Summary`).
#[derive(serde::Deserialize, Debug)]
pub struct ShardSummary {
    identity: PathBuf,
    shard: Option<String>,
    /// Absent in summaries of npt versions before it.
    #[serde(default)]
    items_fingerprint: Option<String>,
    items_total: usize,
    ok: usize,
    skipped: usize,
    failed: usize,
    pending: usize,
    complete: bool,
    output_bytes: u64,
    model: String,
    backend: String,
    #[serde(default)]
    unlisted_folders: Vec<Unlisted>,
    items: Vec<ItemReport>,
}

/// The merged report: an unsharded summary's fields (so a reader of one reads the other), and
/// which shards it is made of.
#[derive(serde::Serialize, Debug)]
pub struct Merged {
    /// The schema version of the items' `report` objects ([`crate::report::REPORT_VERSION`]).
    report_version: u32,
    identity: PathBuf,
    /// Always null: this is the whole job.
    shard: Option<String>,
    shards: usize,
    /// Shard summaries merged, by shard index.
    merged_from: Vec<PathBuf>,
    /// Shards with no summary given: their items are in no count but `missing_items`.
    missing_shards: Vec<usize>,
    /// Shards whose summary says `"complete": false` (stopped, or still running).
    incomplete_shards: Vec<usize>,
    items_fingerprint: Option<String>,
    items_total: usize,
    pub ok: usize,
    pub skipped: usize,
    pub failed: usize,
    pub pending: usize,
    /// Items of the missing shards (ok + skipped + failed + pending + missing_items = items_total).
    pub missing_items: usize,
    /// False unless every shard is here and complete.
    pub complete: bool,
    pub output_bytes: u64,
    model: String,
    backend: String,
    unlisted_folders: Vec<Unlisted>,
    /// Every item of the merged shards, in the order of the unsharded job.
    items: Vec<ItemReport>,
}

/// How many items of a job of `total` shard `s` takes (every N-th, starting at its index).
fn shard_items(total: usize, s: Shard) -> usize {
    (total + s.count - 1 - s.index) / s.count
}

/// What every shard of one job agrees on, as the first summary given says it.
struct JobKey {
    /// The first summary's file, named when another disagrees with it.
    file: PathBuf,
    shards: usize,
    items_total: usize,
    identity: PathBuf,
    items_fingerprint: Option<String>,
}

/// The shard a summary says it is (an error naming `file` unless it is one).
fn shard_of(file: &Path, s: &ShardSummary) -> Result<Shard> {
    let text = s.shard.as_deref().with_context(|| {
        format!(
            "{} is not a shard's summary (\"shard\": null): merge the \
             npt-batch-summary-shard-I-of-N.json files",
            file.display()
        )
    })?;
    parse_shard(text).map_err(|e| anyhow::anyhow!("{}: \"shard\": {text:?}: {e}", file.display()))
}

impl JobKey {
    /// Checks shard `sh`'s summary `s` (from `file`) is of this job: same shard count, item count,
    /// identity and item list, and the number of items shard `sh` takes.
    fn check(&self, file: &Path, s: &ShardSummary, sh: Shard) -> Result<()> {
        let (n, total) = (self.shards, self.items_total);
        let other = |what: &str, a: &dyn std::fmt::Display, b: &dyn std::fmt::Display| {
            anyhow::anyhow!(
                "{} and {} are not shards of one job: {what} {a} vs {b}",
                self.file.display(),
                file.display()
            )
        };
        if sh.count != n {
            return Err(other("shard counts", &n, &sh.count));
        }
        if s.items_total != total {
            return Err(other("item counts", &total, &s.items_total));
        }
        if s.identity != self.identity {
            return Err(other(
                "identities",
                &self.identity.display(),
                &s.identity.display(),
            ));
        }
        if let (Some(a), Some(b)) = (&self.items_fingerprint, &s.items_fingerprint) {
            if a != b {
                return Err(other(
                    "item lists (the pose sources changed between the shards' runs, or other \
                     --poses) with fingerprints",
                    a,
                    b,
                ));
            }
        }
        let want = shard_items(total, sh);
        if s.items.len() != want {
            bail!(
                "{}: shard {sh} lists {} item(s), but shard {sh} of a job of {total} has {want}",
                file.display(),
                s.items.len()
            );
        }
        Ok(())
    }
}

/// The summaries given, by shard index (`None`: no summary for that shard).
type ByIndex = Vec<Option<(PathBuf, ShardSummary)>>;

/// Checks every summary is a shard of the first one's job, each index at most once, and files
/// them by shard index.
fn index_shards(parts: Vec<(PathBuf, ShardSummary)>) -> Result<(JobKey, ByIndex)> {
    let Some((first_file, first)) = parts.first() else {
        bail!("no shard summaries to merge");
    };
    let key = JobKey {
        shards: shard_of(first_file, first)?.count,
        items_total: first.items_total,
        identity: first.identity.clone(),
        items_fingerprint: first.items_fingerprint.clone(),
        file: first_file.clone(),
    };
    let mut by_index: ByIndex = (0..key.shards).map(|_| None).collect();
    for (file, s) in parts {
        let sh = shard_of(&file, &s)?;
        key.check(&file, &s, sh)?;
        if let Some((prev, _)) = &by_index[sh.index] {
            bail!(
                "shard {sh} is given twice: {} and {}",
                prev.display(),
                file.display()
            );
        }
        by_index[sh.index] = Some((file, s));
    }
    Ok((key, by_index))
}

/// Checks shard `index` of `n`'s items: none already `seen` in an earlier shard (each is added),
/// and its totals those of its items (a summary whose totals disagree with its own items was
/// edited or cut short).
fn check_items(
    file: &Path,
    s: &ShardSummary,
    index: usize,
    n: usize,
    seen: &mut HashMap<PathBuf, usize>,
) -> Result<()> {
    for item in &s.items {
        if let Some(prev) = seen.insert(item.input().to_path_buf(), index) {
            bail!(
                "{} is listed twice, in shards {prev} and {index} of {n}",
                item.input().display()
            );
        }
    }
    let t = Tally::of(&s.items);
    let said = Tally {
        ok: s.ok,
        skipped: s.skipped,
        failed: s.failed,
        pending: s.pending,
        output_bytes: s.output_bytes,
    };
    if t != said {
        bail!(
            "{}: its totals ({} ok, {} skipped, {} failed, {} pending, {} bytes) disagree \
             with its items ({} ok, {} skipped, {} failed, {} pending, {} bytes)",
            file.display(),
            s.ok,
            s.skipped,
            s.failed,
            s.pending,
            s.output_bytes,
            t.ok,
            t.skipped,
            t.failed,
            t.pending,
            t.output_bytes
        );
    }
    Ok(())
}

/// Pushes `v` onto `list` unless it is there already.
fn push_new<T: PartialEq + Clone>(list: &mut Vec<T>, v: &T) {
    if !list.contains(v) {
        list.push(v.clone());
    }
}

impl Merged {
    /// The report of no shard yet, of the job `key` names.
    fn empty(key: JobKey) -> Self {
        Merged {
            report_version: crate::report::REPORT_VERSION,
            identity: key.identity,
            shard: None,
            shards: key.shards,
            merged_from: Vec::new(),
            missing_shards: Vec::new(),
            incomplete_shards: Vec::new(),
            items_fingerprint: None,
            items_total: key.items_total,
            ok: 0,
            skipped: 0,
            failed: 0,
            pending: 0,
            missing_items: 0,
            complete: false,
            output_bytes: 0,
            model: String::new(),
            backend: String::new(),
            unlisted_folders: Vec::new(),
            items: Vec::new(),
        }
    }

    /// Adds shard `index`'s summary `s` (from `file`) to the totals; its model and backend go to
    /// `models` and `backends` (each once).
    fn add(
        &mut self,
        index: usize,
        file: &Path,
        s: &ShardSummary,
        models: &mut Vec<String>,
        backends: &mut Vec<String>,
    ) {
        self.ok += s.ok;
        self.skipped += s.skipped;
        self.failed += s.failed;
        self.pending += s.pending;
        self.output_bytes += s.output_bytes;
        if !s.complete || s.pending > 0 {
            self.incomplete_shards.push(index);
        }
        self.merged_from.push(file.to_path_buf());
        self.items_fingerprint = self
            .items_fingerprint
            .take()
            .or(s.items_fingerprint.clone());
        push_new(models, &s.model);
        push_new(backends, &s.backend);
        // Every shard lists the job's unlisted folders (each lists the whole job's sources).
        for u in &s.unlisted_folders {
            push_new(&mut self.unlisted_folders, u);
        }
    }
}

/// Every item of the shards given in the order of the unsharded job: item j of shard i is item
/// j*N + i of the job, so the shards' lists interleave back.
fn interleave(by_index: &ByIndex) -> Vec<ItemReport> {
    let longest = by_index
        .iter()
        .flatten()
        .map(|(_, s)| s.items.len())
        .max()
        .unwrap_or(0);
    let mut items = Vec::new();
    for j in 0..longest {
        for (_, s) in by_index.iter().flatten() {
            if let Some(item) = s.items.get(j) {
                items.push(item.clone());
            }
        }
    }
    items
}

/// Merges shard summaries (file name, parsed summary) after checking they are shards of one job:
/// same identity, item list (fingerprint), item count and shard count, distinct indices, each
/// with the items its index takes, no item twice. Missing and incomplete shards make the result
/// incomplete; anything that says "not one job" is an error.
pub fn merge_summaries(parts: Vec<(PathBuf, ShardSummary)>) -> Result<Merged> {
    let (key, by_index) = index_shards(parts)?;
    let (n, total) = (key.shards, key.items_total);
    let mut m = Merged::empty(key);
    let (mut models, mut backends) = (Vec::<String>::new(), Vec::<String>::new());
    let mut seen = HashMap::<PathBuf, usize>::new();
    for (index, part) in by_index.iter().enumerate() {
        let Some((file, s)) = part else {
            m.missing_shards.push(index);
            m.missing_items += shard_items(total, Shard { index, count: n });
            continue;
        };
        check_items(file, s, index, n, &mut seen)?;
        m.add(index, file, s, &mut models, &mut backends);
    }
    if models.len() > 1 {
        eprintln!(
            "warning: the shards ran with different models: {}",
            models.join("; ")
        );
    }
    m.model = models.join("; ");
    m.backend = backends.join("; ");
    m.items = interleave(&by_index);
    m.complete = m.missing_shards.is_empty() && m.incomplete_shards.is_empty();
    Ok(m)
}

/// `npt batch --merge`: reads the shard summaries, writes the merged report (atomically) to
/// `out` (default: beside the first summary), prints the totals. An error (exit 1) when shards
/// are missing or incomplete, or items failed, after the report is written.
pub fn merge(files: &[PathBuf], out: Option<&Path>) -> Result<()> {
    let mut parts = Vec::new();
    for f in files {
        let text = std::fs::read(f).with_context(|| format!("cannot read {}", f.display()))?;
        let s: ShardSummary = serde_json::from_slice(&text)
            .with_context(|| format!("{} is not an npt batch summary", f.display()))?;
        parts.push((f.clone(), s));
    }
    let out = out.map(Path::to_path_buf).unwrap_or_else(|| {
        let dir = files[0].parent().unwrap_or(Path::new(""));
        dir.join(SUMMARY_NAME)
    });
    let same = |a: &Path, b: &Path| match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    };
    if let Some(f) = files.iter().find(|f| same(f, &out)) {
        bail!(
            "the merged report would replace {}, one of the summaries merged: pass --summary FILE",
            f.display()
        );
    }
    let m = merge_summaries(parts)?;
    let text = serde_json::to_string_pretty(&m).context("cannot encode the merged summary")?;
    write_atomic(&out, text.as_bytes())
        .with_context(|| format!("cannot write {}", out.display()))?;
    let mut counts = format!("{} ok, {} skipped, {} failed", m.ok, m.skipped, m.failed);
    if m.pending > 0 {
        counts += &format!(", {} pending", m.pending);
    }
    if m.missing_items > 0 {
        counts += &format!(", {} in missing shards", m.missing_items);
    }
    println!(
        "{counts}, {} written; {} of {} shard(s) merged into {}",
        crate::convert::human_bytes(m.output_bytes),
        m.merged_from.len(),
        m.shards,
        out.display()
    );
    let list = |v: &[usize]| {
        v.iter()
            .map(|i| format!("{i}/{}", m.shards))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut problems = Vec::new();
    if !m.missing_shards.is_empty() {
        problems.push(format!(
            "no summary for shard(s) {}",
            list(&m.missing_shards)
        ));
    }
    if !m.incomplete_shards.is_empty() {
        problems.push(format!(
            "shard(s) {} did not finish (\"complete\": false)",
            list(&m.incomplete_shards)
        ));
    }
    if !problems.is_empty() {
        bail!(
            "the job is incomplete: {}; run those shards (npt batch ... --shard I/N; finished \
             outputs are skipped) and merge again",
            problems.join("; ")
        );
    }
    if m.failed > 0 {
        bail!("{} of {} item(s) failed", m.failed, m.items_total);
    }
    if !m.unlisted_folders.is_empty() {
        bail!(
            "{} sub-folder(s) could not be listed (unlisted_folders in {})",
            m.unlisted_folders.len(),
            out.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::commands::batch::summary::Summary;

    /// Shard `index` of `count` of a job of `total` items, its items `inputs`, each `ok` with
    /// 10 bytes.
    fn summary(
        index: usize,
        count: usize,
        total: usize,
        inputs: &[String],
    ) -> (PathBuf, ShardSummary) {
        let items: Vec<serde_json::Value> = inputs
            .iter()
            .map(|input| {
                serde_json::json!({
                    "status": "ok", "input": input, "frames": 1, "seconds": 0.1,
                    "outputs": [input.replace(".obj", ".glb")], "bytes": 10,
                    "correspondence": "c", "identity_facing": "+z", "pose_facing": "+z",
                    "edge_distortion": 0.02, "implausible": false,
                })
            })
            .collect();
        let s = serde_json::json!({
            "identity": "me.obj", "shard": format!("{index}/{count}"), "items_total": total,
            "items_fingerprint": "f", "ok": items.len(), "skipped": 0, "failed": 0,
            "pending": 0, "complete": true, "output_bytes": 10 * items.len(),
            "model": "m", "backend": "cpu", "unlisted_folders": [], "items": items,
        });
        (
            PathBuf::from(format!("s{index}.json")),
            serde_json::from_value(s).unwrap(),
        )
    }

    /// Shard `index` of `count` of a job of `total` items `p0.obj`...
    fn part(index: usize, count: usize, total: usize) -> (PathBuf, ShardSummary) {
        let inputs: Vec<String> = (index..total)
            .step_by(count)
            .map(|k| format!("p{k}.obj"))
            .collect();
        summary(index, count, total, &inputs)
    }

    fn inputs(m: &Merged) -> Vec<String> {
        m.items
            .iter()
            .map(|i| i.input().to_string_lossy().into_owned())
            .collect()
    }

    #[test]
    fn merging_restores_the_job_order_and_sums() {
        let m = merge_summaries(vec![part(2, 3, 7), part(0, 3, 7), part(1, 3, 7)]).unwrap();
        assert!(m.complete);
        assert_eq!((m.ok, m.output_bytes, m.missing_items), (7, 70, 0));
        let want: Vec<String> = (0..7).map(|k| format!("p{k}.obj")).collect();
        assert_eq!(inputs(&m), want);
        // More shards than items: the empty shards merge too.
        let m = merge_summaries((0..4).map(|i| part(i, 4, 2)).collect()).unwrap();
        assert!(m.complete);
        assert_eq!(m.ok, 2);
    }

    #[test]
    fn missing_and_incomplete_shards_make_it_incomplete() {
        let m = merge_summaries(vec![part(0, 3, 7), part(2, 3, 7)]).unwrap();
        assert!(!m.complete);
        assert_eq!(m.missing_shards, [1]);
        assert_eq!((m.ok, m.missing_items), (5, 2));
        let mut p = part(1, 3, 7);
        p.1.complete = false;
        let m = merge_summaries(vec![part(0, 3, 7), p, part(2, 3, 7)]).unwrap();
        assert!(!m.complete);
        assert_eq!(m.incomplete_shards, [1]);
    }

    #[test]
    fn shards_of_other_jobs_or_twice_are_refused() {
        let err = |parts| format!("{:#}", merge_summaries(parts).unwrap_err());
        assert!(err(vec![part(0, 2, 7), part(1, 3, 7)]).contains("shard counts"));
        assert!(err(vec![part(0, 2, 7), part(1, 2, 8)]).contains("item counts"));
        assert!(err(vec![part(0, 2, 7), part(0, 2, 7)]).contains("given twice"));
        let mut other = part(1, 2, 7);
        other.1.identity = "you.obj".into();
        assert!(err(vec![part(0, 2, 7), other]).contains("identities"));
        let mut other = part(1, 2, 7);
        other.1.items_fingerprint = Some("g".into());
        assert!(err(vec![part(0, 2, 7), other]).contains("item lists"));
        // An item in two shards (a summary edited by hand, or of a changed folder).
        let twice = summary(1, 2, 4, &["p0.obj".into(), "p3.obj".into()]);
        assert!(err(vec![part(0, 2, 4), twice]).contains("listed twice"));
        let mut short = part(1, 2, 7);
        short.1.items.pop();
        assert!(err(vec![part(0, 2, 7), short]).contains("lists 2 item(s)"));
        let mut unsharded = part(0, 1, 3);
        unsharded.1.shard = None;
        assert!(err(vec![unsharded]).contains("not a shard's summary"));
        let mut edited = part(0, 1, 3);
        edited.1.ok = 2;
        assert!(err(vec![edited]).contains("disagree"));
    }

    #[test]
    fn a_summary_reads_back_as_a_shard_summary() {
        // `--merge` reads what `write_summary` writes: the two structs must stay in step.
        let report = crate::report::tests::sample();
        let items = vec![
            ItemReport::Skipped {
                input: "p0.obj".into(),
                seconds: 0.0,
                outputs: vec!["out/p0.glb".into()],
                reason: "output exists (use --overwrite)".into(),
            },
            ItemReport::Pending {
                input: "p2.obj".into(),
            },
            ItemReport::Ok {
                input: "p4.obj".into(),
                frames: 1,
                seconds: 0.5,
                outputs: vec!["out/p4.glb".into()],
                bytes: 10,
                correspondence: report.route.description.clone(),
                identity_facing: "+z".into(),
                pose_facing: "+z".into(),
                edge_distortion: Some(0.04),
                raw_edge_distortion: Some(0.26),
                implausible: false,
                report: Some(Box::new(report.clone())),
            },
        ];
        let s = Summary {
            report_version: crate::report::REPORT_VERSION,
            identity: Path::new("me.obj"),
            shard: Some("0/2".into()),
            shard_from: Some("from Slurm (SLURM_ARRAY_TASK_ID=0)"),
            items_fingerprint: "0123456789abcdef",
            items_total: 5,
            ok: 1,
            skipped: 1,
            failed: 0,
            pending: 1,
            complete: false,
            output_bytes: 10,
            model: "m",
            backend: "cpu".into(),
            unlisted_folders: &[],
            items,
        };
        let back: ShardSummary = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
        let m = merge_summaries(vec![("s0.json".into(), back)]).unwrap();
        assert_eq!((m.ok, m.skipped, m.pending, m.missing_items), (1, 1, 1, 2));
        // The item's report comes through the merge as it was written.
        let merged = serde_json::to_value(&m).unwrap();
        assert_eq!(merged["report_version"], crate::report::REPORT_VERSION);
        let ok = &merged["items"][2];
        assert_eq!(ok["status"], "ok");
        assert_eq!(ok["report"], serde_json::to_value(&report).unwrap());
        assert_eq!(ok["raw_edge_distortion"], 0.26);
        assert!(!m.complete);
    }
}

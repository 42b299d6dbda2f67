//! `npt batch`: one identity onto many pose sources (files, folders, globs, animations).

use super::shard::{self, Shard, ShardArg};
use crate::convert::{Converter, JobArgs, Layout, Route};
use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use npt_geom::facing::Facing;
use npt_mesh::claim::{claim, Claim, ClaimError};
use npt_mesh::{extension_of, load_pose_sequence, write_atomic, PoseSequence, SequenceOptions};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Put one identity into every pose of many pose sources.
///
/// Each pose source (a mesh, or an animated glTF) gives one output in OUTDIR named after it: a
/// posed mesh, or an animated .glb for an animation (or a folder of frames with `--split`).
/// Outputs are written atomically (temporary file, then rename), so a killed run never leaves a
/// broken file; existing outputs are skipped unless `--overwrite`. A bad input is reported and the
/// run goes on; a JSON summary lists every item with its status, time and error, rewritten as the
/// job goes (`"complete": false` and `pending` items until it ends), so a job killed by a time
/// limit still says what it finished. Two jobs pointed at one folder never write an output twice:
/// each output is claimed (a lock the system drops when its process ends) while it is made, and
/// a job that finds an output claimed skips it and says which job holds it; a second job with the
/// same summary file refuses to start. Exit status: 0
/// when every item succeeded or was skipped, 1 when any failed (or the job could not start).
///
/// On a cluster, `--shard auto` runs the share of one Slurm array task or Kubernetes Indexed Job
/// pod, and `--merge` joins the shards' summaries into one report (docs/CLUSTER.md).
#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:
  npt batch --identity me.obj --poses poses/ -o out/
  npt batch --identity me.glb --poses 'captures/*.glb' --format glb -o out/ --fps 24
  npt batch --identity me.obj --poses poses/ -o out/ --shard 3/16     # one of 16 machines
  npt batch --identity me.obj --poses poses/ -o out/ --shard auto     # in a Slurm array job
  npt batch --identity me.obj --poses poses/ -o out/ --shard auto --shards 16   # Kubernetes
  npt batch --merge out/npt-batch-summary-shard-*-of-16.json          # then: one report
Sharding: items are sorted by path and shard I of N (0 <= I < N) takes every N-th one, starting at
I, so N machines split a job without talking to each other. `--shard auto` takes I and N from
the scheduler and prints which it used:
  Slurm array job: I = SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN, N = SLURM_ARRAY_TASK_COUNT.
    The array must be contiguous (--array=0-15 or 1-16; a step or a list would leave shards
    nobody runs, and is refused). With --shards N and an array that is not N contiguous tasks
    (a rerun of chosen shards: --array=3,7 --shards 16), each array ID is the shard index itself.
  Kubernetes Indexed Job: I = JOB_COMPLETION_INDEX, N = --shards (required: Kubernetes does not
    export the Job's completions).
Merging: --merge checks the summaries are shards of one job (identity, item list, item and shard
counts, each index once, no item twice), sums them into one summary (--summary, else -o
OUTDIR/npt-batch-summary.json, else beside the first summary) and exits 1 when a shard is missing
or incomplete (`complete: false`) or any item failed.")]
pub struct Args {
    /// Identity mesh (.obj, .gltf, .glb).
    #[arg(long, required_unless_present = "merge")]
    pub identity: Option<PathBuf>,
    /// Pose sources: files, folders (their mesh files: .obj, .gltf, .glb) or glob patterns
    /// ('poses/walk_*'; like folders, they take mesh files only).
    #[arg(long, num_args = 1.., required_unless_present = "merge")]
    pub poses: Vec<PathBuf>,
    /// Output folder (created). With --merge: where the merged summary goes.
    #[arg(short, long, required_unless_present = "merge")]
    pub output: Option<PathBuf>,
    /// Output file type.
    #[arg(long, default_value = "glb", value_parser = ["obj", "glb", "gltf"])]
    pub format: String,
    /// Look into sub-folders of folder arguments too (a linked folder once; one that cannot be
    /// listed is reported in the summary and fails the job, the rest still runs).
    #[arg(long)]
    pub recursive: bool,
    /// Replace outputs that exist (default: skip them).
    #[arg(long)]
    pub overwrite: bool,
    /// For animations: one file per frame in a folder instead of one animated file.
    #[arg(long)]
    pub split: bool,
    /// Run shard I of N (0-based): every N-th item starting at I, after sorting by path; `auto`:
    /// I and N from a Slurm array job or a Kubernetes Indexed Job (see below).
    #[arg(long, value_name = "I/N|auto", value_parser = shard::parse_shard_arg)]
    pub shard: Option<ShardArg>,
    /// The number of shards, for `--shard auto` where the scheduler does not say it (Kubernetes)
    /// or the array is not the whole job (Slurm).
    #[arg(long, value_name = "N", requires = "shard", value_parser = shard::parse_count)]
    pub shards: Option<usize>,
    /// Merge these shard summaries (npt-batch-summary-shard-I-of-N.json) into one report instead
    /// of running anything.
    #[arg(long, value_name = "SUMMARY", num_args = 1.., conflicts_with_all = ["identity", "poses", "shard"])]
    pub merge: Vec<PathBuf>,
    /// Where the JSON summary goes (default: OUTDIR/npt-batch-summary[-shard-I-of-N].json; with
    /// --merge, OUTDIR/npt-batch-summary.json with OUTDIR from -o or the first summary's folder).
    #[arg(long)]
    pub summary: Option<PathBuf>,
    #[command(flatten)]
    pub job: JobArgs,
}

/// The summary of an unsharded job, and of a merge.
pub const SUMMARY_NAME: &str = "npt-batch-summary.json";

const MESH_EXTENSIONS: [&str; 3] = ["obj", "gltf", "glb"];

fn is_mesh(p: &Path) -> bool {
    MESH_EXTENSIONS.contains(&extension_of(p).as_str())
}

/// One pose source and the name of its output, relative to the output folder, without extension.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Source {
    pub path: PathBuf,
    /// The file stem, under the sub-folders it was found in below a folder argument (so
    /// `poses/a/walk.glb` and `poses/b/walk.glb` from `--poses poses --recursive` stay apart).
    pub name: PathBuf,
}

/// A sub-folder that `--recursive` could not list: reported in the summary, and the job fails,
/// but the rest of the job runs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Unlisted {
    pub folder: PathBuf,
    pub error: String,
}

/// The pose sources a job found, and the sub-folders it could not look into.
#[derive(Debug)]
pub struct Collected {
    pub sources: Vec<Source>,
    pub unlisted: Vec<Unlisted>,
}

/// Expands files, folders and globs into a sorted, de-duplicated list of pose sources. A folder
/// or pattern that yields no mesh file, or a folder argument that cannot be listed, is an error
/// (a job that would do nothing); a sub-folder that cannot be listed is only reported.
pub fn collect_sources(args: &[PathBuf], recursive: bool) -> Result<Collected> {
    let mut out = Vec::new();
    let mut unlisted = Vec::new();
    for a in args {
        let s = a.to_string_lossy();
        let before = out.len();
        if s.contains(['*', '?', '[']) {
            let mut found = Vec::new();
            glob_into(a, &mut found)?;
            out.extend(found.into_iter().map(|p| Source {
                name: stem(&p),
                path: p,
            }));
            if out.len() == before {
                bail!("{} matches no mesh file", a.display());
            }
        } else if a.is_dir() {
            let mut found = Vec::new();
            let unlisted_before = unlisted.len();
            walk(a, recursive, &list_dir, &mut found, &mut unlisted)?;
            out.extend(found.into_iter().map(|p| {
                let rel = p.strip_prefix(a).unwrap_or(&p);
                let name = rel.parent().unwrap_or(Path::new("")).join(stem(&p));
                Source { path: p, name }
            }));
            if out.len() == before {
                let hint = match unlisted[unlisted_before..].first() {
                    Some(u) => format!("; cannot list {}: {}", u.folder.display(), u.error),
                    None if recursive => String::new(),
                    None => "; --recursive looks into sub-folders".into(),
                };
                bail!(
                    "{} holds no mesh file (.obj, .gltf, .glb){hint}",
                    a.display()
                );
            }
        } else {
            // Missing files are kept: they fail as items, reported in the summary.
            out.push(Source {
                name: stem(a),
                path: a.clone(),
            });
        }
    }
    out.sort();
    out.dedup_by(|a, b| a.path == b.path);
    Ok(Collected {
        sources: out,
        unlisted,
    })
}

fn stem(p: &Path) -> PathBuf {
    PathBuf::from(
        p.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "pose".into()),
    )
}

/// For each source, the other sources whose output would land on the same path. Computed over
/// the whole item list before sharding, so every shard sees the same clashes and fails them the
/// same way instead of one shard skipping or overwriting another's output.
fn output_clashes(items: &[Item]) -> Vec<Vec<usize>> {
    let mut by_key: std::collections::HashMap<PathBuf, Vec<usize>> = Default::default();
    for (k, it) in items.iter().enumerate() {
        by_key.entry(it.layout.key()).or_default().push(k);
    }
    items
        .iter()
        .enumerate()
        .map(|(k, it)| {
            by_key[&it.layout.key()]
                .iter()
                .copied()
                .filter(|&j| j != k)
                .collect()
        })
        .collect()
}

/// A folder's entries, each with whether it is a folder (following links).
type Lister = dyn Fn(&Path) -> std::io::Result<Vec<(PathBuf, bool)>>;

fn list_dir(dir: &Path) -> std::io::Result<Vec<(PathBuf, bool)>> {
    std::fs::read_dir(dir)?
        .map(|e| e.map(|e| e.path()).map(|p| (p.clone(), p.is_dir())))
        .collect()
}

/// The mesh files in `top` (and below it with `recursive`). Linked folders are followed once:
/// a link back up the tree would otherwise recurse until the path is too long. `top` itself must
/// be listable; a sub-folder that is not goes to `unlisted` and the walk goes on.
fn walk(
    top: &Path,
    recursive: bool,
    list: &Lister,
    out: &mut Vec<PathBuf>,
    unlisted: &mut Vec<Unlisted>,
) -> Result<()> {
    let canonical = |d: &Path| std::fs::canonicalize(d).unwrap_or_else(|_| d.to_path_buf());
    let mut seen = std::collections::HashSet::from([canonical(top)]);
    let mut todo = vec![top.to_path_buf()];
    while let Some(dir) = todo.pop() {
        let entries = match list(&dir) {
            Ok(entries) => entries,
            Err(e) if dir == top => {
                return Err(e).with_context(|| format!("cannot list {}", dir.display()))
            }
            Err(e) => {
                unlisted.push(Unlisted {
                    folder: dir,
                    error: e.to_string(),
                });
                continue;
            }
        };
        for (p, is_dir) in entries {
            if is_dir {
                if recursive && seen.insert(canonical(&p)) {
                    todo.push(p);
                }
            } else if is_mesh(&p) {
                out.push(p);
            }
        }
    }
    Ok(())
}

/// Globs with `*`, `?` and `[...]` in the last path component (shells usually expand these
/// already; quoting them lets npt do it, which also works on Windows).
fn glob_into(pattern: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    let dir = pattern
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let pat = pattern
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    if dir.to_string_lossy().contains(['*', '?', '[']) {
        bail!(
            "{}: wildcards only work in the file name",
            pattern.display()
        );
    }
    let entries =
        std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))?;
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        // Only mesh files, as a folder argument takes; hidden files (such as npt's own
        // `.NAME.tmp-PID` outputs in progress) only when the pattern asks for them.
        let hidden = name.starts_with('.') && !pat.starts_with('.');
        if p.is_file() && is_mesh(&p) && !hidden && wildcard(pat.as_bytes(), name.as_bytes()) {
            out.push(p);
        }
    }
    Ok(())
}

fn wildcard(p: &[u8], s: &[u8]) -> bool {
    match (p.first(), s.first()) {
        (None, None) => true,
        (Some(b'*'), _) => wildcard(&p[1..], s) || (!s.is_empty() && wildcard(p, &s[1..])),
        (Some(b'?'), Some(_)) => wildcard(&p[1..], &s[1..]),
        (Some(b'['), Some(&c)) => match p.iter().position(|&x| x == b']') {
            Some(end) if end > 1 => {
                let set = &p[1..end];
                let hit = set.contains(&c)
                    || set
                        .windows(3)
                        .any(|w| w[1] == b'-' && w[0] <= c && c <= w[2]);
                hit && wildcard(&p[end + 1..], &s[1..])
            }
            _ => c == b'[' && wildcard(&p[1..], &s[1..]),
        },
        (Some(&a), Some(&b)) => a == b && wildcard(&p[1..], &s[1..]),
        _ => false,
    }
}

#[derive(Clone)]
struct Item {
    input: PathBuf,
    layout: Layout,
}

enum Outcome {
    Ok {
        frames: usize,
        written: Vec<PathBuf>,
        placed: Placed,
    },
    Skipped(Skip),
    Failed(anyhow::Error),
}

/// Why an item was not run although nothing is wrong with it.
enum Skip {
    /// Its output is finished already.
    Exists,
    /// Another job is making its output (the claim's message).
    Claimed(String),
}

impl Skip {
    fn reason(&self) -> String {
        match self {
            Skip::Exists => "output exists (use --overwrite)".into(),
            Skip::Claimed(why) => why.clone(),
        }
    }
}

/// Seconds between rewrites of the summary while a job runs.
const SUMMARY_EVERY_S: f64 = 5.0;

/// `npt-batch-summary*.json`: the job, then one entry per item of this shard.
#[derive(serde::Serialize)]
struct Summary<'a> {
    identity: &'a Path,
    shard: Option<String>,
    /// How `--shard auto` found the shard (which scheduler, which variables).
    #[serde(skip_serializing_if = "Option::is_none")]
    shard_from: Option<&'a str>,
    /// Of the whole job's sorted inputs: shards of one job agree (`--merge` checks it).
    items_fingerprint: &'a str,
    /// Items of the whole job, before sharding.
    items_total: usize,
    ok: usize,
    skipped: usize,
    failed: usize,
    /// Items not run yet: the summary is rewritten while the job runs.
    pending: usize,
    /// False until every item of this shard has run.
    complete: bool,
    /// Bytes written by this shard's finished items.
    output_bytes: u64,
    model: &'a str,
    backend: String,
    /// Sub-folders `--recursive` could not list: what they hold was not run (the job fails).
    unlisted_folders: &'a [Unlisted],
    items: Vec<ItemReport>,
}

/// One item in a summary; `--merge` reads these back (`shard::ShardSummary`).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(tag = "status", rename_all = "lowercase")]
pub(crate) enum ItemReport {
    Ok {
        input: PathBuf,
        frames: usize,
        seconds: f64,
        outputs: Vec<PathBuf>,
        /// Bytes written for this item (all of its files).
        bytes: u64,
        /// How the identity's vertices were found on the pose mesh (`Route::describe`).
        correspondence: String,
        identity_facing: String,
        pose_facing: String,
        /// Of the first result against the identity mesh; `implausible` above the warning level.
        edge_distortion: Option<f64>,
        implausible: bool,
    },
    Skipped {
        input: PathBuf,
        seconds: f64,
        outputs: Vec<PathBuf>,
        reason: String,
    },
    Failed {
        input: PathBuf,
        #[serde(skip_serializing_if = "Option::is_none")]
        seconds: Option<f64>,
        error: String,
    },
    /// Not run yet (a summary written while the job runs, or by a job that was stopped).
    Pending { input: PathBuf },
}

impl ItemReport {
    fn new(item: &Item, outcome: Option<&(Outcome, f64)>) -> Self {
        let input = item.input.clone();
        match outcome {
            Some((
                Outcome::Ok {
                    frames,
                    written,
                    placed,
                },
                seconds,
            )) => ItemReport::Ok {
                input,
                frames: *frames,
                seconds: *seconds,
                bytes: crate::convert::bytes_of(written),
                outputs: written.clone(),
                correspondence: placed.route.describe().into(),
                identity_facing: placed.identity_facing.name().into(),
                pose_facing: placed.pose_facing.name().into(),
                edge_distortion: placed.edge_distortion,
                implausible: placed
                    .edge_distortion
                    .is_some_and(|d| d > npt_runtime::DISTORTION_WARNING),
            },
            Some((Outcome::Skipped(skip), seconds)) => ItemReport::Skipped {
                input,
                seconds: *seconds,
                outputs: vec![item.layout.key()],
                reason: skip.reason(),
            },
            Some((Outcome::Failed(e), seconds)) => ItemReport::Failed {
                input,
                seconds: Some(*seconds),
                error: format!("{e:#}"),
            },
            None => ItemReport::Pending { input },
        }
    }

    pub(crate) fn input(&self) -> &Path {
        match self {
            ItemReport::Ok { input, .. }
            | ItemReport::Skipped { input, .. }
            | ItemReport::Failed { input, .. }
            | ItemReport::Pending { input } => input,
        }
    }

    /// Bytes written for this item (0 unless ok).
    pub(crate) fn bytes(&self) -> u64 {
        match self {
            ItemReport::Ok { bytes, .. } => *bytes,
            _ => 0,
        }
    }
}

/// How one item's meshes were placed, and how plausible its first result is.
#[derive(Debug, Clone, Copy)]
struct Placed {
    route: Route,
    identity_facing: Facing,
    pose_facing: Facing,
    edge_distortion: Option<f64>,
}

fn run_one(conv: &mut Converter, item: &Item, seq: &PoseSequence) -> Outcome {
    let r = conv
        .transfer(seq.up, &seq.frames, &seq.triangles, |_| {})
        .and_then(|t| {
            let placed = Placed {
                route: t.route,
                identity_facing: t.identity_facing,
                pose_facing: t.pose_facing,
                edge_distortion: t.edge_distortion(),
            };
            let frames = t.frames.len();
            Ok((frames, conv.write(t.frames, seq, &item.layout)?, placed))
        });
    match r {
        Ok((frames, written, placed)) => Outcome::Ok {
            frames,
            written,
            placed,
        },
        Err(e) => Outcome::Failed(e),
    }
}

/// Every input of the whole job with its output layout (mirroring sub-folders), the inputs each
/// output clashes with, and which of them this shard takes.
fn plan_items(
    a: &Args,
    output: &Path,
    shard: Option<Shard>,
    sources: Vec<Source>,
) -> (Vec<Item>, Vec<(usize, Vec<usize>)>) {
    let all: Vec<Item> = sources
        .into_iter()
        .map(|s| {
            let layout = if a.split {
                Layout::Split {
                    dir: output.join(&s.name),
                    ext: a.format.clone(),
                }
            } else {
                let mut file = output.join(&s.name).into_os_string();
                file.push(format!(".{}", a.format));
                Layout::File(file.into())
            };
            Item {
                input: s.path,
                layout,
            }
        })
        .collect();
    // Clashes are found over the whole sorted list, before sharding: every shard agrees.
    let mine = output_clashes(&all)
        .into_iter()
        .enumerate()
        .filter(|(k, _)| shard.is_none_or(|s| k % s.count == s.index))
        .collect();
    (all, mine)
}

/// One batch run: the converter, this shard's items, what each came to, and the single-pose
/// items waiting to share a network batch.
struct Job<'a> {
    args: &'a Args,
    identity: &'a Path,
    output: &'a Path,
    shard: Option<Shard>,
    /// `--shard auto`'s account of where the shard came from.
    shard_from: Option<String>,
    fingerprint: String,
    conv: Converter,
    /// Every item of the whole job (clash messages name other shards' inputs too).
    all: &'a [Item],
    /// Sub-folders that could not be listed, for the summary.
    unlisted: &'a [Unlisted],
    /// This shard's items: index into `all`, and the indices their output clashes with.
    mine: Vec<(usize, Vec<usize>)>,
    bar: ProgressBar,
    outcomes: Vec<Option<(Outcome, f64)>>,
    /// The outputs this job is making now (claimed in `process`, released in `finish`).
    claims: Vec<Option<Claim>>,
    /// Single-pose items with the same vertex count and up axis: (item, source, load seconds).
    group: Vec<(usize, PoseSequence, f64)>,
    /// The model's description and the whole job's item count, for the summary.
    model: String,
    total: usize,
    /// When the summary was last rewritten while the job runs.
    summary_written: Instant,
}

impl Job<'_> {
    fn item(&self, k: usize) -> &Item {
        &self.all[self.mine[k].0]
    }

    fn finish(&mut self, k: usize, outcome: Outcome, secs: f64) {
        // Written (or given up): another job may take the output now.
        self.claims[k] = None;
        let input = self.item(k).input.display().to_string();
        match &outcome {
            Outcome::Failed(e) => self.bar.suspend(|| eprintln!("failed: {input}: {e:#}")),
            Outcome::Ok { placed, .. } => {
                if let Some(w) = placed
                    .edge_distortion
                    .and_then(npt_runtime::distortion_warning)
                {
                    self.bar.suspend(|| eprintln!("warning: {input}: {w}"));
                }
            }
            Outcome::Skipped(Skip::Claimed(why)) => {
                self.bar.suspend(|| eprintln!("skipped: {input}: {why}"))
            }
            Outcome::Skipped(Skip::Exists) => {}
        }
        self.outcomes[k] = Some((outcome, secs));
        self.bar.inc(1);
        // A few seconds apart: rewriting the whole summary after every item of a long job would
        // cost more than the items.
        if self.summary_written.elapsed().as_secs_f64() >= SUMMARY_EVERY_S {
            if let Err(e) = self.write_summary() {
                self.bar.suspend(|| eprintln!("warning: {e:#}"));
            }
            self.summary_written = Instant::now();
        }
    }

    /// Why item `k` must not run: its output clashes with another input's, another job is making
    /// it, it is finished already (unless --overwrite), or it is something else that --overwrite
    /// alone may replace. Otherwise the output is claimed for this job until `finish`.
    fn refusal(&mut self, k: usize) -> Option<Outcome> {
        let item = self.item(k);
        let out_key = item.layout.key();
        let clashes = &self.mine[k].1;
        if !clashes.is_empty() {
            let others: Vec<String> = clashes
                .iter()
                .map(|&j| self.all[j].input.display().to_string())
                .collect();
            return Some(Outcome::Failed(anyhow::anyhow!(
                "output {} would also be written from {}: rename one, or pass their folder \
                 with --recursive so outputs keep their sub-folders",
                out_key.display(),
                others.join(", ")
            )));
        }
        // Claimed before looking at the output: a job that finished it a moment ago has
        // renamed it into place before letting go of its claim.
        if let Some(dir) = out_key.parent() {
            if let Err(e) = std::fs::create_dir_all(dir) {
                return Some(Outcome::Failed(
                    anyhow::Error::new(e).context(format!("cannot create {}", dir.display())),
                ));
            }
        }
        match claim(&out_key) {
            Ok(c) => self.claims[k] = Some(c),
            Err(e @ ClaimError::Held { .. }) => {
                return Some(Outcome::Skipped(Skip::Claimed(e.to_string())))
            }
            Err(e) => return Some(Outcome::Failed(e.into())),
        }
        let item = self.item(k);
        if self.args.overwrite {
            return None;
        }
        if item.layout.is_done() {
            return Some(Outcome::Skipped(Skip::Exists));
        }
        item.layout.is_blocked().then(|| {
            Outcome::Failed(anyhow::anyhow!(
                "{} exists but is not a finished output (no {} marker, or not a file): \
                 left as it is; --overwrite replaces it",
                out_key.display(),
                crate::convert::SPLIT_COMPLETE
            ))
        })
    }

    /// Loads item `k` and runs it, alone or (a single pose) into the waiting network batch.
    fn process(&mut self, k: usize, opts: &SequenceOptions) {
        let t = Instant::now();
        self.bar
            .set_message(self.item(k).input.display().to_string());
        if let Some(outcome) = self.refusal(k) {
            return self.finish(k, outcome, 0.0);
        }
        let seq = match load_pose_sequence(&self.item(k).input, opts)
            .context("cannot read the pose source")
        {
            Ok(seq) => seq,
            Err(e) => return self.finish(k, Outcome::Failed(e), t.elapsed().as_secs_f64()),
        };
        let load_secs = t.elapsed().as_secs_f64();
        // Sources of one network batch share a placement and a route: with `auto` pose facing,
        // or a route chosen or matched per source, each runs alone.
        let batchable = seq.len() == 1 && !self.args.split && self.conv.sources_share_calls();
        let fits = self.group.first().is_none_or(|g| {
            g.1.frames[0].len() == seq.frames[0].len()
                && g.1.up == seq.up
                && g.1.triangles == seq.triangles
        });
        if !batchable || !fits {
            self.flush();
        }
        if batchable {
            self.group.push((k, seq, load_secs));
            if self.group.len() >= self.args.job.batch_size.max(1) {
                self.flush();
            }
        } else {
            let item = self.item(k).clone();
            let outcome = run_one(&mut self.conv, &item, &seq);
            self.finish(k, outcome, t.elapsed().as_secs_f64());
        }
    }

    /// Runs the waiting single-pose items as one network batch and writes them; if the batch
    /// fails, each item runs alone so that the error lands on the item that caused it.
    fn flush(&mut self) {
        if self.group.is_empty() {
            return;
        }
        let t = Instant::now();
        let frames: Vec<Vec<glam::Vec3>> =
            self.group.iter().map(|g| g.1.frames[0].clone()).collect();
        // A group only ever holds sources of one up axis and one triangle list (see `process`):
        // each frame is placed by its own file's convention and takes its own route.
        let up = self.group[0].1.up;
        let triangles = self.group[0].1.triangles.clone();
        let batch = if self.group.len() > 1 {
            self.conv.transfer(up, &frames, &triangles, |_| {}).ok()
        } else {
            None
        };
        let share = t.elapsed().as_secs_f64() / self.group.len() as f64;
        let group = std::mem::take(&mut self.group);
        for (pos, (k, seq, load_secs)) in group.into_iter().enumerate() {
            let item = self.item(k).clone();
            let t = Instant::now();
            let from_batch = batch.as_ref().and_then(|b| {
                let r = b.frames.get(pos).cloned()?;
                // The raw network's figure, as for items run alone: `frames` are refined already.
                let d = b.edge_distortions.get(pos).copied().flatten();
                Some((r, b.route, b.identity_facing, b.pose_facing, d))
            });
            let outcome = match from_batch {
                Some((r, route, identity_facing, pose_facing, edge_distortion)) => {
                    let placed = Placed {
                        route,
                        identity_facing,
                        pose_facing,
                        edge_distortion,
                    };
                    match self.conv.write(vec![r], &seq, &item.layout) {
                        Ok(written) => Outcome::Ok {
                            frames: 1,
                            written,
                            placed,
                        },
                        Err(e) => Outcome::Failed(e),
                    }
                }
                None => run_one(&mut self.conv, &item, &seq),
            };
            self.finish(k, outcome, load_secs + share + t.elapsed().as_secs_f64());
        }
    }

    fn summary_path(&self) -> PathBuf {
        summary_path(self.args, self.output, self.shard)
    }

    /// Writes the summary as it stands (atomically: a reader never sees half a file); returns
    /// the counts of ok, skipped and failed items and the bytes written.
    fn write_summary(&self) -> Result<(usize, usize, usize, u64)> {
        let report: Vec<ItemReport> = self
            .mine
            .iter()
            .zip(&self.outcomes)
            .map(|((j, _), o)| ItemReport::new(&self.all[*j], o.as_ref()))
            .collect();
        let count = |f: fn(&ItemReport) -> bool| report.iter().filter(|r| f(r)).count();
        let ok = count(|r| matches!(r, ItemReport::Ok { .. }));
        let skipped = count(|r| matches!(r, ItemReport::Skipped { .. }));
        let failed = count(|r| matches!(r, ItemReport::Failed { .. }));
        let pending = count(|r| matches!(r, ItemReport::Pending { .. }));
        let output_bytes: u64 = report.iter().map(ItemReport::bytes).sum();
        let summary = Summary {
            identity: self.identity,
            shard: self.shard.map(|s| s.to_string()),
            shard_from: self.shard_from.as_deref(),
            items_fingerprint: &self.fingerprint,
            items_total: self.total,
            ok,
            skipped,
            failed,
            pending,
            complete: pending == 0,
            output_bytes,
            model: &self.model,
            backend: self.conv.backend_description(),
            unlisted_folders: self.unlisted,
            items: report,
        };
        let path = self.summary_path();
        let text = serde_json::to_string_pretty(&summary).context("cannot encode the summary")?;
        write_atomic(&path, text.as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))?;
        Ok((ok, skipped, failed, output_bytes))
    }

    /// Writes the final summary and prints the totals; returns how many items failed.
    fn summarize(self) -> Result<usize> {
        self.bar.finish_and_clear();
        let (ok, skipped, failed, output_bytes) = self.write_summary()?;
        println!(
            "{ok} ok, {skipped} skipped, {failed} failed, {} written; summary {}",
            crate::convert::human_bytes(output_bytes),
            self.summary_path().display()
        );
        Ok(failed)
    }
}

/// `--summary`, else `OUTDIR/npt-batch-summary[-shard-I-of-N].json`.
fn summary_path(a: &Args, output: &Path, shard: Option<Shard>) -> PathBuf {
    a.summary.clone().unwrap_or_else(|| {
        output.join(match shard {
            Some(s) => format!("npt-batch-summary-shard-{}-of-{}.json", s.index, s.count),
            None => SUMMARY_NAME.into(),
        })
    })
}

pub fn run(a: Args) -> Result<()> {
    if !a.merge.is_empty() {
        let out = a
            .summary
            .clone()
            .or_else(|| a.output.as_ref().map(|o| o.join(SUMMARY_NAME)));
        return shard::merge(&a.merge, out.as_deref());
    }
    // clap requires both unless --merge; no unwrap all the same.
    let (Some(identity), Some(output)) = (a.identity.as_deref(), a.output.as_deref()) else {
        bail!("--identity and --output are required (or --merge)");
    };
    let (shard, shard_from) = match shard::resolve(a.shard, a.shards, &|k| std::env::var(k).ok())? {
        Some((s, from)) => (Some(s), from),
        None => (None, None),
    };
    if let (Some(s), Some(from)) = (shard, &shard_from) {
        eprintln!("shard {s} {from}");
    }
    let Collected { sources, unlisted } = collect_sources(&a.poses, a.recursive)?;
    if sources.is_empty() {
        bail!("no pose sources given");
    }
    for u in &unlisted {
        eprintln!(
            "warning: cannot list {}: {} (what it holds is not run)",
            u.folder.display(),
            u.error
        );
    }
    let total = sources.len();
    let fingerprint = shard::fingerprint(sources.iter().map(|s| s.path.as_path()));
    let (all, mine) = plan_items(&a, output, shard, sources);
    std::fs::create_dir_all(output)
        .with_context(|| format!("cannot create {}", output.display()))?;
    crate::convert::clean_leftovers(
        all.iter()
            .filter_map(|i| i.layout.key().parent().map(Path::to_path_buf))
            .chain(std::iter::once(output.to_path_buf())),
    );
    let summary_path = summary_path(&a, output, shard);
    // Held for the whole job: a second job writing the same summary (the same shard started
    // twice) would overwrite this one's report, so it refuses to start instead.
    let _summary_claim = claim(&summary_path).map_err(|e| match e {
        ClaimError::Held { .. } => anyhow::anyhow!(
            "{e}: another job with this summary is running; wait for it, or give this one \
             another --shard or --summary"
        ),
        e => e.into(),
    })?;
    let (conv, model) = Converter::open(&a.job, identity)?;
    eprintln!(
        "{} pose source(s){} onto {} with {}",
        mine.len(),
        shard
            .map(|s| format!(" (shard {s} of {total})"))
            .unwrap_or_default(),
        identity.display(),
        conv.backend_description()
    );
    let bar = ProgressBar::new(mine.len() as u64).with_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len}  {per_sec}  eta {eta}  {wide_msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let n = mine.len();
    let mut job = Job {
        args: &a,
        identity,
        output,
        shard,
        shard_from,
        fingerprint,
        conv,
        all: &all,
        unlisted: &unlisted,
        mine,
        bar,
        outcomes: (0..n).map(|_| None).collect(),
        claims: (0..n).map(|_| None).collect(),
        group: Vec::new(),
        model,
        total,
        summary_written: Instant::now(),
    };
    let opts = a.job.source.sequence_options();
    for k in 0..n {
        job.process(k, &opts);
    }
    job.flush();
    let failed = job.summarize()?;
    match (failed, unlisted.len()) {
        (0, 0) => Ok(()),
        (f, 0) => bail!("{f} of {n} item(s) failed"),
        (f, u) => bail!("{f} of {n} item(s) failed; {u} sub-folder(s) could not be listed"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wildcards_match_like_a_shell() {
        assert!(wildcard(b"*.obj", b"a.obj"));
        assert!(!wildcard(b"*.obj", b"a.glb"));
        assert!(wildcard(b"pose_??.glb", b"pose_07.glb"));
        assert!(wildcard(b"pose_[0-4].obj", b"pose_3.obj"));
        assert!(!wildcard(b"pose_[0-4].obj", b"pose_7.obj"));
        assert!(wildcard(b"*", b""));
    }

    #[test]
    fn walk_reports_an_unlistable_sub_folder_and_goes_on() {
        // A fake tree: root holds a.obj, notes.txt and folders good/ and locked/ (which fails to
        // list, as a folder without read permission does for a user who is not root).
        let list = |d: &Path| -> std::io::Result<Vec<(PathBuf, bool)>> {
            match d.to_str() {
                Some("root") => Ok(vec![
                    ("root/a.obj".into(), false),
                    ("root/notes.txt".into(), false),
                    ("root/good".into(), true),
                    ("root/locked".into(), true),
                ]),
                Some("root/good") => Ok(vec![("root/good/b.glb".into(), false)]),
                _ => Err(std::io::Error::from(std::io::ErrorKind::PermissionDenied)),
            }
        };
        let (mut found, mut unlisted) = (Vec::new(), Vec::new());
        walk(Path::new("root"), true, &list, &mut found, &mut unlisted).unwrap();
        found.sort();
        assert_eq!(
            found,
            [
                PathBuf::from("root/a.obj"),
                PathBuf::from("root/good/b.glb")
            ]
        );
        assert_eq!(unlisted.len(), 1);
        assert_eq!(unlisted[0].folder, Path::new("root/locked"));
        // Without --recursive no sub-folder is listed, so none fails.
        let (mut found, mut unlisted) = (Vec::new(), Vec::new());
        walk(Path::new("root"), false, &list, &mut found, &mut unlisted).unwrap();
        assert_eq!(found, [PathBuf::from("root/a.obj")]);
        assert!(unlisted.is_empty());
        // The folder argument itself failing is an error: the job would do nothing.
        let err = walk(Path::new("locked"), true, &list, &mut found, &mut unlisted).unwrap_err();
        assert!(format!("{err:#}").contains("cannot list locked"), "{err:#}");
    }

    #[cfg(unix)]
    #[test]
    fn walk_follows_a_link_back_up_the_tree_once() {
        let dir = std::env::temp_dir().join(format!("npt-walk-loop-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("sub")).unwrap();
        std::fs::write(dir.join("sub/pose.obj"), "v 0 0 0\n").unwrap();
        std::os::unix::fs::symlink(&dir, dir.join("sub/loop")).unwrap();
        let c = collect_sources(std::slice::from_ref(&dir), true);
        let _ = std::fs::remove_dir_all(&dir);
        let c = c.unwrap();
        assert_eq!(c.sources.len(), 1, "{:?}", c.sources);
        assert_eq!(c.sources[0].name, Path::new("sub/pose"));
        assert!(c.unlisted.is_empty(), "{:?}", c.unlisted);
    }

    #[test]
    fn a_summary_reads_back_as_a_shard_summary() {
        // `--merge` reads what `write_summary` writes: the two structs must stay in step.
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
        ];
        let s = Summary {
            identity: Path::new("me.obj"),
            shard: Some("0/2".into()),
            shard_from: Some("from Slurm (SLURM_ARRAY_TASK_ID=0)"),
            items_fingerprint: "0123456789abcdef",
            items_total: 3,
            ok: 0,
            skipped: 1,
            failed: 0,
            pending: 1,
            complete: false,
            output_bytes: 0,
            model: "m",
            backend: "cpu".into(),
            unlisted_folders: &[],
            items,
        };
        let back: shard::ShardSummary =
            serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
        let m = shard::merge_summaries(vec![("s0.json".into(), back)]).unwrap();
        assert_eq!((m.skipped, m.pending, m.missing_items), (1, 1, 1));
        assert!(!m.complete);
    }
}

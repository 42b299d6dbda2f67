//! `npt batch`: one identity onto many pose sources (files, folders, globs, animations).
//!
//! Its files, each using only files named before it (one direction, no circles): `shard` (which
//! share of the job this process runs) and `summary` (the JSON summary and its items) use none of
//! the others; `merge` (shard summaries into one report) uses those two; `args` (the command line)
//! uses `shard`; `plan` (items, outputs, clashes) uses `args`, `shard` and `summary`; `outcome`
//! (what an item came to) uses `plan` and `summary`; `job` (running the items) uses all of these;
//! this file, the command itself, ties them together.

mod args;
mod job;
mod merge;
mod outcome;
mod plan;
mod shard;
mod summary;

pub use args::Args;

use crate::convert::Converter;
use crate::progress::{Event, Progress, Stage};
use anyhow::{bail, Context, Result};
use job::Job;
use npt_mesh::claim::{claim, ClaimError};
use plan::{collect_sources, plan_items, summary_path, Collected};
use std::path::Path;
use std::time::Instant;
use summary::SUMMARY_NAME;

pub fn run(a: Args) -> Result<()> {
    let mut progress = Progress::new(a.progress.progress, "batch", Instant::now());
    let result = job(&a, &mut progress);
    progress.end(&result, None);
    result
}

/// The job (or the merge), its progress shown through `progress`.
fn job(a: &Args, progress: &mut Progress) -> Result<()> {
    if !a.merge.is_empty() {
        let out = a
            .summary
            .clone()
            .or_else(|| a.output.as_ref().map(|o| o.join(SUMMARY_NAME)));
        return merge::merge(&a.merge, out.as_deref());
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
    let (all, mine) = plan_items(a, output, shard, sources);
    std::fs::create_dir_all(output)
        .with_context(|| format!("cannot create {}", output.display()))?;
    crate::convert::clean_leftovers(
        all.iter()
            .filter_map(|i| i.layout.key().parent().map(Path::to_path_buf))
            .chain(std::iter::once(output.to_path_buf())),
    );
    let summary_path = summary_path(a, output, shard);
    // Held for the whole job: a second job writing the same summary (the same shard started
    // twice) would overwrite this one's report, so it refuses to start instead.
    let _summary_claim = claim(&summary_path).map_err(|e| match e {
        ClaimError::Held { .. } => anyhow::anyhow!(
            "{e}: another job with this summary is running; wait for it, or give this one \
             another --shard or --summary"
        ),
        e => e.into(),
    })?;
    progress.emit(Stage::Open, &Event::default());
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
    progress.show_bar(
        mine.len(),
        "{bar:40} {pos}/{len}  {per_sec}  eta {eta}  {wide_msg}",
    );
    let n = mine.len();
    let mut job = Job {
        args: a,
        identity,
        output,
        shard,
        shard_from,
        fingerprint,
        conv,
        all: &all,
        unlisted: &unlisted,
        mine,
        progress,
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

//! Running `npt batch`'s items: each output claimed while it is made, sources loaded, single
//! poses gathered into network batches, results written, and the summary rewritten as the job goes.

use super::args::Args;
use super::outcome::{report, Outcome, Skip};
use super::plan::{summary_path, Item};
use super::shard::Shard;
use super::summary::{ItemReport, Summary, Tally, Unlisted};
use crate::convert::{Converter, Transferred};
use crate::progress::{Event, Progress, Stage};
use crate::report::TransferReport;
use crate::warnings::take_warnings;
use anyhow::{Context, Result};
use npt_mesh::claim::{claim, Claim, ClaimError};
use npt_mesh::{load_pose_sequence, PoseSequence, SequenceOptions};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Seconds between rewrites of the summary while a job runs.
const SUMMARY_EVERY_S: f64 = 5.0;

/// Item `k` (0-based) of `items` run alone: transferred, written, reported (progress lines as
/// its frames are done).
fn run_one(
    conv: &mut Converter,
    item: &Item,
    seq: &PoseSequence,
    progress: &Progress,
    (k, items): (usize, usize),
) -> Outcome {
    let n = seq.len();
    let emit = |stage, frame| {
        let event = Event {
            item: Some(k + 1),
            items: Some(items),
            input: Some(&item.input),
            frame: Some(frame),
            frames: Some(n),
            ..Event::default()
        };
        progress.emit(stage, &event);
    };
    emit(Stage::Transfer, 0);
    let mut frames_done = 0;
    let r = conv
        .transfer(seq.up, &seq.frames, &seq.triangles, |d| {
            frames_done += d;
            emit(Stage::Transfer, frames_done);
        })
        .and_then(|mut t| {
            emit(Stage::Write, n);
            let frames = std::mem::take(&mut t.frames);
            let count = frames.len();
            let w = Instant::now();
            let written = conv.write(frames, seq, &item.layout)?;
            Ok((count, written, t, w.elapsed().as_secs_f64()))
        });
    match r {
        Ok((frames, written, t, write_s)) => ok_outcome(&t, item, seq, frames, written, write_s),
        Err(e) => Outcome::Failed(e),
    }
}

/// A written item's outcome, with its report.
fn ok_outcome(
    t: &Transferred,
    item: &Item,
    seq: &PoseSequence,
    frames: usize,
    written: Vec<PathBuf>,
    write_s: f64,
) -> Outcome {
    let pose_vertices = seq.frames.first().map_or(0, Vec::len);
    let report = TransferReport::new(
        t,
        &item.input,
        pose_vertices,
        frames,
        written.clone(),
        write_s,
        take_warnings(),
    );
    Outcome::Ok {
        frames,
        written,
        report: Box::new(report),
    }
}

/// Frame `pos` of a network batch `b` run for `n` single-pose items, as if it had run alone: its
/// own figures, and an equal share of the batch's stage times. Its frames are left out (`b`'s
/// are written one by one).
fn share_of(b: &Transferred, pos: usize, n: usize) -> Transferred {
    let pick = |v: &[Option<f64>]| vec![v.get(pos).copied().flatten()];
    let n = n.max(1) as f64;
    let mut times = b.times;
    times.facing_s /= n;
    times.network_s /= n;
    times.correspondence_s /= n;
    times.solve_s /= n;
    Transferred {
        frames: Vec::new(),
        edge_distortions: pick(&b.edge_distortions),
        result_edge_distortions: pick(&b.result_edge_distortions),
        times,
        candidates: b.candidates.clone(),
        facing_doubt: b.facing_doubt.clone(),
        note: b.note.clone(),
        fits: b.fits.get(pos).cloned().into_iter().collect(),
        ..*b
    }
}

/// One batch run: the converter, this shard's items, what each came to, and the single-pose
/// items waiting to share a network batch.
pub(super) struct Job<'a> {
    pub(super) args: &'a Args,
    pub(super) identity: &'a Path,
    pub(super) output: &'a Path,
    pub(super) shard: Option<Shard>,
    /// `--shard auto`'s account of where the shard came from.
    pub(super) shard_from: Option<String>,
    pub(super) fingerprint: String,
    pub(super) conv: Converter,
    /// Every item of the whole job (clash messages name other shards' inputs too).
    pub(super) all: &'a [Item],
    /// Sub-folders that could not be listed, for the summary.
    pub(super) unlisted: &'a [Unlisted],
    /// This shard's items: index into `all`, and the indices their output clashes with.
    pub(super) mine: Vec<(usize, Vec<usize>)>,
    /// The items' bar, or their JSON progress lines.
    pub(super) progress: &'a Progress,
    pub(super) outcomes: Vec<Option<(Outcome, f64)>>,
    /// The outputs this job is making now (claimed in `process`, released in `finish`).
    pub(super) claims: Vec<Option<Claim>>,
    /// Single-pose items with the same vertex count and up axis: (item, source, load seconds).
    pub(super) group: Vec<(usize, PoseSequence, f64)>,
    /// The model's description and the whole job's item count, for the summary.
    pub(super) model: String,
    pub(super) total: usize,
    /// When the summary was last rewritten while the job runs.
    pub(super) summary_written: Instant,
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
            Outcome::Failed(e) => self
                .progress
                .suspend(|| eprintln!("failed: {input}: {e:#}")),
            Outcome::Ok { report, .. } => {
                if let Some(w) = report
                    .edge_distortion
                    .plausibility
                    .and_then(npt_runtime::distortion_warning)
                {
                    self.progress.suspend(|| eprintln!("warning: {input}: {w}"));
                }
            }
            Outcome::Skipped(Skip::Claimed(why)) => self
                .progress
                .suspend(|| eprintln!("skipped: {input}: {why}")),
            Outcome::Skipped(Skip::Exists) => {}
        }
        self.emit_end(k, &outcome);
        self.outcomes[k] = Some((outcome, secs));
        self.progress.bar().inc(1);
        // A few seconds apart: rewriting the whole summary after every item of a long job would
        // cost more than the items.
        if self.summary_written.elapsed().as_secs_f64() >= SUMMARY_EVERY_S {
            if let Err(e) = self.write_summary() {
                self.progress.suspend(|| eprintln!("warning: {e:#}"));
            }
            self.summary_written = Instant::now();
        }
    }

    /// The `item_end` progress line of item `k`.
    fn emit_end(&self, k: usize, outcome: &Outcome) {
        let (status, error, outputs) = match outcome {
            Outcome::Ok { written, .. } => ("ok", None, Some(written.as_slice())),
            Outcome::Skipped(skip) => ("skipped", Some(skip.reason()), None),
            Outcome::Failed(e) => ("failed", Some(format!("{e:#}")), None),
        };
        let event = Event {
            item: Some(k + 1),
            items: Some(self.mine.len()),
            input: Some(&self.item(k).input),
            status: Some(status),
            error,
            outputs,
            ..Event::default()
        };
        self.progress.emit(Stage::ItemEnd, &event);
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
    pub(super) fn process(&mut self, k: usize, opts: &SequenceOptions) {
        let t = Instant::now();
        self.progress
            .bar()
            .set_message(self.item(k).input.display().to_string());
        // Notices of the items before are theirs.
        take_warnings();
        self.progress.emit(
            Stage::Read,
            &Event {
                item: Some(k + 1),
                items: Some(self.mine.len()),
                input: Some(&self.item(k).input),
                ..Event::default()
            },
        );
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
            let items = self.mine.len();
            let outcome = run_one(&mut self.conv, &item, &seq, self.progress, (k, items));
            self.finish(k, outcome, t.elapsed().as_secs_f64());
        }
    }

    /// Runs the waiting single-pose items as one network batch and writes them; if the batch
    /// fails, each item runs alone so that the error lands on the item that caused it.
    pub(super) fn flush(&mut self) {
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
        let n = group.len();
        let items = self.mine.len();
        for (pos, (k, seq, load_secs)) in group.into_iter().enumerate() {
            let item = self.item(k).clone();
            let t = Instant::now();
            let from_batch = batch.as_ref().and_then(|b| {
                let r = b.frames.get(pos).cloned()?;
                // This item's own figures (the raw network's for warnings, as for items run
                // alone: `frames` are refined already).
                Some((r, share_of(b, pos, n)))
            });
            let outcome = match from_batch {
                Some((r, figures)) => {
                    self.progress.emit(
                        Stage::Write,
                        &Event {
                            item: Some(k + 1),
                            items: Some(items),
                            input: Some(&item.input),
                            frame: Some(1),
                            frames: Some(1),
                            ..Event::default()
                        },
                    );
                    let w = Instant::now();
                    match self.conv.write(vec![r], &seq, &item.layout) {
                        Ok(written) => {
                            let write_s = w.elapsed().as_secs_f64();
                            ok_outcome(&figures, &item, &seq, 1, written, write_s)
                        }
                        Err(e) => Outcome::Failed(e),
                    }
                }
                None => run_one(&mut self.conv, &item, &seq, self.progress, (k, items)),
            };
            self.finish(k, outcome, load_secs + share + t.elapsed().as_secs_f64());
        }
    }

    fn summary_path(&self) -> PathBuf {
        summary_path(self.args, self.output, self.shard)
    }

    /// Writes the summary as it stands (atomically: a reader never sees half a file); returns
    /// the counts of its items and the bytes written.
    fn write_summary(&self) -> Result<Tally> {
        let items: Vec<ItemReport> = self
            .mine
            .iter()
            .zip(&self.outcomes)
            .map(|((j, _), o)| report(&self.all[*j], o.as_ref()))
            .collect();
        let t = Tally::of(&items);
        let summary = Summary {
            report_version: crate::report::REPORT_VERSION,
            identity: self.identity,
            shard: self.shard.map(|s| s.to_string()),
            shard_from: self.shard_from.as_deref(),
            items_fingerprint: &self.fingerprint,
            items_total: self.total,
            ok: t.ok,
            skipped: t.skipped,
            failed: t.failed,
            pending: t.pending,
            complete: t.pending == 0,
            output_bytes: t.output_bytes,
            model: &self.model,
            backend: self.conv.backend_description(),
            unlisted_folders: self.unlisted,
            items,
        };
        summary.write(&self.summary_path())?;
        Ok(t)
    }

    /// Writes the final summary and prints the totals; returns how many items failed.
    pub(super) fn summarize(self) -> Result<usize> {
        self.progress.bar().finish_and_clear();
        let t = self.write_summary()?;
        println!(
            "{} ok, {} skipped, {} failed, {} written; summary {}",
            t.ok,
            t.skipped,
            t.failed,
            crate::convert::human_bytes(t.output_bytes),
            self.summary_path().display()
        );
        Ok(t.failed)
    }
}

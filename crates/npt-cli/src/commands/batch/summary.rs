//! The JSON summary of `npt batch`: one entry per item (`ItemReport`), the job's totals, and the
//! file they are written to, rewritten as the job goes. `--merge` (`merge.rs`) reads it back.

use crate::report::TransferReport;
use anyhow::{Context, Result};
use npt_mesh::write_atomic;
use std::path::{Path, PathBuf};

/// The summary of an unsharded job, and of a merge.
pub const SUMMARY_NAME: &str = "npt-batch-summary.json";

/// A sub-folder that `--recursive` could not list: reported in the summary, and the job fails,
/// but the rest of the job runs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Unlisted {
    pub folder: PathBuf,
    pub error: String,
}

/// `npt-batch-summary*.json`: the job, then one entry per item of this shard.
#[derive(serde::Serialize)]
pub(super) struct Summary<'a> {
    /// The schema version of the items' `report` objects ([`crate::report::REPORT_VERSION`]).
    pub(super) report_version: u32,
    pub(super) identity: &'a Path,
    pub(super) shard: Option<String>,
    /// How `--shard auto` found the shard (which scheduler, which variables).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) shard_from: Option<&'a str>,
    /// Of the whole job's sorted inputs: shards of one job agree (`--merge` checks it).
    pub(super) items_fingerprint: &'a str,
    /// Items of the whole job, before sharding.
    pub(super) items_total: usize,
    pub(super) ok: usize,
    pub(super) skipped: usize,
    pub(super) failed: usize,
    /// Items not run yet: the summary is rewritten while the job runs.
    pub(super) pending: usize,
    /// False until every item of this shard has run.
    pub(super) complete: bool,
    /// Bytes written by this shard's finished items.
    pub(super) output_bytes: u64,
    pub(super) model: &'a str,
    pub(super) backend: String,
    /// Sub-folders `--recursive` could not list: what they hold was not run (the job fails).
    pub(super) unlisted_folders: &'a [Unlisted],
    pub(super) items: Vec<ItemReport>,
}

/// One item in a summary; `--merge` reads these back (`merge::ShardSummary`).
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
        /// Of the first result as written, against the identity mesh.
        edge_distortion: Option<f64>,
        /// Of the network's raw first result, where the written one is its refinement (absent
        /// in summaries of npt versions before it).
        #[serde(default)]
        raw_edge_distortion: Option<f64>,
        /// Above the warning level: judged on the raw network figure where there is one (the
        /// refinement would hide a wrong facing), else the result's.
        implausible: bool,
        /// What the transfer did: the object `npt transfer --report` writes for its transfer
        /// (docs/REPORTS.md; absent in summaries of npt versions before it).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        report: Option<Box<TransferReport>>,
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

/// A summary's items counted by status, and the bytes its finished items wrote.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(super) struct Tally {
    pub(super) ok: usize,
    pub(super) skipped: usize,
    pub(super) failed: usize,
    pub(super) pending: usize,
    pub(super) output_bytes: u64,
}

impl Tally {
    pub(super) fn of(items: &[ItemReport]) -> Self {
        let mut t = Tally::default();
        for item in items {
            match item {
                ItemReport::Ok { .. } => t.ok += 1,
                ItemReport::Skipped { .. } => t.skipped += 1,
                ItemReport::Failed { .. } => t.failed += 1,
                ItemReport::Pending { .. } => t.pending += 1,
            }
            t.output_bytes += item.bytes();
        }
        t
    }
}

impl Summary<'_> {
    /// Writes the summary to `path` atomically: a reader never sees half a file.
    pub(super) fn write(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self).context("cannot encode the summary")?;
        write_atomic(path, text.as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))?;
        Ok(())
    }
}

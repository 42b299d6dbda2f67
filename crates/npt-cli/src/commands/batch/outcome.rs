//! What one item of `npt batch` came to, and how that reads in the summary.

use super::plan::Item;
use super::summary::ItemReport;
use crate::report::TransferReport;
use std::path::PathBuf;

/// What one item came to: written, skipped, or failed.
pub(super) enum Outcome {
    Ok {
        frames: usize,
        written: Vec<PathBuf>,
        /// What the transfer did (the summary's `report`; its other fields are taken from it).
        report: Box<TransferReport>,
    },
    Skipped(Skip),
    Failed(anyhow::Error),
}

/// Why an item was not run although nothing is wrong with it.
pub(super) enum Skip {
    /// Its output is finished already.
    Exists,
    /// Another job is making its output (the claim's message).
    Claimed(String),
}

impl Skip {
    pub(super) fn reason(&self) -> String {
        match self {
            Skip::Exists => "output exists (use --overwrite)".into(),
            Skip::Claimed(why) => why.clone(),
        }
    }
}

/// Item `item`'s entry in the summary: what it came to and in how many seconds, or pending.
pub(super) fn report(item: &Item, outcome: Option<&(Outcome, f64)>) -> ItemReport {
    let input = item.input.clone();
    match outcome {
        Some((
            Outcome::Ok {
                frames,
                written,
                report,
            },
            seconds,
        )) => ItemReport::Ok {
            input,
            frames: *frames,
            seconds: *seconds,
            bytes: crate::convert::bytes_of(written),
            outputs: written.clone(),
            correspondence: report.route.description.clone(),
            identity_facing: report.facing.identity.clone(),
            pose_facing: report.facing.pose.clone(),
            edge_distortion: report.edge_distortion.result,
            raw_edge_distortion: report.edge_distortion.raw_network,
            implausible: report.edge_distortion.implausible,
            report: Some(report.clone()),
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

//! What one item of `npt batch` came to, and how that reads in the summary.

use super::plan::Item;
use super::summary::ItemReport;
use crate::convert::Route;
use npt_geom::facing::Facing;
use std::path::PathBuf;

/// What one item came to: written, skipped, or failed.
pub(super) enum Outcome {
    Ok {
        frames: usize,
        written: Vec<PathBuf>,
        placed: Placed,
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
    fn reason(&self) -> String {
        match self {
            Skip::Exists => "output exists (use --overwrite)".into(),
            Skip::Claimed(why) => why.clone(),
        }
    }
}

/// How one item's meshes were placed, and how plausible its first result is.
#[derive(Debug, Clone, Copy)]
pub(super) struct Placed {
    pub(super) route: Route,
    pub(super) identity_facing: Facing,
    pub(super) pose_facing: Facing,
    pub(super) edge_distortion: Option<f64>,
}

/// Item `item`'s entry in the summary: what it came to and in how many seconds, or pending.
pub(super) fn report(item: &Item, outcome: Option<&(Outcome, f64)>) -> ItemReport {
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

//! What a transfer did, as JSON: `npt transfer --report FILE` (a [`Report`] around one
//! [`TransferReport`]) and the `report` of each finished item in `npt batch`'s summary (the same
//! [`TransferReport`]). docs/REPORTS.md has the schema; its field names only ever grow within a
//! [`REPORT_VERSION`].

use anyhow::{Context, Result};
use npt_runtime::fit_route::TRUSTED_RESIDUAL;
use npt_runtime::pipeline::{FitFigures, Transferred};
use npt_runtime::DISTORTION_WARNING;
use std::path::{Path, PathBuf};

/// The schema version of reports (`"npt_report"` in a `--report` file, `"report_version"` in a
/// batch summary). Raised only when a field changes meaning or goes.
pub const REPORT_VERSION: u32 = 1;

/// One transfer of one pose source: the same object in a `--report` file and in a batch item.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub struct TransferReport {
    /// The pose source as given.
    pub pose: PathBuf,
    /// Vertices of the pose source's (first) frame.
    pub pose_vertices: usize,
    /// Frames transferred (1 for a static pose).
    pub frames: usize,
    /// Every file written, as given (a `--split` folder's frame files, in order).
    pub outputs: Vec<PathBuf>,
    /// Their bytes in all.
    pub output_bytes: u64,
    pub route: RouteReport,
    /// The best-fit route's three candidates on the first frame (empty on the other routes).
    pub candidates: Vec<Candidate>,
    pub facing: FacingReport,
    /// The fit route's residuals; null on the other routes.
    pub fit: Option<FitReport>,
    pub edge_distortion: DistortionReport,
    /// What the route measured or fell back from, in words (null if nothing).
    pub note: Option<String>,
    /// The `warning:` lines printed for this transfer (implausible result, GPU failures).
    pub warnings: Vec<String>,
    pub timings_s: StageTimings,
}

/// Which way the transfer went.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub struct RouteReport {
    /// network, vertex_order, learned, learned_from_network, fit (`Route::name`).
    pub name: String,
    /// The report line's words for it.
    pub description: String,
}

/// One candidate of the best-fit route.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub struct Candidate {
    pub route: String,
    /// Mean distance (metres) of its first result to the pose mesh's surface; lower is closer.
    pub surface_distance_m: f64,
}

/// How each body was turned about its up axis (glTF's names: +z is glTF's front).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub struct FacingReport {
    pub identity: String,
    pub pose: String,
    /// Why an `auto` facing stayed doubtful, when it did.
    pub doubt: Option<String>,
}

/// The body model's fit (metres, RMS over vertices).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub struct FitReport {
    pub identity_residual_m: f64,
    /// The largest over the frames (the first frame's when the fit was not used).
    pub pose_residual_m: f64,
    /// A residual above this sends the source the vertex-order way.
    pub trusted_below_m: f64,
    /// False when the fit was not trusted and vertex order made the frames (`route` says so).
    pub used: bool,
}

/// Edge-length distortion against the identity mesh: mean over edges of |len / len_identity - 1|.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub struct DistortionReport {
    /// Of the first frame as written.
    pub result: Option<f64>,
    /// The largest over the frames as written.
    pub result_max: Option<f64>,
    /// Of the network's raw first result, where the written one is its refinement; else null.
    pub raw_network: Option<f64>,
    /// The figure the warning judges: `raw_network` where there is one, else `result`.
    pub plausibility: Option<f64>,
    /// Above this the result is called implausible and warned about.
    pub warning_above: f64,
    pub implausible: bool,
}

/// Seconds per stage of this transfer. In a batch, single-pose items that shared one network
/// call each get an equal share of its stages.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub struct StageTimings {
    pub facing: f64,
    pub network: f64,
    pub correspondence: f64,
    /// Refinement or rotation transfer (or the fit).
    pub solve: f64,
    pub write: f64,
}

impl TransferReport {
    /// The report of `t` (its frames may already be written and gone: only its figures are
    /// read), made from `pose` with `pose_vertices`, written to `outputs` in `write_s` seconds;
    /// `warnings` are the notices printed while it ran (its implausibility warning is added).
    pub fn new(
        t: &Transferred,
        pose: &Path,
        pose_vertices: usize,
        frames: usize,
        outputs: Vec<PathBuf>,
        write_s: f64,
        mut warnings: Vec<String>,
    ) -> Self {
        warnings.extend(t.warning());
        let written: Vec<f64> = t
            .result_edge_distortions
            .iter()
            .flatten()
            .copied()
            .collect();
        let plausibility = t.edge_distortion();
        Self {
            pose: pose.to_path_buf(),
            pose_vertices,
            frames,
            output_bytes: crate::convert::bytes_of(&outputs),
            outputs,
            route: RouteReport {
                name: t.route.name().into(),
                description: t.route.describe().into(),
            },
            candidates: t
                .candidates
                .iter()
                .map(|(r, d)| Candidate {
                    route: r.name().into(),
                    surface_distance_m: *d,
                })
                .collect(),
            facing: FacingReport {
                identity: t.identity_facing.name().into(),
                pose: t.pose_facing.name().into(),
                doubt: t.facing_doubt.clone(),
            },
            fit: t.fit.map(fit_report),
            edge_distortion: DistortionReport {
                result: t.result_edge_distortion(),
                result_max: written.iter().copied().reduce(f64::max),
                raw_network: t.raw_edge_distortion(),
                plausibility,
                warning_above: DISTORTION_WARNING,
                implausible: plausibility.is_some_and(|d| d > DISTORTION_WARNING),
            },
            note: t.note.clone(),
            warnings,
            timings_s: StageTimings {
                facing: t.times.facing_s,
                network: t.times.network_s,
                correspondence: t.times.correspondence_s,
                solve: t.times.solve_s,
                write: write_s,
            },
        }
    }
}

fn fit_report(f: FitFigures) -> FitReport {
    FitReport {
        identity_residual_m: f.identity_residual_m,
        pose_residual_m: f.pose_residual_m,
        trusted_below_m: TRUSTED_RESIDUAL,
        used: f.used,
    }
}

/// `npt transfer --report FILE`: the run, and its one transfer.
#[derive(serde::Serialize, Debug)]
pub struct Report {
    /// [`REPORT_VERSION`].
    pub npt_report: u32,
    pub command: &'static str,
    /// The npt that wrote it (`npt --version`).
    pub npt_version: &'static str,
    /// ok or failed.
    pub status: &'static str,
    /// Why it failed (npt's `error:` line, without the prefix); null when ok.
    pub error: Option<String>,
    pub identity: IdentityReport,
    /// The pose-transfer model's file and variant; null when the run failed before loading it.
    pub model: Option<String>,
    /// What ran the network (and any GPU failure it moved to the CPU after).
    pub backend: Option<String>,
    /// The correspondence network's file and engine, where the learned routes used it.
    pub correspondence_network: Option<String>,
    /// Null when the run failed before the transfer ended.
    pub transfer: Option<TransferReport>,
    /// Seconds: reading the pose source, opening (identity, weights, backend, solver), and the
    /// whole command.
    pub timings_s: RunTimings,
}

/// The identity mesh.
#[derive(serde::Serialize, Debug, Default)]
pub struct IdentityReport {
    pub path: PathBuf,
    /// Null when it could not be read.
    pub vertices: Option<usize>,
    pub triangles: Option<usize>,
}

#[derive(serde::Serialize, Debug, Default)]
pub struct RunTimings {
    pub read_pose: Option<f64>,
    pub open: Option<f64>,
    pub total: f64,
}

impl Report {
    /// Writes the report to `path` atomically (temporary sibling, sync, rename): a reader never
    /// sees half a file, and a failed write leaves an earlier report whole.
    pub fn write(&self, path: &Path) -> Result<()> {
        let mut text = serde_json::to_string_pretty(self).context("cannot encode the report")?;
        text.push('\n');
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("cannot create {}", parent.display()))?;
        }
        npt_mesh::write_atomic(path, text.as_bytes())
            .with_context(|| format!("cannot write the report {}", path.display()))
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use npt_geom::facing::Facing;
    use npt_runtime::pipeline::{Route, StageTimes};

    /// A refined network transfer of two frames, as the pipeline returns it (frames written).
    fn network_transfer() -> Transferred {
        Transferred {
            frames: Vec::new(),
            route: Route::Network,
            candidates: Vec::new(),
            identity_facing: Facing::PlusZ,
            pose_facing: Facing::MinusX,
            facing_doubt: None,
            note: None,
            edge_distortions: vec![Some(0.6), Some(0.3)],
            result_edge_distortions: vec![Some(0.04), Some(0.05)],
            refined_from_raw: true,
            fit: None,
            fits: Vec::new(),
            times: StageTimes {
                facing_s: 0.1,
                network_s: 0.2,
                correspondence_s: 0.0,
                solve_s: 0.3,
            },
        }
    }

    /// A report as `npt transfer` makes one (for the summary tests too).
    pub(crate) fn sample() -> TransferReport {
        TransferReport::new(
            &network_transfer(),
            Path::new("poses/walk.glb"),
            100,
            2,
            vec![PathBuf::from("out/walk.glb")],
            0.4,
            vec!["GPU failed; continuing on the CPU".into()],
        )
    }

    #[test]
    fn the_report_tells_the_written_figure_the_raw_one_and_which_was_judged() {
        let r = sample();
        assert_eq!(r.route.name, "network");
        assert_eq!(r.facing.pose, "-x");
        let ed = &r.edge_distortion;
        assert_eq!(ed.result, Some(0.04));
        assert_eq!(ed.result_max, Some(0.05));
        assert_eq!(ed.raw_network, Some(0.6));
        assert_eq!(ed.plausibility, Some(0.6));
        assert!(ed.implausible, "0.6 is above {}", ed.warning_above);
        // The GPU notice, then the implausibility warning the pipeline words.
        assert_eq!(r.warnings.len(), 2, "{:?}", r.warnings);
        assert!(r.warnings[1].contains("implausible"), "{:?}", r.warnings);
        assert_eq!((r.timings_s.solve, r.timings_s.write), (0.3, 0.4));
        assert_eq!(r.output_bytes, 0, "no such file: nothing counted");
        let back: TransferReport =
            serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
        assert_eq!(back, r);
    }

    #[test]
    fn an_unrefined_result_has_one_figure_and_the_fit_its_residuals() {
        let mut t = network_transfer();
        t.refined_from_raw = false;
        t.result_edge_distortions = t.edge_distortions.clone();
        t.route = Route::Fit;
        t.fit = Some(FitFigures {
            identity_residual_m: 0.0004,
            pose_residual_m: 0.0006,
            used: true,
        });
        let r = TransferReport::new(&t, Path::new("p.obj"), 1, 2, Vec::new(), 0.0, Vec::new());
        assert_eq!(r.edge_distortion.raw_network, None);
        assert_eq!(r.edge_distortion.result, Some(0.6));
        assert_eq!(r.route.name, "fit");
        let fit = r.fit.expect("fit figures");
        assert_eq!(fit.trusted_below_m, TRUSTED_RESIDUAL);
        assert!(fit.used && fit.pose_residual_m == 0.0006);
    }
}

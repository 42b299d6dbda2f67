//! `npt transfer`: one pose source (a mesh, or an animated glTF) onto one identity mesh.

use crate::convert::{Converter, JobArgs, Layout};
use crate::progress::{Event, Progress, ProgressArgs, Stage};
use crate::report::{IdentityReport, Report, RunTimings, TransferReport, REPORT_VERSION};
use crate::warnings::take_warnings;
use anyhow::{Context, Result};
use npt_mesh::load_pose_sequence;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Put the identity mesh's body into the pose mesh's pose.
///
/// The result has the identity's vertices (in its order), faces, UVs and materials, in the pose,
/// with normals recomputed, in the identity's own frame and units. Vertex counts and topologies
/// may differ. When the pose source is an animated glTF (skinned, node or morph animation), every
/// frame is transferred and the output is one .glb/.gltf with one morph target per frame and an
/// animation that steps through them at the source frame rate; `--split` writes one file per frame.
#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:
  npt transfer --pose assets/samples/pose.obj --identity assets/samples/identity.obj -o result.obj
  npt transfer --pose assets/samples/pose_animation.glb --identity assets/samples/identity.obj -o animated.glb
  npt transfer --pose dance.glb --animation Dance --fps 24 --start 1 --end 3 --identity me.glb -o me_dancing.glb
  npt transfer --pose dance.glb --identity me.obj -o frames/ --split --format obj")]
pub struct Args {
    /// Pose source: a mesh (.obj, .gltf, .glb) or an animated glTF.
    #[arg(long)]
    pub pose: PathBuf,
    /// Mesh whose body (shape) is wanted (.obj, .gltf, .glb).
    #[arg(long)]
    pub identity: PathBuf,
    /// Output file (.obj, .gltf, .glb), or folder with `--split`; written atomically.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Write one file per frame into the output folder instead of one animated file.
    #[arg(long)]
    pub split: bool,
    /// File type of `--split` frames.
    #[arg(long, default_value = "glb", value_parser = ["obj", "glb", "gltf"])]
    pub format: String,
    /// Print where the time went: reading, setup (weights, backend, the identity's solver),
    /// facing, networks, deformation solves, writing.
    #[arg(long)]
    pub timings: bool,
    /// Write what the transfer did as JSON to FILE (atomically): the route, facings, fit and
    /// plausibility figures, timings, input and output paths and warnings; also written, with
    /// `"status": "failed"` and the error, when the transfer fails. Schema: docs/REPORTS.md.
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    #[command(flatten)]
    pub progress: ProgressArgs,
    #[command(flatten)]
    pub job: JobArgs,
}

pub fn run(a: Args) -> Result<()> {
    let started = Instant::now();
    let mut progress = Progress::new(a.progress.progress, "transfer", started);
    let mut facts = Facts::default();
    let result = transfer(&a, &mut progress, &mut facts);
    let result = match (&a.report, result) {
        (Some(path), result) => {
            let report = facts.report(&a, &result, started);
            match (report.write(path), result) {
                (Ok(()), r) => r,
                // A failed transfer's own error says more than the report's.
                (Err(e), Ok(())) => Err(e),
                (Err(e), Err(first)) => {
                    eprintln!("warning: {e:#}");
                    Err(first)
                }
            }
        }
        (None, result) => result,
    };
    progress.end(&result, facts.outputs().as_deref());
    result
}

/// What the run has found out so far, for `--report` (also when it fails part way).
#[derive(Default)]
struct Facts {
    identity_vertices: Option<usize>,
    identity_triangles: Option<usize>,
    model: Option<String>,
    backend: Option<String>,
    correspondence_network: Option<String>,
    read_pose_s: Option<f64>,
    open_s: Option<f64>,
    transfer: Option<TransferReport>,
}

impl Facts {
    fn outputs(&self) -> Option<Vec<PathBuf>> {
        self.transfer.as_ref().map(|t| t.outputs.clone())
    }

    fn report(&self, a: &Args, result: &Result<()>, started: Instant) -> Report {
        Report {
            npt_report: REPORT_VERSION,
            command: "transfer",
            npt_version: env!("CARGO_PKG_VERSION"),
            status: if result.is_ok() { "ok" } else { "failed" },
            error: result.as_ref().err().map(|e| format!("{e:#}")),
            identity: IdentityReport {
                path: a.identity.clone(),
                vertices: self.identity_vertices,
                triangles: self.identity_triangles,
            },
            model: self.model.clone(),
            backend: self.backend.clone(),
            correspondence_network: self.correspondence_network.clone(),
            transfer: self.transfer.clone(),
            timings_s: RunTimings {
                read_pose: self.read_pose_s,
                open: self.open_s,
                total: started.elapsed().as_secs_f64(),
            },
        }
    }
}

/// A progress line about the one item of `npt transfer`.
fn emit(
    progress: &Progress,
    pose: &Path,
    stage: Stage,
    frame: Option<usize>,
    frames: Option<usize>,
) {
    let event = Event {
        item: Some(1),
        items: Some(1),
        input: Some(pose),
        frame,
        frames,
        ..Event::default()
    };
    progress.emit(stage, &event);
}

fn transfer(a: &Args, progress: &mut Progress, facts: &mut Facts) -> Result<()> {
    let started = Instant::now();
    emit(progress, &a.pose, Stage::Read, None, None);
    a.job.source.check_pose_source(&a.pose)?;
    let seq = load_pose_sequence(&a.pose, &a.job.source.sequence_options())
        .context("cannot read the pose source")?;
    let read_pose_s = started.elapsed().as_secs_f64();
    facts.read_pose_s = Some(read_pose_s);
    let n = seq.len();
    emit(progress, &a.pose, Stage::Open, None, Some(n));
    let t = Instant::now();
    let (mut conv, model) = Converter::open(&a.job, &a.identity)?;
    let open_s = t.elapsed().as_secs_f64();
    facts.open_s = Some(open_s);
    facts.identity_vertices = Some(conv.identity.vertex_count());
    facts.identity_triangles = Some(conv.identity.triangles.len());
    facts.model = Some(model.clone());
    facts.backend = Some(conv.backend_description());
    // A single pose is one step: a bar for it would only flash.
    if n > 1 {
        progress.show_bar(n, "{bar:40} {pos}/{len} frames  {per_sec}  eta {eta}");
    }
    let progress = &*progress;
    let t = Instant::now();
    emit(progress, &a.pose, Stage::Transfer, Some(0), Some(n));
    let mut frames_done = 0;
    let mut done = conv.transfer(seq.up, &seq.frames, &seq.triangles, |k| {
        progress.bar().inc(k as u64);
        frames_done += k;
        emit(
            progress,
            &a.pose,
            Stage::Transfer,
            Some(frames_done),
            Some(n),
        );
    })?;
    let dt = t.elapsed();
    progress.bar().finish_and_clear();
    facts.backend = Some(conv.backend_description());
    let layout = if a.split {
        Layout::Split {
            dir: a.output.clone(),
            ext: a.format.clone(),
        }
    } else {
        Layout::File(a.output.clone())
    };
    crate::convert::clean_leftovers(layout.key().parent().map(std::path::Path::to_path_buf));
    let placed = done.describe();
    let warning = done.warning();
    let times = done.times;
    // Written and gone below; `done` keeps the figures for the report.
    let frames = std::mem::take(&mut done.frames);
    emit(progress, &a.pose, Stage::Write, Some(n), Some(n));
    let t_write = Instant::now();
    let written = conv.write(frames, &seq, &layout)?;
    let write_s = t_write.elapsed().as_secs_f64();
    let size = crate::convert::human_bytes(crate::convert::bytes_of(&written));
    let target = if a.split {
        format!("{} ({} files, {size})", a.output.display(), written.len())
    } else {
        format!("{} ({size})", a.output.display())
    };
    let pose_vertices = seq.frames.first().map_or(0, Vec::len);
    println!(
        "{} -> {target}: {} vertices, {} triangles, {} frame(s) (pose {pose_vertices} vertices)",
        a.identity.display(),
        conv.identity.vertex_count(),
        conv.identity.triangles.len(),
        seq.len(),
    );
    println!("{placed}");
    if let Some(w) = &warning {
        eprintln!("warning: {w}");
    }
    println!(
        "model {model}, backend {}, {:.1} ms",
        conv.backend_description(),
        dt.as_secs_f64() * 1e3
    );
    facts.correspondence_network = conv.corr_description();
    if let Some(corr) = &facts.correspondence_network {
        println!("correspondence network {corr}");
    }
    facts.transfer = Some(TransferReport::new(
        &done,
        &a.pose,
        pose_vertices,
        n,
        written,
        write_s,
        take_warnings(),
    ));
    if a.timings {
        let ms = |s: f64| format!("{:.0} ms", s * 1e3);
        println!(
            "timings: read pose {}, open (identity, weights, backend, solver) {}, facing {}, \
             network {}, correspondence {}, solve {}, write {}; total {}",
            ms(read_pose_s),
            ms(open_s),
            ms(times.facing_s),
            ms(times.network_s),
            ms(times.correspondence_s),
            ms(times.solve_s),
            ms(write_s),
            ms(started.elapsed().as_secs_f64())
        );
    }
    Ok(())
}

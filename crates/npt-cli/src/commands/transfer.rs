//! `npt transfer`: one pose source (a mesh, or an animated glTF) onto one identity mesh.

use crate::convert::{Converter, JobArgs, Layout};
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use npt_mesh::load_pose_sequence;
use std::path::PathBuf;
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
    #[command(flatten)]
    pub job: JobArgs,
}

pub fn run(a: Args) -> Result<()> {
    let started = Instant::now();
    a.job.source.check_pose_source(&a.pose)?;
    let seq = load_pose_sequence(&a.pose, &a.job.source.sequence_options())
        .context("cannot read the pose source")?;
    let read_pose_s = started.elapsed().as_secs_f64();
    let t = Instant::now();
    let (mut conv, model) = Converter::open(&a.job, &a.identity)?;
    let open_s = t.elapsed().as_secs_f64();
    let bar = if seq.len() > 1 {
        ProgressBar::new(seq.len() as u64).with_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} frames  {per_sec}  eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        )
    } else {
        ProgressBar::hidden()
    };
    let t = Instant::now();
    let done = conv.transfer(seq.up, &seq.frames, &seq.triangles, |n| bar.inc(n as u64))?;
    let dt = t.elapsed();
    bar.finish_and_clear();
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
    let t_write = Instant::now();
    let written = conv.write(done.frames, &seq, &layout)?;
    let write_s = t_write.elapsed().as_secs_f64();
    let size = crate::convert::human_bytes(crate::convert::bytes_of(&written));
    let target = if a.split {
        format!("{} ({} files, {size})", a.output.display(), written.len())
    } else {
        format!("{} ({size})", a.output.display())
    };
    println!(
        "{} -> {target}: {} vertices, {} triangles, {} frame(s) (pose {} vertices)",
        a.identity.display(),
        conv.identity.vertex_count(),
        conv.identity.triangles.len(),
        seq.len(),
        seq.frames.first().map_or(0, Vec::len)
    );
    println!("{placed}");
    if let Some(w) = warning {
        eprintln!("warning: {w}");
    }
    println!(
        "model {model}, backend {}, {:.1} ms",
        conv.backend_description(),
        dt.as_secs_f64() * 1e3
    );
    if let Some(corr) = conv.corr_description() {
        println!("correspondence network {corr}");
    }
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

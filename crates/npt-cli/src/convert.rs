//! One identity, many poses: run the network in batches and write results (static meshes, one
//! animated glTF per sequence, or one file per frame). Shared by `npt transfer` and `npt batch`.

use crate::backend::BackendArgs;
use crate::options::{FrameArgs, SourceArgs};
use crate::weights::ModelArgs;
use anyhow::{bail, Context, Result};
use glam::Vec3;
use npt_core::correspondence::Correspondence;
use npt_core::transfer::output_mesh;
use npt_deform::refine::DEFAULT_SMOOTHING;
use npt_mesh::gltf::sequence_to_gltf_bytes;
use npt_mesh::UpAxis;
use npt_mesh::{
    extension_of, moved_aside_sibling, save_mesh_with, sync_parent, temporary_sibling,
    write_atomic, Compression, Mesh, PoseSequence,
};
use npt_runtime::pipeline::{Engines, Pipeline, Settings};
use std::path::{Path, PathBuf};

mod rigged;

/// What every conversion command takes besides its inputs and outputs.
#[derive(clap::Args, Debug, Clone)]
pub struct JobArgs {
    /// Poses per network call (the GPU runs a batch in one pass).
    #[arg(long, default_value_t = 8)]
    pub batch_size: usize,
    /// How .glb/.gltf outputs store vertices: `quantize` (KHR_mesh_quantization: int16 positions,
    /// int8 normals; an animation takes about half the bytes, positions within ~0.05 mm for a
    /// body) or `none` (float32, exact). Default: quantize for animations (many frames in one
    /// file), none for single meshes and --split frames.
    #[arg(long, value_enum)]
    pub compress: Option<CompressArg>,
    /// Write the network's raw result, without the refinement that gives it the identity's surface
    /// back (as rigid as possible onto the identity's edges; `npt_deform::refine`). The raw result
    /// is ragged edge by edge: edge-length distortion about 0.3 on the kit benchmark against the
    /// refined 0.05 and the ground truth's 0.02-0.04.
    #[arg(long)]
    pub no_refine: bool,
    /// The refinement's length, as a fraction of the square root of the identity's surface area
    /// (the default is 0.19 m on a 1.7 m body): shape detail shorter than this comes from the
    /// identity mesh, longer from the network.
    #[arg(long, default_value_t = DEFAULT_SMOOTHING, value_name = "FRACTION")]
    pub smoothing: f64,
    /// Where the identity's vertices are on the pose mesh. `auto`: by vertex order when both
    /// meshes share a topology (same vertex count and triangle list: two bodies of one template,
    /// such as two kit bodies or a character and its own animation), else the network; `index`:
    /// by vertex order, an error if the topologies differ; `learned`: the correspondence network
    /// (`--corr-weights`) matches the meshes whatever their topologies; `best`: vertex order when
    /// the topologies match, else the network unless a learned result (plain, or re-matched from
    /// the network's) lies more than 1.3x closer to the pose mesh's surface on the source's first
    /// frame (three results computed; the report lists their distances); `none`: the network
    /// (with refinement) whatever the meshes. With a correspondence the identity's own surface is turned
    /// patch by patch to follow the pose mesh (rotation transfer, `npt_deform::rotation`): its
    /// shape is kept exactly; with vertex order the kit benchmark's error falls about 2x, while the
    /// shipped correspondence network is not yet accurate enough to beat the network, so `auto`
    /// does not use it (docs/CORRESPONDENCE.md has the figures). `fit`: the body model (learnt
    /// from the body kit's training identities, built into npt: `--body-model`) fitted to both meshes and the identity re-skinned
    /// into the pose's fitted rotations: for bodies of the kit's template (its vertex count and
    /// triangles), where `auto` takes it too (PMD x1e-4 0.07-0.12 on the kit benchmark against
    /// 5.8-7.8 by vertex order, docs/FIT.md); a fit that stays over 1 cm from its mesh falls back
    /// to vertex order, and the report says so.
    #[arg(long, default_value = "auto", value_parser = parse_correspondence)]
    pub correspondence: Correspondence,
    /// Body model for the fit route (a body-model file, as `cargo xtask body-model` writes);
    /// default: the shipped one (`assets/weights/npt-body.safetensors`, built into the binary,
    /// `embedded:npt-body.safetensors`), so the fit route needs no body kit.
    #[arg(long, env = "NPT_BODY_MODEL", value_name = "FILE")]
    pub body_model: Option<PathBuf>,
    /// Write a rigged glTF (.glb/.gltf): the identity with its fitted skeleton and skinning
    /// weights, and the pose source's frames as a skeletal animation (joint rotations and the
    /// root's position, interpolated between frames) instead of one morph target per frame: a
    /// twentieth of the size (docs/FIT.md, "Rigged output"). Blender imports it as an armature with an action, three.js as a
    /// skinned mesh with an animation clip. Needs the fit route (bodies of the body model's
    /// template, `--correspondence auto` or `fit`); for other meshes, or a fit that fell back
    /// to vertex order, nothing is written and the error says which route ran and why.
    #[arg(long)]
    pub rigged: bool,
    /// Correspondence network for `--correspondence learned` (safetensors); default: the shipped
    /// one (`assets/weights/npt-corr.safetensors`, built into the binary).
    #[arg(long, env = "NPT_CORR_WEIGHTS", value_name = "FILE")]
    pub corr_weights: Option<PathBuf>,
    #[command(flatten)]
    pub model: ModelArgs,
    #[command(flatten)]
    pub source: SourceArgs,
    #[command(flatten)]
    pub frame: FrameArgs,
    #[command(flatten)]
    pub backend: BackendArgs,
}

fn parse_correspondence(s: &str) -> Result<Correspondence, String> {
    Correspondence::parse(s)
        .ok_or_else(|| format!("{s:?} is not auto, index, learned, best, fit or none"))
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum CompressArg {
    None,
    Quantize,
}

impl From<CompressArg> for Compression {
    fn from(c: CompressArg) -> Self {
        match c {
            CompressArg::None => Compression::None,
            CompressArg::Quantize => Compression::Quantize,
        }
    }
}

pub use npt_runtime::pipeline::Transferred;

/// One identity and its output settings around the shared transfer pipeline
/// ([`npt_runtime::Pipeline`]: routes, facings, refinement).
pub struct Converter {
    /// What runs the networks.
    pub engines: Engines,
    pipeline: Pipeline,
    pub identity: Mesh,
    pub identity_path: PathBuf,
    /// The identity's up axis, resolved once from its file and `--up`/`--identity-up`.
    pub identity_up: UpAxis,
    /// `--compress`, when given (else [`Converter::compression`]'s defaults).
    pub compress: Option<Compression>,
    /// `--rigged`: write results as a skinned glTF with a skeletal animation (`rigged.rs`).
    rigged: bool,
    /// What the last transfer's route was and, on the fit route, its pose fits (rigged output
    /// is made of them).
    last: Option<rigged::LastTransfer>,
}

/// Where a sequence's results go.
#[derive(Debug, Clone, PartialEq)]
pub enum Layout {
    /// One file: a posed mesh for a single frame, an animated glTF for several.
    File(PathBuf),
    /// A folder with one file per frame, `frame_00000.EXT`, ..., and a [`SPLIT_COMPLETE`] marker.
    Split { dir: PathBuf, ext: String },
}

/// Written last into a `--split` folder (which is renamed into place whole): a folder without it
/// is not a finished output, so resuming never takes a partial folder for a done one.
pub const SPLIT_COMPLETE: &str = ".npt-complete";

impl Layout {
    /// The file or folder this layout owns (what skip-existing and name clashes look at).
    pub fn key(&self) -> PathBuf {
        match self {
            Layout::File(p) => p.clone(),
            Layout::Split { dir, .. } => dir.clone(),
        }
    }

    /// Whether a finished output is already there (what skip-existing looks at). A `--split`
    /// folder counts only with its completion marker.
    pub fn is_done(&self) -> bool {
        match self {
            Layout::File(p) => p.is_file(),
            Layout::Split { dir, .. } => dir.join(SPLIT_COMPLETE).is_file(),
        }
    }

    /// Something is at the output path but it is not a finished output.
    pub fn is_blocked(&self) -> bool {
        self.key().exists() && !self.is_done()
    }
}

/// Whether every entry of `dir` is a `frame_NNNNN.{obj,glb,gltf}` file or the completion marker
/// (true for an empty folder).
fn holds_only_split_output(dir: &Path) -> bool {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return false;
    };
    entries.into_iter().all(|e| {
        let Ok(e) = e else { return false };
        let name = e.file_name().to_string_lossy().into_owned();
        let frame = name
            .strip_prefix("frame_")
            .and_then(|r| r.split_once('.'))
            .is_some_and(|(n, ext)| {
                n.len() == 5
                    && n.bytes().all(|b| b.is_ascii_digit())
                    && ["obj", "glb", "gltf"].contains(&ext)
            });
        e.path().is_file() && (frame || name == SPLIT_COMPLETE)
    })
}

/// Total size of the files at `paths` (missing ones count 0).
pub fn bytes_of(paths: &[PathBuf]) -> u64 {
    paths
        .iter()
        .filter_map(|p| std::fs::metadata(p).ok())
        .map(|m| m.len())
        .sum()
}

/// A byte count for people: "812 KB", "12.3 MB".
pub fn human_bytes(n: u64) -> String {
    match n {
        0..=999 => format!("{n} B"),
        1_000..=999_999 => format!("{:.0} KB", n as f64 / 1e3),
        _ => format!("{:.1} MB", n as f64 / 1e6),
    }
}

fn split_paths(dir: &Path, ext: &str, frames: usize) -> Vec<PathBuf> {
    (0..frames)
        .map(|k| dir.join(format!("frame_{k:05}.{ext}")))
        .collect()
}

impl Converter {
    /// Loads the identity and the weights and opens the backend. Also returns a line naming the
    /// model, for the commands' reports.
    pub fn open(job: &JobArgs, identity_path: &Path) -> Result<(Self, String)> {
        let identity = job.source.load_identity(identity_path)?;
        let (weights, path) = job.model.load()?;
        let backend = crate::backend::open(&job.backend, &weights.network)?;
        let model = format!(
            "{} ({})",
            npt_runtime::describe_weights(&path),
            weights.config().variant
        );
        let identity_up = job.frame.identity_axis(UpAxis::of_file(identity_path));
        let f = &job.frame;
        let settings = Settings {
            identity_up,
            pose_up: f.pose_up_forced(),
            identity_facing: f.identity_facing(),
            pose_facing: f.pose_facing(),
            scale: f.scale,
            weld: !f.no_weld,
            refine: (!job.no_refine).then_some(job.smoothing),
            correspondence: job.correspondence,
            batch: job.batch_size,
        };
        let pipeline = Pipeline::new(
            identity.positions.clone(),
            identity.triangles.clone(),
            settings,
        )
        .with_context(|| {
            format!(
                "cannot set up the transfer onto {}",
                identity_path.display()
            )
        })?;
        let pipeline = match body_model(job)? {
            Some(model) => pipeline.with_body_model(model),
            None => pipeline,
        };
        let engines = Engines::new(
            backend,
            job.backend.backend,
            job.backend.adapter.clone(),
            job.corr_weights.clone(),
        )
        .with_corr_notice(crate::warnings::warn);
        let conv = Converter {
            engines,
            pipeline,
            identity,
            identity_path: identity_path.to_path_buf(),
            identity_up,
            compress: job.compress.map(Compression::from),
            rigged: job.rigged,
            last: None,
        };
        if job.rigged {
            conv.check_rigged(job.correspondence)?;
        }
        Ok((conv, model))
    }

    /// What runs the pose-transfer network.
    pub fn backend_description(&self) -> String {
        self.engines.backend.describe()
    }

    /// The correspondence network's file and engine, once the learned route has used it.
    pub fn corr_description(&self) -> Option<String> {
        self.engines.corr_description()
    }

    /// Whether single-frame pose sources may share one network call
    /// ([`npt_runtime::pipeline::Pipeline::sources_share_calls`]).
    pub fn sources_share_calls(&self) -> bool {
        // A rigged output is made of its own source's fits.
        self.pipeline.sources_share_calls() && !self.rigged
    }

    /// Transfers every frame onto the identity ([`Pipeline::transfer`]); `done(n)` after each
    /// batch. `pose_up` is the frames' own file convention ([`PoseSequence::up`]).
    pub fn transfer(
        &mut self,
        pose_up: UpAxis,
        frames: &[Vec<Vec3>],
        pose_triangles: &[[u32; 3]],
        done: impl FnMut(usize),
    ) -> Result<Transferred> {
        let done = self
            .pipeline
            .transfer(&mut self.engines, pose_up, frames, pose_triangles, done)
            .with_context(|| format!("transfer onto {} failed", self.identity_path.display()))?;
        self.last = Some(rigged::LastTransfer::of(&done));
        Ok(done)
    }

    /// The identity in one result pose: its faces, UVs and materials, normals recomputed. glTF
    /// outputs are Y up (the specification) whatever the identity's axes; OBJ outputs keep them.
    pub fn posed(&self, positions: Vec<Vec3>, output: &Path) -> Mesh {
        output_mesh(&self.identity, positions, self.identity_up, output)
    }

    fn axes_for(&self, mut positions: Vec<Vec3>, output: &Path) -> Vec<Vec3> {
        self.identity_up.points_for_output(&mut positions, output);
        positions
    }

    /// How `output` stores vertices: `--compress` if given, else quantized for an animation and
    /// exact for one mesh. Quantizing is refused for OBJ (text floats), not silently dropped.
    fn compression(&self, output: &Path, animated: bool) -> Result<Compression> {
        let gltf = matches!(extension_of(output).as_str(), "glb" | "gltf");
        match self.compress {
            Some(Compression::Quantize) if !gltf => bail!(
                "{}: --compress quantize needs .glb or .gltf output",
                output.display()
            ),
            Some(c) => Ok(c),
            None if animated && gltf => Ok(Compression::Quantize),
            None => Ok(Compression::None),
        }
    }

    /// Writes results of `seq` as `layout` says; every file is written atomically.
    pub fn write(
        &self,
        results: Vec<Vec<Vec3>>,
        seq: &PoseSequence,
        layout: &Layout,
    ) -> Result<Vec<PathBuf>> {
        // The backends and `transfer_with` already refuse non-finite data; this is the last gate
        // before anything reaches a file, whatever produced the results.
        if let Some(k) = results
            .iter()
            .position(|r| r.iter().any(|p| !p.is_finite()))
        {
            bail!(
                "{}: result {k} has non-finite coordinates; nothing written",
                layout.key().display()
            );
        }
        if let Some(parent) = layout.key().parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("cannot create {}", parent.display()))?;
        }
        if self.rigged {
            return self.write_rigged(results.len(), seq, layout);
        }
        match layout {
            Layout::Split { dir, ext } => self.write_split(results, dir, ext),
            Layout::File(path) if results.len() == 1 => {
                let r = results.into_iter().next().unwrap_or_default();
                save_mesh_with(&self.posed(r, path), path, self.compression(path, false)?)
                    .with_context(|| format!("cannot write {}", path.display()))?;
                Ok(vec![path.clone()])
            }
            Layout::File(path) => {
                let ext = extension_of(path);
                let binary = match ext.as_str() {
                    "glb" => true,
                    "gltf" => false,
                    _ => bail!(
                        "{}: {} frames need an animated .glb or .gltf output (or --split for one file per frame)",
                        path.display(),
                        results.len()
                    ),
                };
                let base = self.posed(self.identity.positions.clone(), path);
                let results: Vec<Vec<Vec3>> = results
                    .into_iter()
                    .map(|r| self.axes_for(r, path))
                    .collect();
                let name = seq.name.clone().unwrap_or_else(|| "npt_transfer".into());
                let compress = self.compression(path, true)?;
                let bytes =
                    sequence_to_gltf_bytes(&base, &results, &seq.times, &name, binary, compress)
                        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
                write_atomic(path, &bytes)
                    .with_context(|| format!("cannot write {}", path.display()))?;
                Ok(vec![path.clone()])
            }
        }
    }

    /// One file per frame into a temporary folder beside `dir`, then the folder is renamed into
    /// place: a killed run leaves no partial `dir`, and a rerun with fewer frames leaves no stale
    /// ones (the old folder is replaced whole).
    fn write_split(&self, results: Vec<Vec<Vec3>>, dir: &Path, ext: &str) -> Result<Vec<PathBuf>> {
        // Only an earlier npt output (finished or not) or an empty folder is ever replaced: never
        // a folder holding anything else.
        if dir.exists() && !holds_only_split_output(dir) {
            bail!(
                "{} exists and is not an npt --split output (it holds other files): choose a new \
                 or empty folder",
                dir.display()
            );
        }
        let tmp = temporary_sibling(dir);
        let _ = std::fs::remove_dir_all(&tmp);
        let frames = results.len();
        let compress = self.compression(&dir.join(format!("frame.{ext}")), false)?;
        let written = (|| -> Result<()> {
            std::fs::create_dir_all(&tmp)
                .with_context(|| format!("cannot create {}", tmp.display()))?;
            for (r, p) in results.into_iter().zip(split_paths(&tmp, ext, frames)) {
                save_mesh_with(&self.posed(r, &p), &p, compress)
                    .with_context(|| format!("cannot write {}", p.display()))?;
            }
            write_atomic(&tmp.join(SPLIT_COMPLETE), b"npt --split output, complete\n")?;
            replace_dir(&tmp, dir)
        })();
        if let Err(e) = written {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
        Ok(split_paths(dir, ext, frames))
    }
}

/// Renames folder `new` to `dir`, replacing what `dir` holds (moved aside first, removed after).
/// Folders cannot be swapped in one rename: between the two renames `dir` is absent for an
/// instant, and a process killed just then leaves the previous output whole in
/// `.NAME.old-HOST-PID` beside it (never a half-written `dir`: the new one only arrives complete);
/// the next run puts it back (`npt_mesh::temporaries::clean_stale_leftovers`).
fn replace_dir(new: &Path, dir: &Path) -> Result<()> {
    let old = moved_aside_sibling(dir);
    let had_old = dir.exists();
    if had_old {
        std::fs::rename(dir, &old)
            .with_context(|| format!("cannot move {} aside", dir.display()))?;
    }
    if let Err(e) = std::fs::rename(new, dir) {
        if had_old {
            let _ = std::fs::rename(&old, dir);
        }
        return Err(e).with_context(|| format!("cannot rename into {}", dir.display()));
    }
    sync_parent(dir);
    if had_old {
        let _ = std::fs::remove_dir_all(&old);
    }
    Ok(())
}

/// Cleans what killed runs on this machine left in `folders` (temporaries of dead processes; a
/// folder output they had moved aside comes back when its replacement never arrived), before
/// anything checks which outputs exist, and says what it did on stderr. Another host's files and
/// a live job's are left alone (`npt_mesh::temporaries`).
pub fn clean_leftovers(folders: impl IntoIterator<Item = PathBuf>) {
    let mut folders: Vec<PathBuf> = folders
        .into_iter()
        .map(|f| {
            if f.as_os_str().is_empty() {
                PathBuf::from(".")
            } else {
                f
            }
        })
        .collect();
    folders.sort();
    folders.dedup();
    for dir in folders {
        let done = npt_mesh::temporaries::clean_stale_leftovers(&dir);
        for p in &done.removed {
            eprintln!(
                "removed {} (left by a process that is no longer running)",
                p.display()
            );
        }
        for (from, to) in &done.restored {
            eprintln!(
                "restored {} from {} (a killed run had moved it aside)",
                to.display(),
                from.display()
            );
        }
        for (p, e) in &done.failed {
            eprintln!("warning: cannot clean up {}: {e}", p.display());
        }
    }
}

/// The body model for the fit route when the correspondence mode may take it (`auto`, `fit`):
/// the built-in one unless `--body-model` or `$NPT_BODY_MODEL` names a file. It needs no body
/// kit; a named file that cannot be read is an error, not a silent step down to vertex order.
fn body_model(job: &JobArgs) -> Result<Option<std::sync::Arc<npt_body::BodyModel>>> {
    if !matches!(
        job.correspondence,
        Correspondence::Auto | Correspondence::Fit
    ) {
        return Ok(None);
    }
    let path = npt_runtime::resolve_body_model(job.body_model.as_deref());
    let model = npt_runtime::load_body_model(&path).with_context(|| {
        format!(
            "cannot load the body model ({})",
            npt_runtime::describe_weights(&path)
        )
    })?;
    Ok(Some(model))
}

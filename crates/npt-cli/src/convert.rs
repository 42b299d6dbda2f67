//! One identity, many poses: run the network in batches and write results (static meshes, one
//! animated glTF per sequence, or one file per frame). Shared by `npt transfer` and `npt batch`.

use crate::backend::BackendArgs;
use crate::options::{FrameArgs, SourceArgs};
use crate::weights::ModelArgs;
use anyhow::{bail, Context, Result};
use glam::Vec3;
use npt_core::correspondence::{
    pose_facing_by_order, pose_in_identity_frame, topology_mismatch, Correspondence,
};
use npt_core::facing::{detect_facing, Facing, FacingChoice};
use npt_core::mesh::gltf::sequence_to_gltf_bytes;
use npt_core::mesh::{
    extension_of, save_mesh_with, sync_parent, temporary_sibling, write_atomic, Compression, Mesh,
    PoseSequence,
};
use npt_core::metrics::edge_distortion;
use npt_core::transfer::{output_mesh, transfer_with, TransferOptions, UpAxis};
use npt_core::Backend;
use npt_deform::refine::{Refiner, DEFAULT_SMOOTHING};
use npt_core::corr::CorrBackend;
use npt_deform::learned::LearnedTransfer;
use npt_deform::rotation::{RotationOptions, RotationTransfer};
use std::path::{Path, PathBuf};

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
    /// (`--corr-weights`) matches the meshes whatever their topologies; `none`: the network (with
    /// refinement) whatever the meshes. With a correspondence the identity's own surface is turned
    /// patch by patch to follow the pose mesh (rotation transfer, `npt_deform::rotation`): its
    /// shape is kept exactly; with vertex order the kit benchmark's error falls about 2x, while the
    /// shipped correspondence network is not yet accurate enough to beat the network, so `auto`
    /// does not use it (docs/CORRESPONDENCE.md has the figures).
    #[arg(long, default_value = "auto", value_parser = parse_correspondence)]
    pub correspondence: Correspondence,
    /// Correspondence network for `--correspondence learned` (safetensors); default: the shipped
    /// one (`assets/weights/npt-corr.safetensors`).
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
    Correspondence::parse(s).ok_or_else(|| format!("{s:?} is not auto, index, learned or none"))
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

/// Which way a transfer went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route {
    /// The network, refined onto the identity's surface unless `--no-refine`.
    Network,
    /// Rotation transfer with vertex order as the correspondence (shared topology).
    VertexOrder,
    /// Rotation transfer with the correspondence network's matches.
    Learned,
}

impl Route {
    pub fn describe(self) -> &'static str {
        match self {
            Route::Network => "network (no correspondence)",
            Route::VertexOrder => "vertex order (shared topology), rotation transfer",
            Route::Learned => "learned (correspondence network), rotation transfer",
        }
    }
}

/// The results of one pose source and how its meshes were placed.
pub struct Transferred {
    pub frames: Vec<Vec<Vec3>>,
    /// How the frames were made.
    pub route: Route,
    pub identity_facing: Facing,
    pub pose_facing: Facing,
    /// Edge-length distortion of each result against the identity mesh (a plausibility figure
    /// that needs no ground truth; see `npt_runtime::DISTORTION_WARNING`), one per frame; on the
    /// network route taken before the refinement, which would hide a wrong facing or a mesh that
    /// is not a body.
    /// Batch conversion runs several pose files as the frames of one call and reports each.
    pub edge_distortions: Vec<Option<f64>>,
}

impl Transferred {
    /// The first result's plausibility figure (what reports and warnings show).
    pub fn edge_distortion(&self) -> Option<f64> {
        self.edge_distortions.first().copied().flatten()
    }

    /// One line for reports: the route, facings and the plausibility figure.
    pub fn describe(&self) -> String {
        format!(
            "correspondence: {}; facing identity {} pose {}, edge distortion {}",
            self.route.describe(),
            self.identity_facing,
            self.pose_facing,
            self.edge_distortion()
                .map_or_else(|| "-".into(), |d| format!("{d:.3}"))
        )
    }

    /// The apps' warning when the result looks implausible.
    pub fn warning(&self) -> Option<String> {
        self.edge_distortion()
            .and_then(npt_runtime::distortion_warning)
    }
}

pub struct Converter {
    pub backend: Box<dyn Backend + Send>,
    pub identity: Mesh,
    pub identity_path: PathBuf,
    /// The identity's up axis, resolved once from its file and `--up`/`--identity-up`.
    pub identity_up: UpAxis,
    /// The identity's facing once known (given, or found with the first pose source).
    identity_facing: Option<Facing>,
    pub frame: FrameArgs,
    /// Poses per network call (the GPU runs a batch in one pass).
    pub batch: usize,
    /// `--compress`, when given (else [`Converter::compression`]'s defaults).
    pub compress: Option<Compression>,
    /// The refinement onto the identity's surface, unless `--no-refine`.
    refiner: Option<Refiner>,
    /// `--correspondence`.
    pub correspondence: Correspondence,
    /// Rotation transfer onto the identity, factored on first use (only the vertex-order route
    /// needs it) and kept for every later source.
    rotation: Option<RotationTransfer>,
    /// `--corr-weights` (resolved when the learned route first runs).
    corr_weights: Option<PathBuf>,
    /// The correspondence network's engine, opened on first use on `--backend`'s choice.
    corr: Option<Box<dyn CorrBackend + Send>>,
    backend_args: crate::backend::BackendArgs,
    /// The learned route's state for the identity (its canonical coordinates, its factored
    /// rotation transfer), built on first use once the identity's facing is known.
    learned: Option<LearnedTransfer>,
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
        let model = format!("{} ({})", path.display(), weights.config().variant);
        let refiner = (!job.no_refine)
            .then(|| Refiner::new(&identity.positions, &identity.triangles, job.smoothing))
            .transpose()
            .with_context(|| format!("cannot refine onto {}", identity_path.display()))?;
        let conv = Converter {
            backend,
            identity,
            identity_path: identity_path.to_path_buf(),
            identity_up: job.frame.identity_axis(UpAxis::of_file(identity_path)),
            identity_facing: job.frame.identity_facing().known(),
            frame: job.frame.clone(),
            batch: job.batch_size,
            compress: job.compress.map(Compression::from),
            refiner,
            correspondence: job.correspondence,
            rotation: None,
            corr_weights: job.corr_weights.clone(),
            corr: None,
            backend_args: job.backend.clone(),
            learned: None,
        };
        Ok((conv, model))
    }

    /// The correspondence network's file and engine, once the learned route has used it.
    pub fn corr_description(&self) -> Option<String> {
        let corr = self.corr.as_ref()?;
        let path = npt_runtime::resolve_corr_weights(self.corr_weights.as_deref());
        Some(format!("{}, backend {}", path.display(), corr.describe()))
    }

    /// Edge-length distortion of a result against the identity mesh.
    pub fn edge_distortion(&self, result: &[Vec3]) -> Option<f64> {
        edge_distortion(&self.identity.triangles, result, &self.identity.positions)
    }

    /// Whether every pose source is placed the same way (no `auto` facing for poses): only then
    /// may frames of different sources share one network batch.
    pub fn pose_facing_is_fixed(&self) -> bool {
        self.frame.pose_facing().known().is_some()
    }

    /// Resolves `auto` facings on the sequence's first frame (the identity's only once per job).
    fn resolve_facing(&mut self, opts: &mut TransferOptions, first: &[Vec3]) -> Result<()> {
        let identity = match self.identity_facing {
            Some(f) => FacingChoice::Fixed(f),
            None => self.frame.identity_facing(),
        };
        let pose = self.frame.pose_facing();
        if let (FacingChoice::Fixed(i), FacingChoice::Fixed(p)) = (identity, pose) {
            opts.identity_facing = i;
            opts.pose_facing = p;
            return Ok(());
        }
        let found = detect_facing(
            self.backend.as_mut(),
            &self.identity.positions,
            &self.identity.triangles,
            first,
            opts,
            identity,
            pose,
        )
        .with_context(|| format!("transfer onto {} failed", self.identity_path.display()))?;
        opts.identity_facing = found.identity;
        opts.pose_facing = found.pose;
        self.identity_facing = Some(found.identity);
        Ok(())
    }

    /// The route for frames with `pose_triangles` (all frames of a source share its triangles):
    /// vertex order where `--correspondence` allows it and the topologies match.
    pub fn route(&self, vertices: usize, pose_triangles: &[[u32; 3]]) -> Result<Route> {
        let mismatch = || {
            topology_mismatch(
                self.identity.vertex_count(),
                &self.identity.triangles,
                vertices,
                pose_triangles,
            )
        };
        Ok(match self.correspondence {
            Correspondence::None => Route::Network,
            Correspondence::Learned => Route::Learned,
            Correspondence::Auto => match mismatch() {
                None => Route::VertexOrder,
                Some(_) => Route::Network,
            },
            Correspondence::Index => match mismatch() {
                None => Route::VertexOrder,
                Some(why) => bail!(
                    "--correspondence index needs meshes that share a topology, but {why}                      (use --correspondence auto or none)"
                ),
            },
        })
    }

    /// Transfers every frame onto the identity, `batch` at a time; `done(n)` after each batch.
    /// `pose_up` is the frames' own file convention ([`PoseSequence::up`]); `--up`/`--pose-up`
    /// override it. `pose_triangles` are the frames' triangles (they decide the route, see
    /// [`Converter::route`]). `auto` facings are found on the first frame (on the network route;
    /// with vertex order both bodies come from one template and face the same way unless the
    /// facings are given).
    pub fn transfer(
        &mut self,
        pose_up: UpAxis,
        frames: &[Vec<Vec3>],
        pose_triangles: &[[u32; 3]],
        done: impl FnMut(usize),
    ) -> Result<Transferred> {
        let route = match frames.first() {
            Some(first) => self.route(first.len(), pose_triangles)?,
            None => Route::Network,
        };
        match route {
            Route::VertexOrder => self.transfer_by_order(pose_up, frames, done),
            Route::Network => self.transfer_by_network(pose_up, frames, done),
            Route::Learned => self.transfer_by_learned(pose_up, frames, done),
        }
    }

    /// The learned route: facings as on the network route, the correspondence network run on the
    /// identity once per job and on the first frame of each source (its match holds for every
    /// frame, which share its vertices), then rotation transfer of the identity's surface.
    fn transfer_by_learned(
        &mut self,
        pose_up: UpAxis,
        frames: &[Vec<Vec3>],
        mut done: impl FnMut(usize),
    ) -> Result<Transferred> {
        let mut opts = self.frame.options(pose_up, self.identity_up);
        let Some(first) = frames.first() else {
            return self.transfer_by_network(pose_up, frames, done);
        };
        self.resolve_facing(&mut opts, first)?;
        let what = || format!("learned correspondence onto {}", self.identity_path.display());
        if self.corr.is_none() {
            let path = npt_runtime::resolve_corr_weights(self.corr_weights.as_deref());
            let weights = npt_runtime::load_corr_weights(&path)?;
            self.corr = Some(crate::backend::open_corr(&self.backend_args, &weights.network)?);
        }
        let Some(corr) = self.corr.as_deref_mut() else {
            bail!("the correspondence network is not open");
        };
        if self.learned.is_none() {
            let lt = LearnedTransfer::new(
                corr,
                &self.identity.positions,
                &self.identity.triangles,
                &opts,
                RotationOptions::default(),
            )
            .with_context(what)?;
            self.learned = Some(lt);
        }
        let Some(lt) = self.learned.as_ref() else {
            bail!("the learned route is not set up");
        };
        let matched = lt.match_pose(corr, first, &opts).with_context(what)?;
        let mut out = Vec::with_capacity(frames.len());
        for chunk in frames.chunks(self.batch.max(1)) {
            let refs: Vec<&[Vec3]> = chunk.iter().map(Vec::as_slice).collect();
            out.extend(lt.transfer_many(&matched, &refs, &opts, None).with_context(what)?);
            done(chunk.len());
        }
        let edge_distortions = out.iter().map(|r| self.edge_distortion(r)).collect();
        Ok(Transferred {
            frames: out,
            route: Route::Learned,
            identity_facing: opts.identity_facing,
            pose_facing: opts.pose_facing,
            edge_distortions,
        })
    }

    /// The vertex-order route: each frame's points, placed in the identity's frame, are the
    /// targets of a rotation transfer of the identity's surface. An `auto` pose facing is the
    /// quarter turn that best lines the first frame up with the identity, vertex by vertex
    /// (exact for bodies of one template whatever their poses); an `auto` identity facing is the
    /// one found earlier in the job, else the convention (+z): the result faces the identity's way.
    fn transfer_by_order(
        &mut self,
        pose_up: UpAxis,
        frames: &[Vec<Vec3>],
        mut done: impl FnMut(usize),
    ) -> Result<Transferred> {
        let mut opts = self.frame.options(pose_up, self.identity_up);
        if let Some(f) = self.identity_facing {
            opts.identity_facing = f;
        }
        if let (None, Some(first)) = (self.frame.pose_facing().known(), frames.first()) {
            opts.pose_facing = pose_facing_by_order(&self.identity.positions, first, &opts);
        }
        if self.rotation.is_none() {
            let rt = RotationTransfer::new(
                &self.identity.positions,
                &self.identity.triangles,
                RotationOptions::default(),
            )
            .with_context(|| {
                format!(
                    "cannot set up rotation transfer onto {}",
                    self.identity_path.display()
                )
            })?;
            self.rotation = Some(rt);
        }
        let Some(rt) = self.rotation.as_ref() else {
            bail!("rotation transfer is not set up");
        };
        let mut out = Vec::with_capacity(frames.len());
        for chunk in frames.chunks(self.batch.max(1)) {
            let targets: Vec<Vec<Vec3>> = chunk
                .iter()
                .map(|f| pose_in_identity_frame(&self.identity.positions, f, &opts))
                .collect::<Result<_, _>>()
                .with_context(|| {
                    format!("transfer onto {} failed", self.identity_path.display())
                })?;
            let refs: Vec<&[Vec3]> = targets.iter().map(Vec::as_slice).collect();
            out.extend(rt.transfer_many(&refs).with_context(|| {
                format!(
                    "rotation transfer onto {} failed",
                    self.identity_path.display()
                )
            })?);
            done(chunk.len());
        }
        let edge_distortions = out.iter().map(|r| self.edge_distortion(r)).collect();
        Ok(Transferred {
            frames: out,
            route: Route::VertexOrder,
            identity_facing: opts.identity_facing,
            pose_facing: opts.pose_facing,
            edge_distortions,
        })
    }

    fn transfer_by_network(
        &mut self,
        pose_up: UpAxis,
        frames: &[Vec<Vec3>],
        mut done: impl FnMut(usize),
    ) -> Result<Transferred> {
        let mut opts = self.frame.options(pose_up, self.identity_up);
        if let Some(first) = frames.first() {
            self.resolve_facing(&mut opts, first)?;
        }
        let mut out = Vec::with_capacity(frames.len());
        let mut edge_distortions = Vec::with_capacity(frames.len());
        for chunk in frames.chunks(self.batch.max(1)) {
            let refs: Vec<&[Vec3]> = chunk.iter().map(Vec::as_slice).collect();
            let raw = transfer_with(
                self.backend.as_mut(),
                &self.identity.positions,
                &refs,
                &opts,
            )
            .with_context(|| format!("transfer onto {} failed", self.identity_path.display()))?;
            edge_distortions.extend(raw.iter().map(|r| self.edge_distortion(r)));
            match &self.refiner {
                // The chunk's frames in parallel, on the one factored system.
                Some(refiner) => {
                    let raw: Vec<&[Vec3]> = raw.iter().map(Vec::as_slice).collect();
                    out.extend(refiner.refine_many(&raw).with_context(|| {
                        format!("refinement onto {} failed", self.identity_path.display())
                    })?);
                }
                None => out.extend(raw),
            }
            done(chunk.len());
        }
        Ok(Transferred {
            frames: out,
            route: Route::Network,
            identity_facing: opts.identity_facing,
            pose_facing: opts.pose_facing,
            edge_distortions,
        })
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
/// instant, and a process killed just then leaves the previous output whole in `.NAME.old-PID`
/// beside it (never a half-written `dir`: the new one only arrives complete).
fn replace_dir(new: &Path, dir: &Path) -> Result<()> {
    let old = dir.with_file_name(format!(
        ".{}.old-{}",
        dir.file_name()
            .map(|n| n.to_string_lossy())
            .unwrap_or_default(),
        std::process::id()
    ));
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

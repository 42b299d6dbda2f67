//! One identity, many poses: run the network in batches and write results (static meshes, one
//! animated glTF per sequence, or one file per frame). Shared by `npt transfer` and `npt batch`.

use crate::backend::BackendArgs;
use crate::options::{FrameArgs, SourceArgs};
use crate::weights::ModelArgs;
use anyhow::{bail, Context, Result};
use glam::Vec3;
use npt_core::mesh::gltf::sequence_to_gltf_bytes;
use npt_core::mesh::{extension_of, save_mesh, write_atomic, Mesh, PoseSequence};
use npt_core::transfer::transfer_with;
use npt_core::Backend;
use std::path::{Path, PathBuf};

/// What every conversion command takes besides its inputs and outputs.
#[derive(clap::Args, Debug, Clone)]
pub struct JobArgs {
    /// Poses per network call (the GPU runs a batch in one pass).
    #[arg(long, default_value_t = 8)]
    pub batch_size: usize,
    #[command(flatten)]
    pub model: ModelArgs,
    #[command(flatten)]
    pub source: SourceArgs,
    #[command(flatten)]
    pub frame: FrameArgs,
    #[command(flatten)]
    pub backend: BackendArgs,
}

pub struct Converter {
    pub backend: Box<dyn Backend + Send>,
    pub identity: Mesh,
    pub identity_path: PathBuf,
    pub frame: FrameArgs,
    /// Poses per network call (the GPU runs a batch in one pass).
    pub batch: usize,
}

/// Where a sequence's results go.
#[derive(Debug, Clone, PartialEq)]
pub enum Layout {
    /// One file: a posed mesh for a single frame, an animated glTF for several.
    File(PathBuf),
    /// A folder with one file per frame, `frame_00000.EXT`, ...
    Split { dir: PathBuf, ext: String },
}

impl Layout {
    /// The file or folder this layout owns (what skip-existing and name clashes look at).
    pub fn key(&self) -> PathBuf {
        match self {
            Layout::File(p) => p.clone(),
            Layout::Split { dir, .. } => dir.clone(),
        }
    }

    /// Every path this layout writes for `frames` frames (for skip-existing checks).
    pub fn paths(&self, frames: usize) -> Vec<PathBuf> {
        match self {
            Layout::File(p) => vec![p.clone()],
            Layout::Split { dir, ext } => (0..frames)
                .map(|k| dir.join(format!("frame_{k:05}.{ext}")))
                .collect(),
        }
    }
}

impl Converter {
    /// Loads the identity and the weights and opens the backend. Also returns a line naming the
    /// model, for the commands' reports.
    pub fn open(job: &JobArgs, identity_path: &Path) -> Result<(Self, String)> {
        let identity = job.source.load_identity(identity_path)?;
        let (weights, path) = job.model.load()?;
        let backend = crate::backend::open(
            &job.backend,
            &weights.network,
            npt_gpu::EngineOptions::default(),
        )?;
        let model = format!("{} ({})", path.display(), weights.config().variant);
        let conv = Converter {
            backend,
            identity,
            identity_path: identity_path.to_path_buf(),
            frame: job.frame.clone(),
            batch: job.batch_size,
        };
        Ok((conv, model))
    }

    /// Transfers every frame onto the identity, `batch` at a time; `done(n)` after each batch.
    pub fn transfer(
        &mut self,
        pose_path: &Path,
        frames: &[Vec<Vec3>],
        mut done: impl FnMut(usize),
    ) -> Result<Vec<Vec<Vec3>>> {
        let opts = self.frame.options(pose_path, &self.identity_path);
        let mut out = Vec::with_capacity(frames.len());
        for chunk in frames.chunks(self.batch.max(1)) {
            let refs: Vec<&[Vec3]> = chunk.iter().map(Vec::as_slice).collect();
            out.extend(
                transfer_with(
                    self.backend.as_mut(),
                    &self.identity.positions,
                    &refs,
                    &opts,
                )
                .context("transfer failed")?,
            );
            done(chunk.len());
        }
        Ok(out)
    }

    /// The identity in one result pose: its faces, UVs and materials, normals recomputed. glTF
    /// outputs are Y up (the specification) whatever the identity's axes; OBJ outputs keep them.
    pub fn posed(&self, positions: Vec<Vec3>, output: &Path) -> Mesh {
        let mut m = self
            .identity
            .with_positions(self.axes_for(positions, output));
        m.normals = Some(m.compute_normals());
        m
    }

    fn axes_for(&self, mut positions: Vec<Vec3>, output: &Path) -> Vec<Vec3> {
        self.frame
            .identity_axis(&self.identity_path)
            .points_for_output(&mut positions, output);
        positions
    }

    /// Writes results of `seq` as `layout` says; every file is written atomically.
    pub fn write(
        &self,
        results: Vec<Vec<Vec3>>,
        seq: &PoseSequence,
        layout: &Layout,
    ) -> Result<Vec<PathBuf>> {
        match layout {
            Layout::Split { dir, .. } => {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("cannot create {}", dir.display()))?;
                let paths = layout.paths(results.len());
                for (r, p) in results.into_iter().zip(&paths) {
                    save_mesh(&self.posed(r, p), p)
                        .with_context(|| format!("cannot write {}", p.display()))?;
                }
                Ok(paths)
            }
            Layout::File(path) if results.len() == 1 => {
                let r = results.into_iter().next().unwrap_or_default();
                save_mesh(&self.posed(r, path), path)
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
                let bytes = sequence_to_gltf_bytes(&base, &results, &seq.times, &name, binary)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
                write_atomic(path, &bytes)
                    .with_context(|| format!("cannot write {}", path.display()))?;
                Ok(vec![path.clone()])
            }
        }
    }
}

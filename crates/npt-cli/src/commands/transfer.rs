//! `npt transfer`: one pose mesh onto one identity mesh.

use crate::backend::{self, BackendArgs};
use anyhow::{Context, Result};
use npt_core::mesh::{load_mesh, save_mesh};
use npt_core::{transfer::transfer, Variant};
use npt_gpu::EngineOptions;
use std::path::PathBuf;
use std::time::Instant;

/// Put the identity mesh's body into the pose mesh's pose.
///
/// Both meshes are centred on their bounding-box centres for the network (the reference's
/// normalization); the result is moved back into the identity's frame and keeps the identity's vertex
/// order, faces and UVs, with normals recomputed. Vertex counts may differ.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example:\n  npt transfer --pose assets/samples/pose.obj --identity assets/samples/identity.obj -o result.obj"
)]
pub struct Args {
    /// Mesh whose pose is wanted (.obj, .gltf, .glb).
    #[arg(long)]
    pub pose: PathBuf,
    /// Mesh whose body (shape) is wanted (.obj, .gltf, .glb).
    #[arg(long)]
    pub identity: PathBuf,
    /// Output mesh (.obj, .gltf, .glb); written atomically.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Weights file (safetensors); default: the shipped model.
    #[arg(long, env = "NPT_WEIGHTS")]
    pub weights: Option<PathBuf>,
    /// Override the network variant of the weights (instance-norm or maxpool).
    #[arg(long)]
    pub variant: Option<Variant>,
    /// glTF mesh to use (name or index) when a file holds several.
    #[arg(long)]
    pub mesh: Option<String>,
    #[command(flatten)]
    pub backend: BackendArgs,
}

pub fn run(a: Args) -> Result<()> {
    let load = |p: &PathBuf| -> Result<npt_core::Mesh> {
        let m = match (&a.mesh, npt_core::mesh::extension_of(p).as_str()) {
            (Some(sel), "gltf" | "glb") => npt_core::mesh::load_gltf(p, Some(sel)),
            _ => load_mesh(p),
        };
        m.with_context(|| format!("cannot read mesh {}", p.display()))
    };
    let pose = load(&a.pose)?;
    let identity = load(&a.identity)?;
    let (weights, wpath) = crate::weights::load(a.weights.as_deref(), a.variant)?;
    let mut be = backend::open(&a.backend, &weights.network, EngineOptions::default())?;
    let t = Instant::now();
    let out = transfer(be.as_mut(), &identity.positions, &[&pose.positions])
        .context("transfer failed")?;
    let dt = t.elapsed();
    let result = identity.with_positions(out.into_iter().next().unwrap_or_default());
    let mut result = result;
    result.normals = Some(result.compute_normals());
    save_mesh(&result, &a.output)
        .with_context(|| format!("cannot write {}", a.output.display()))?;
    println!(
        "{} -> {}: {} vertices, {} triangles (pose {} vertices)",
        a.identity.display(),
        a.output.display(),
        result.vertex_count(),
        result.triangles.len(),
        pose.vertex_count()
    );
    println!(
        "model {} ({}), backend {}, {:.1} ms",
        wpath.display(),
        weights.config().variant,
        be.describe(),
        dt.as_secs_f64() * 1e3
    );
    Ok(())
}

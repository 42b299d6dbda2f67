//! What every engine of the correspondence network offers the tools.

use crate::backend::BackendError;
use glam::Vec3;

/// A forward pass of one loaded correspondence network.
pub trait CorrBackend {
    /// Human-readable name of what runs the network, e.g. "cpu: native f32 GEMM (AVX-512), 2 threads".
    fn describe(&self) -> String;

    /// The canonical coordinate of every vertex of each mesh, one output per mesh in its vertex
    /// order. Inputs are in the network frame (bounding-box centred, metres, kit facing). Meshes may
    /// have different vertex counts: each is its own instance (its own normalization statistics).
    fn canonical(&mut self, meshes: &[&[Vec3]]) -> Result<Vec<Vec<Vec3>>, BackendError>;
}

/// Checks inputs the same way for every engine: at least one mesh, and each one a point set the
/// network can see ([`npt_mesh::validate_points`]: enough vertices, all finite).
pub fn check_meshes(meshes: &[&[Vec3]]) -> Result<(), BackendError> {
    if meshes.is_empty() {
        return Err(BackendError::Input("no meshes given".into()));
    }
    for (k, m) in meshes.iter().enumerate() {
        npt_mesh::validate_points(m).map_err(|e| BackendError::Input(format!("mesh {k}: {e}")))?;
    }
    Ok(())
}

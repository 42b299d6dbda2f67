//! What every forward-pass implementation (CPU reference, GPU, native CPU) offers the tools.

use glam::Vec3;

#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    #[error("{0}")]
    Input(String),
    #[error("device: {0}")]
    Device(String),
}

/// A forward pass of one loaded network. Inputs are already normalized (centred); outputs are in the
/// same space, one per pose, in the identity's vertex order.
pub trait Backend {
    /// Human-readable name of what runs the network, e.g. "gpu: llvmpipe (Vulkan)".
    fn describe(&self) -> String;

    /// Runs every pose against one identity. All poses in one call must have the same vertex count.
    fn forward(
        &mut self,
        identity: &[Vec3],
        poses: &[&[Vec3]],
    ) -> Result<Vec<Vec<Vec3>>, BackendError>;

    /// Time per kernel family (ms) of one forward pass, where the backend can measure it.
    fn kernel_profile(
        &mut self,
        _identity: &[Vec3],
        _poses: &[&[Vec3]],
    ) -> Result<Option<Vec<(&'static str, f64)>>, BackendError> {
        Ok(None)
    }
}

/// Checks inputs the same way for every backend.
pub fn check_inputs(identity: &[Vec3], poses: &[&[Vec3]]) -> Result<(), BackendError> {
    npt_mesh::validate_points(identity)
        .map_err(|e| BackendError::Input(format!("identity: {e}")))?;
    let Some(first) = poses.first() else {
        return Err(BackendError::Input("no pose meshes given".into()));
    };
    for (k, p) in poses.iter().enumerate() {
        npt_mesh::validate_points(p).map_err(|e| BackendError::Input(format!("pose {k}: {e}")))?;
        if p.len() != first.len() {
            return Err(BackendError::Input(format!(
                "pose {k} has {} vertices but pose 0 has {}; poses in one batch must share a vertex count",
                p.len(),
                first.len()
            )));
        }
    }
    Ok(())
}

//! Pose transfer in the meshes' own frames: normalize as the reference trains, run, map back.

use crate::backend::{Backend, BackendError};
use crate::normalize::centered;
use glam::Vec3;

/// Transfers every pose onto `identity`. Both are centred on their bounding-box centres (the
/// reference's normalization); each result is shifted back into the identity's frame.
pub fn transfer(
    backend: &mut dyn Backend,
    identity: &[Vec3],
    poses: &[&[Vec3]],
) -> Result<Vec<Vec<Vec3>>, BackendError> {
    let (id, center) = centered(identity);
    let centred: Vec<Vec<Vec3>> = poses.iter().map(|p| centered(p).0).collect();
    let refs: Vec<&[Vec3]> = centred.iter().map(|p| p.as_slice()).collect();
    let out = backend.forward(&id, &refs)?;
    Ok(out
        .into_iter()
        .map(|m| m.into_iter().map(|p| p + center).collect())
        .collect())
}

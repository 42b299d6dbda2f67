//! The app's parts kept between frames: the inputs as the network sees them and each viewport's
//! drawable (filled by `derive.rs` and `view.rs`).

use crate::render::DrawMesh;
use glam::Vec3;
use npt_mesh::Mesh;
use std::sync::Arc;

/// The inputs as the network sees them: after shuffles and noise.
#[derive(Default)]
pub(crate) struct Derived {
    pub identity: Option<Mesh>,
    pub identity_perm: Option<Vec<u32>>,
    pub pose: Option<Mesh>,
    pub ground_truth: Option<Vec<Vec3>>,
    pub(super) noise: Vec<Vec3>,
}

#[derive(Default)]
pub(crate) struct View {
    pub draw: Option<Arc<DrawMesh>>,
    pub dirty: bool,
}

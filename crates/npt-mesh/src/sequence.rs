//! Pose sources with many frames: an animated glTF sampled at a frame rate, or one mesh.

use super::{extension_of, gltf, load_mesh, MeshError};
use crate::UpAxis;
use glam::Vec3;
use std::path::Path;

/// How to sample an animated pose source. Every field is optional.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SequenceOptions {
    /// Mesh by name or index (default: the one with the most vertices).
    pub mesh: Option<String>,
    /// Animation by name or index (default: the first).
    pub animation: Option<String>,
    /// Frames per second (default 30).
    pub fps: Option<f32>,
    /// Start and end time in seconds (default: the animation's own range).
    pub start: Option<f32>,
    pub end: Option<f32>,
}

/// Posed meshes sharing one topology, one per frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseSequence {
    pub name: Option<String>,
    pub frames: Vec<Vec<Vec3>>,
    /// Time of each frame in seconds from the first.
    pub times: Vec<f32>,
    pub fps: f32,
    pub triangles: Vec<[u32; 3]>,
    /// The up axis of the file the frames came from (its format's convention): it travels with
    /// the frames so that every frame is placed by its own file, never by another item's path.
    pub up: UpAxis,
}

impl PoseSequence {
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }
}

/// Loads a pose source: a glTF with an animation gives one frame per `1/fps` seconds; a glTF
/// without one, or an OBJ, gives a single frame (unless an animation was asked for by name).
pub fn load_pose_sequence(path: &Path, opts: &SequenceOptions) -> Result<PoseSequence, MeshError> {
    let ext = extension_of(path);
    if matches!(ext.as_str(), "gltf" | "glb") {
        return gltf::load_gltf_pose_source(path, opts);
    }
    Ok(single(load_mesh(path)?, UpAxis::of_file(path)))
}

pub(crate) fn single(m: super::Mesh, up: UpAxis) -> PoseSequence {
    PoseSequence {
        name: None,
        frames: vec![m.positions],
        times: vec![0.0],
        fps: 0.0,
        triangles: m.triangles,
        up,
    }
}

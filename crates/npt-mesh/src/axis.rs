//! The frame convention of a mesh file: which axis points up.

use glam::Vec3;

/// Which axis points up in a mesh file. The network's frame is Z up (the Anny body model's), which
/// is also how npt's OBJ samples are stored; glTF is Y up by specification.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum UpAxis {
    Y,
    #[default]
    Z,
}

impl UpAxis {
    /// The convention of a file type: Y for glTF (its specification), Z for everything else (OBJ:
    /// npt's samples and kit exports, as Anny; Blender writes OBJ Y up, which users pass explicitly).
    pub fn of_file(path: &std::path::Path) -> Self {
        match crate::extension_of(path).as_str() {
            "gltf" | "glb" => UpAxis::Y,
            _ => UpAxis::Z,
        }
    }

    /// Points of a mesh with this up axis, rearranged for writing to `output`: glTF files are Y up
    /// whatever the mesh's axes; other formats keep them.
    pub fn points_for_output(self, points: &mut [Vec3], output: &std::path::Path) {
        if UpAxis::of_file(output) == UpAxis::Y && self == UpAxis::Z {
            for p in points {
                *p = UpAxis::Y.from_network(*p);
            }
        }
    }

    /// Rotates a point of a mesh with this up axis into the network's Z-up frame.
    pub fn to_network(self, p: Vec3) -> Vec3 {
        match self {
            UpAxis::Z => p,
            // +90 degrees about X: up (Y) becomes Z, the glTF front (+Z) becomes -Y.
            UpAxis::Y => Vec3::new(p.x, -p.z, p.y),
        }
    }

    pub fn from_network(self, p: Vec3) -> Vec3 {
        match self {
            UpAxis::Z => p,
            UpAxis::Y => Vec3::new(p.x, p.z, -p.y),
        }
    }
}

//! npt-mesh: triangle meshes and everything about their files, with no network in sight.
//!
//! - [`Mesh`] and its checks ([`validate_points`]), welding of seams ([`Welded`]);
//! - OBJ ([`load_obj`], [`save_obj`]) and glTF ([`gltf`]: read, write, morph-target and
//!   `KHR_mesh_quantization` animations, skinned animated sources, materials and images);
//! - pose sources as frame sequences ([`load_pose_sequence`]), a file's up axis ([`UpAxis`]);
//! - density changes for tests and benchmarks ([`density`]), bounding boxes ([`bounds`]), a
//!   seedable generator ([`random`]);
//! - safe writing: [`write_atomic`], output claims ([`claim`]), leftovers of killed runs
//!   ([`temporaries`]).

mod axis;
pub mod bounds;
pub mod claim;
pub mod density;
pub mod gltf;
pub mod material;
mod obj;
pub mod random;
mod sequence;
pub mod temporaries;
mod validate;
mod weld;

use glam::{Vec2, Vec3};
use std::path::{Path, PathBuf};

pub use axis::UpAxis;
pub use gltf::{load_gltf, Compression};
pub use material::{Image, Material, MaterialGroup, Surface};
pub use obj::{load_obj, parse_obj, save_obj, to_obj_string};
pub use sequence::{load_pose_sequence, PoseSequence, SequenceOptions};
pub use temporaries::{moved_aside_sibling, temporary_sibling};
pub use validate::{validate_points, MIN_VERTICES};
pub use weld::Welded;

/// A triangle mesh. Vertex order is significant: the network's output follows the identity mesh's order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
    pub normals: Option<Vec<Vec3>>,
    pub uvs: Option<Vec<Vec2>>,
    /// Materials and which triangles use them, carried from the source file to outputs.
    pub surface: Surface,
}

#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error("cannot read or write {path}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: unsupported mesh format (expected .obj, .gltf or .glb)")]
    UnknownFormat { path: PathBuf },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

impl MeshError {
    pub(crate) fn invalid(path: &Path, message: impl Into<String>) -> Self {
        Self::Invalid {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
    pub(crate) fn parse(path: &Path, message: impl Into<String>) -> Self {
        Self::Parse {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}

impl Mesh {
    /// Builds a mesh and checks it: finite positions, indices in range, at least one triangle.
    pub fn new(positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Result<Self, String> {
        let mesh = Self {
            positions,
            triangles,
            normals: None,
            uvs: None,
            surface: Surface::default(),
        };
        mesh.check()?;
        Ok(mesh)
    }

    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Structural checks shared by every loader; returns a human-readable problem.
    pub fn check(&self) -> Result<(), String> {
        validate_points(&self.positions)?;
        if self.triangles.is_empty() {
            return Err("mesh has no triangles".into());
        }
        let n = self.positions.len() as u64;
        if let Some((i, t)) = self
            .triangles
            .iter()
            .enumerate()
            .find(|(_, t)| t.iter().any(|&k| u64::from(k) >= n))
        {
            return Err(format!(
                "triangle {i} has vertex index {:?} out of range for {n} vertices",
                t
            ));
        }
        if let Some(nr) = &self.normals {
            if nr.len() != self.positions.len() {
                return Err(format!("{} normals for {} vertices", nr.len(), n));
            }
        }
        if let Some(uv) = &self.uvs {
            if uv.len() != self.positions.len() {
                return Err(format!("{} UVs for {} vertices", uv.len(), n));
            }
        }
        Ok(())
    }

    /// Area-weighted vertex normals from the triangles.
    pub fn compute_normals(&self) -> Vec<Vec3> {
        vertex_normals(&self.positions, &self.triangles)
    }

    /// A copy with new positions (same faces, UVs); normals are recomputed when the source had them.
    pub fn with_positions(&self, positions: Vec<Vec3>) -> Self {
        let mut out = Self {
            positions,
            triangles: self.triangles.clone(),
            normals: None,
            uvs: self.uvs.clone(),
            surface: self.surface.clone(),
        };
        if self.normals.is_some() {
            out.normals = Some(out.compute_normals());
        }
        out
    }

    /// Axis-aligned bounding box (min, max). Empty meshes give (0, 0).
    pub fn bounds(&self) -> (Vec3, Vec3) {
        crate::bounds::bounds(&self.positions)
    }
}

/// Loads an OBJ, glTF or GLB file, chosen by extension.
pub fn load_mesh(path: &Path) -> Result<Mesh, MeshError> {
    match extension_of(path).as_str() {
        "obj" => load_obj(path),
        "gltf" | "glb" => load_gltf(path, None),
        _ => Err(MeshError::UnknownFormat {
            path: path.to_path_buf(),
        }),
    }
}

/// Saves as OBJ, glTF or GLB, chosen by extension. Writes a temporary file and renames it into place,
/// so an interrupted run never leaves a truncated output.
pub fn save_mesh(mesh: &Mesh, path: &Path) -> Result<(), MeshError> {
    save_mesh_with(mesh, path, Compression::None)
}

/// [`save_mesh`] with glTF vertex data stored as `compress` says (OBJ has only text floats).
pub fn save_mesh_with(mesh: &Mesh, path: &Path, compress: Compression) -> Result<(), MeshError> {
    let bytes = match extension_of(path).as_str() {
        "obj" => obj::to_obj_string(mesh).into_bytes(),
        "gltf" => gltf::to_gltf_bytes(mesh, false, compress),
        "glb" => gltf::to_gltf_bytes(mesh, true, compress),
        _ => {
            return Err(MeshError::UnknownFormat {
                path: path.to_path_buf(),
            })
        }
    };
    write_atomic(path, &bytes)
}

/// Lower-case file extension, "" when there is none.
pub fn extension_of(path: &Path) -> String {
    path.extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase()
}

/// Writes `bytes` to `path` through a temporary sibling file and a rename. The file is synced
/// before the rename (so a crash cannot leave a renamed but empty file) and its folder after it
/// where the platform allows; on any failure the temporary file is removed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), MeshError> {
    let io = |source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    };
    let tmp = temporary_sibling(path);
    let written = (|| {
        use std::io::Write;
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(io(e));
    }
    sync_parent(path);
    Ok(())
}

/// Makes a rename in `path`'s folder durable. Best effort: only Unix can open a folder to sync it.
pub fn sync_parent(path: &Path) {
    #[cfg(unix)]
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
    }
    #[cfg(not(unix))]
    let _ = path;
}

/// Area-weighted vertex normals of `positions` from `triangles` (+Z where a vertex has no area).
pub fn vertex_normals(positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    let mut acc = vec![Vec3::ZERO; positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| positions.get(i as usize).copied().unwrap_or(Vec3::ZERO));
        let n = (b - a).cross(c - a);
        for &i in t {
            if let Some(slot) = acc.get_mut(i as usize) {
                *slot += n;
            }
        }
    }
    acc.into_iter()
        .map(|n| n.try_normalize().unwrap_or(Vec3::Z))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn atomic_writes_replace_whole_files_and_leave_no_temporary_behind() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.obj");
        write_atomic(&p, b"first").unwrap();
        write_atomic(&p, b"second").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second");
        assert_eq!(names(dir.path()), ["out.obj"]);

        // The rename fails (a folder with contents sits at the path): an error, and the
        // temporary file is gone.
        let blocked = dir.path().join("blocked.obj");
        std::fs::create_dir_all(blocked.join("inside")).unwrap();
        let err = write_atomic(&blocked, b"data").unwrap_err();
        assert!(err.to_string().contains("blocked.obj"), "{err}");
        assert_eq!(names(dir.path()), ["blocked.obj", "out.obj"]);

        // Creating the temporary fails (no such folder): an error naming the target.
        let missing = dir.path().join("no/such/dir/out.obj");
        assert!(write_atomic(&missing, b"x").is_err());
    }
}

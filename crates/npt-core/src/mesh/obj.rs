//! Wavefront OBJ through tobj (polygons triangulated, all objects merged into one mesh).

use super::{Mesh, MeshError};
use glam::{Vec2, Vec3};
use std::fmt::Write as _;
use std::path::Path;

pub fn load_obj(path: &Path) -> Result<Mesh, MeshError> {
    let bytes = std::fs::read(path).map_err(|source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_obj(&bytes, path)
}

/// Parses OBJ text; `path` only names the source in errors. Materials are not loaded: the output keeps
/// the identity's geometry attributes, and material libraries are outside what the network needs.
pub fn parse_obj(bytes: &[u8], path: &Path) -> Result<Mesh, MeshError> {
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ignore_points: true,
        ignore_lines: true,
        ..Default::default()
    };
    let mut reader = std::io::BufReader::new(bytes);
    let (models, _) = tobj::load_obj_buf(&mut reader, &opts, |_| {
        Err(tobj::LoadError::OpenFileFailed)
    })
    .map_err(|e| MeshError::parse(path, format!("invalid OBJ: {e}")))?;

    let mut mesh = Mesh::default();
    let mut normals = Some(Vec::new());
    let mut uvs = Some(Vec::new());
    for m in &models {
        let mm = &m.mesh;
        let base = mesh.positions.len() as u32;
        let nv = mm.positions.len() / 3;
        mesh.positions.extend(
            mm.positions
                .chunks_exact(3)
                .map(|p| Vec3::new(p[0], p[1], p[2])),
        );
        if mm.indices.len() % 3 != 0 {
            return Err(MeshError::invalid(path, "face list is not made of triangles"));
        }
        for t in mm.indices.chunks_exact(3) {
            mesh.triangles.push([t[0] + base, t[1] + base, t[2] + base]);
        }
        // Keep an attribute only if every object has it for every vertex.
        match (&mut normals, mm.normals.len() == nv * 3) {
            (Some(n), true) => n.extend(
                mm.normals
                    .chunks_exact(3)
                    .map(|p| Vec3::new(p[0], p[1], p[2])),
            ),
            _ => normals = None,
        }
        match (&mut uvs, mm.texcoords.len() == nv * 2) {
            (Some(u), true) => u.extend(mm.texcoords.chunks_exact(2).map(|p| Vec2::new(p[0], p[1]))),
            _ => uvs = None,
        }
    }
    mesh.normals = normals.filter(|n| !n.is_empty());
    mesh.uvs = uvs.filter(|u| !u.is_empty());
    mesh.check().map_err(|m| MeshError::invalid(path, m))?;
    Ok(mesh)
}

pub(crate) fn to_obj_string(mesh: &Mesh) -> String {
    let mut s = String::with_capacity(mesh.positions.len() * 40 + mesh.triangles.len() * 30);
    s.push_str("# written by npt\n");
    for p in &mesh.positions {
        let _ = writeln!(s, "v {} {} {}", p.x, p.y, p.z);
    }
    if let Some(uv) = &mesh.uvs {
        for t in uv {
            let _ = writeln!(s, "vt {} {}", t.x, t.y);
        }
    }
    if let Some(n) = &mesh.normals {
        for t in n {
            let _ = writeln!(s, "vn {} {} {}", t.x, t.y, t.z);
        }
    }
    let (has_uv, has_n) = (mesh.uvs.is_some(), mesh.normals.is_some());
    for t in &mesh.triangles {
        s.push('f');
        for &i in t {
            let k = i + 1;
            let _ = match (has_uv, has_n) {
                (false, false) => write!(s, " {k}"),
                (true, false) => write!(s, " {k}/{k}"),
                (false, true) => write!(s, " {k}//{k}"),
                (true, true) => write!(s, " {k}/{k}/{k}"),
            };
        }
        s.push('\n');
    }
    s
}

pub fn save_obj(mesh: &Mesh, path: &Path) -> Result<(), MeshError> {
    super::write_atomic(path, to_obj_string(mesh).as_bytes())
}

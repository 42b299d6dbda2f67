//! Wavefront OBJ (polygons triangulated, all objects merged into one mesh, file vertex order kept).

use super::material::{Material, Surface};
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

/// Parses OBJ text; `path` only names the source in errors.
///
/// A small reader of our own rather than tobj: tobj renumbers vertices in order of first use by a face
/// (and drops unused ones), while the network's output must keep the identity file's vertex order.
/// Polygons are triangulated as fans; negative (relative) indices work; lines, points and groups are
/// ignored; `usemtl` runs and the `mtllib` name are kept so outputs reference the same materials. UVs and normals are kept where every vertex has exactly one.
pub fn parse_obj(bytes: &[u8], path: &Path) -> Result<Mesh, MeshError> {
    let text = std::str::from_utf8(bytes)
        .map_err(|e| MeshError::parse(path, format!("not UTF-8 text: {e}")))?;
    let mut positions: Vec<Vec3> = Vec::new();
    let mut texcoords: Vec<f32> = Vec::new();
    let mut normals: Vec<f32> = Vec::new();
    let mut tris: Vec<[u32; 3]> = Vec::new();
    let (mut corner_v, mut corner_t, mut corner_n) = (Vec::new(), Vec::new(), Vec::new());
    let mut all_t = true;
    let mut all_n = true;
    let mut surface = Surface::default();
    let mut current: Option<usize> = None;
    let mut group_start = 0u32;
    for (ln, line) in text.lines().enumerate() {
        let bad = |m: &str| MeshError::parse(path, format!("line {}: {m}", ln + 1));
        let mut it = line.split_whitespace();
        let floats = |it: std::str::SplitWhitespace, n: usize| -> Result<Vec<f32>, MeshError> {
            let v: Vec<f32> = it
                .take(n)
                .map(|t| {
                    t.parse::<f32>()
                        .map_err(|_| bad(&format!("bad number {t:?}")))
                })
                .collect::<Result<_, _>>()?;
            if v.len() < n.min(2) {
                return Err(bad("too few coordinates"));
            }
            Ok(v)
        };
        match it.next() {
            Some("v") => {
                let v = floats(it, 3)?;
                if v.len() < 3 {
                    return Err(bad("vertex needs 3 coordinates"));
                }
                positions.push(Vec3::new(v[0], v[1], v[2]));
            }
            Some("vt") => {
                let v = floats(it, 2)?;
                texcoords.extend_from_slice(&v[..2]);
            }
            Some("vn") => {
                let v = floats(it, 3)?;
                if v.len() < 3 {
                    return Err(bad("normal needs 3 coordinates"));
                }
                normals.extend_from_slice(&v);
            }
            Some("f") => {
                let mut face: Vec<(u32, Option<u32>, Option<u32>)> = Vec::new();
                for tok in it {
                    let mut parts = tok.split('/');
                    let resolve =
                        |s: Option<&str>, count: usize| -> Result<Option<u32>, MeshError> {
                            match s {
                                None | Some("") => Ok(None),
                                Some(s) => {
                                    let i: i64 =
                                        s.parse().map_err(|_| bad(&format!("bad index {s:?}")))?;
                                    let k = if i > 0 { i - 1 } else { count as i64 + i };
                                    if i == 0 || k < 0 || k >= count as i64 {
                                        return Err(bad(&format!(
                                            "index {i} out of range (1..={count})"
                                        )));
                                    }
                                    Ok(Some(k as u32))
                                }
                            }
                        };
                    let v = resolve(parts.next(), positions.len())?
                        .ok_or_else(|| bad("face corner without a vertex index"))?;
                    let t = resolve(parts.next(), texcoords.len() / 2)?;
                    let n = resolve(parts.next(), normals.len() / 3)?;
                    face.push((v, t, n));
                }
                if face.len() < 3 {
                    return Err(bad(&format!(
                        "face with {} corners is not a polygon",
                        face.len()
                    )));
                }
                for k in 1..face.len() - 1 {
                    let c = [face[0], face[k], face[k + 1]];
                    tris.push(c.map(|x| x.0));
                    for (v, t, n) in c {
                        corner_v.push(v);
                        all_t &= t.is_some();
                        all_n &= n.is_some();
                        corner_t.push(t.unwrap_or(0));
                        corner_n.push(n.unwrap_or(0));
                    }
                }
            }
            Some("usemtl") => {
                let name = it.collect::<Vec<_>>().join(" ");
                let m = match surface
                    .materials
                    .iter()
                    .position(|m| m.name.as_deref() == Some(&name))
                {
                    Some(m) => m,
                    None => {
                        surface.materials.push(Material {
                            name: Some(name),
                            ..Material::default()
                        });
                        surface.materials.len() - 1
                    }
                };
                surface.push_group(group_start, tris.len() as u32 - group_start, current);
                group_start = tris.len() as u32;
                current = Some(m);
            }
            Some("mtllib") => {
                let name = it.collect::<Vec<_>>().join(" ");
                if !name.is_empty() {
                    surface.obj_mtllib = Some(path.parent().unwrap_or(Path::new("")).join(name));
                }
            }
            _ => {}
        }
    }
    surface.push_group(group_start, tris.len() as u32 - group_start, current);
    if surface.materials.is_empty() {
        surface.groups.clear();
    }
    let nv = positions.len();
    let mut mesh = Mesh {
        positions,
        triangles: tris,
        normals: None,
        uvs: None,
        surface,
    };
    if all_t {
        mesh.uvs = per_vertex::<2>(&texcoords, &corner_t, &corner_v, nv)
            .map(|v| v.into_iter().map(Vec2::from).collect());
    }
    if all_n {
        mesh.normals = per_vertex::<3>(&normals, &corner_n, &corner_v, nv)
            .map(|v| v.into_iter().map(Vec3::from).collect());
    }
    mesh.check().map_err(|m| MeshError::invalid(path, m))?;
    Ok(mesh)
}

/// One attribute value per position, when every corner of a position uses the same value (the
/// common case of files written per vertex); `None` when the attribute is absent, incomplete or
/// split at seams.
fn per_vertex<const N: usize>(
    values: &[f32],
    indices: &[u32],
    position_indices: &[u32],
    nv: usize,
) -> Option<Vec<[f32; N]>> {
    if values.is_empty() || indices.len() != position_indices.len() {
        return None;
    }
    let mut out: Vec<Option<u32>> = vec![None; nv];
    for (&p, &a) in position_indices.iter().zip(indices) {
        let slot = out.get_mut(p as usize)?;
        match slot {
            Some(prev) if *prev != a => return None,
            _ => *slot = Some(a),
        }
    }
    out.into_iter()
        .map(|a| {
            let a = a? as usize;
            let v = values.get(a * N..a * N + N)?;
            v.try_into().ok()
        })
        .collect()
}

pub fn to_obj_string(mesh: &Mesh) -> String {
    let mut s = String::with_capacity(mesh.positions.len() * 40 + mesh.triangles.len() * 30);
    s.push_str("# written by npt\n");
    if let Some(lib) = &mesh.surface.obj_mtllib {
        let lib = std::path::absolute(lib).unwrap_or_else(|_| lib.clone());
        let _ = writeln!(s, "mtllib {}", lib.display());
    }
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
    let groups = mesh.surface.groups_for(mesh.triangles.len());
    let mut next_group = groups.iter().peekable();
    for (i, t) in mesh.triangles.iter().enumerate() {
        if let Some(g) = next_group.next_if(|g| g.first_triangle as usize == i) {
            if let Some(name) = g
                .material
                .and_then(|m| mesh.surface.materials[m].name.as_deref())
            {
                let _ = writeln!(s, "usemtl {name}");
            }
        }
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

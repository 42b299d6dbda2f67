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
    let mut r = ObjReader::default();
    for (ln, line) in text.lines().enumerate() {
        let bad = |m: &str| MeshError::parse(path, format!("line {}: {m}", ln + 1));
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let v = floats(it, 3, &bad)?;
                if v.len() < 3 {
                    return Err(bad("vertex needs 3 coordinates"));
                }
                r.positions.push(Vec3::new(v[0], v[1], v[2]));
            }
            Some("vt") => {
                let v = floats(it, 2, &bad)?;
                r.texcoords.extend_from_slice(&v[..2]);
            }
            Some("vn") => {
                let v = floats(it, 3, &bad)?;
                if v.len() < 3 {
                    return Err(bad("normal needs 3 coordinates"));
                }
                r.normals.extend_from_slice(&v);
            }
            Some("f") => r.face(it, &bad)?,
            Some("usemtl") => r.use_material(it.collect::<Vec<_>>().join(" ")),
            Some("mtllib") => {
                let name = it.collect::<Vec<_>>().join(" ");
                if !name.is_empty() {
                    r.surface.obj_mtllib = Some(path.parent().unwrap_or(Path::new("")).join(name));
                }
            }
            _ => {}
        }
    }
    let mesh = r.finish();
    mesh.check().map_err(|m| MeshError::invalid(path, m))?;
    Ok(mesh)
}

/// Up to `n` numbers of a line (at least `min(n, 2)`).
fn floats(
    it: std::str::SplitWhitespace,
    n: usize,
    bad: &impl Fn(&str) -> MeshError,
) -> Result<Vec<f32>, MeshError> {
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
}

/// A 1-based (or negative, relative) OBJ index into a list of `count`, as 0-based; `None` when empty.
fn resolve(
    s: Option<&str>,
    count: usize,
    bad: &impl Fn(&str) -> MeshError,
) -> Result<Option<u32>, MeshError> {
    match s {
        None | Some("") => Ok(None),
        Some(s) => {
            let i: i64 = s.parse().map_err(|_| bad(&format!("bad index {s:?}")))?;
            let k = if i > 0 { i - 1 } else { count as i64 + i };
            if i == 0 || k < 0 || k >= count as i64 {
                return Err(bad(&format!("index {i} out of range (1..={count})")));
            }
            Ok(Some(k as u32))
        }
    }
}

/// What the lines read so far hold: the lists of the file, and per triangle corner the indices
/// its `f` line gave (UVs and normals are resolved per vertex at the end).
#[derive(Default)]
struct ObjReader {
    positions: Vec<Vec3>,
    texcoords: Vec<f32>,
    normals: Vec<f32>,
    tris: Vec<[u32; 3]>,
    corner_v: Vec<u32>,
    corner_t: Vec<u32>,
    corner_n: Vec<u32>,
    /// Some corner so far lacked a UV / a normal index.
    missing_t: bool,
    missing_n: bool,
    surface: Surface,
    current: Option<usize>,
    group_start: u32,
}

impl ObjReader {
    /// An `f` line: its corners resolved, the polygon triangulated as a fan.
    fn face(
        &mut self,
        it: std::str::SplitWhitespace,
        bad: &impl Fn(&str) -> MeshError,
    ) -> Result<(), MeshError> {
        let mut face: Vec<(u32, Option<u32>, Option<u32>)> = Vec::new();
        for tok in it {
            let mut parts = tok.split('/');
            let v = resolve(parts.next(), self.positions.len(), bad)?
                .ok_or_else(|| bad("face corner without a vertex index"))?;
            let t = resolve(parts.next(), self.texcoords.len() / 2, bad)?;
            let n = resolve(parts.next(), self.normals.len() / 3, bad)?;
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
            self.tris.push(c.map(|x| x.0));
            for (v, t, n) in c {
                self.corner_v.push(v);
                self.missing_t |= t.is_none();
                self.missing_n |= n.is_none();
                self.corner_t.push(t.unwrap_or(0));
                self.corner_n.push(n.unwrap_or(0));
            }
        }
        Ok(())
    }

    /// A `usemtl` line: the triangles so far close a group; later ones use `name`.
    fn use_material(&mut self, name: String) {
        let surface = &mut self.surface;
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
        let end = self.tris.len() as u32;
        surface.push_group(self.group_start, end - self.group_start, self.current);
        self.group_start = end;
        self.current = Some(m);
    }

    fn finish(mut self) -> Mesh {
        let end = self.tris.len() as u32;
        self.surface
            .push_group(self.group_start, end - self.group_start, self.current);
        if self.surface.materials.is_empty() {
            self.surface.groups.clear();
        }
        let nv = self.positions.len();
        let uvs = (!self.missing_t)
            .then(|| per_vertex::<2>(&self.texcoords, &self.corner_t, &self.corner_v, nv))
            .flatten()
            .map(|v| v.into_iter().map(Vec2::from).collect());
        let normals = (!self.missing_n)
            .then(|| per_vertex::<3>(&self.normals, &self.corner_n, &self.corner_v, nv))
            .flatten()
            .map(|v| v.into_iter().map(Vec3::from).collect());
        Mesh {
            positions: self.positions,
            triangles: self.tris,
            normals,
            uvs,
            surface: self.surface,
        }
    }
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

//! glTF 2.0 (.gltf / .glb) static meshes: read one mesh with its node transform, write one mesh.

use super::{extension, Mesh, MeshError};
use base64::Engine as _;
use glam::{Mat4, Vec2, Vec3};
use gltf::mesh::Mode;
use serde_json::json;
use std::path::Path;

/// Loads one mesh from a glTF or GLB file, all its triangle primitives merged, in scene coordinates
/// (the instancing node's world transform applied). `select` names a mesh by name or index; without it
/// the mesh instance with the most vertices is taken (the body, not its eyes or accessories).
pub fn load_gltf(path: &Path, select: Option<&str>) -> Result<Mesh, MeshError> {
    let bytes = std::fs::read(path).map_err(|source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_gltf(&bytes, path, select)
}

/// Parses glTF/GLB bytes; external buffers are resolved next to `path`.
pub fn parse_gltf(bytes: &[u8], path: &Path, select: Option<&str>) -> Result<Mesh, MeshError> {
    let g = gltf::Gltf::from_slice(bytes)
        .map_err(|e| MeshError::parse(path, format!("invalid glTF: {e}")))?;
    let base = path.parent();
    let buffers = gltf::import_buffers(&g.document, base, g.blob.clone())
        .map_err(|e| MeshError::parse(path, format!("cannot load glTF buffers: {e}")))?;
    let doc = &g.document;

    // Every mesh instance in the scene with its world transform.
    let mut instances: Vec<(gltf::Mesh, Mat4)> = Vec::new();
    let scene = doc.default_scene().or_else(|| doc.scenes().next());
    let mut stack: Vec<(gltf::Node, Mat4)> = match &scene {
        Some(s) => s.nodes().map(|n| (n, Mat4::IDENTITY)).collect(),
        None => doc.nodes().map(|n| (n, Mat4::IDENTITY)).collect(),
    };
    let mut visited = 0usize;
    while let Some((node, parent)) = stack.pop() {
        visited += 1;
        if visited > doc.nodes().len() * 4 + 16 {
            return Err(MeshError::invalid(path, "node hierarchy has a cycle"));
        }
        let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if let Some(m) = node.mesh() {
            instances.push((m, world));
        }
        stack.extend(node.children().map(|c| (c, world)));
    }
    // Meshes referenced by no node still load, untransformed.
    for m in doc.meshes() {
        if !instances.iter().any(|(i, _)| i.index() == m.index()) {
            instances.push((m, Mat4::IDENTITY));
        }
    }
    if instances.is_empty() {
        return Err(MeshError::invalid(path, "file contains no mesh"));
    }

    let chosen = match select {
        Some(sel) => {
            let by_index = sel.parse::<usize>().ok();
            instances
                .iter()
                .find(|(m, _)| Some(m.index()) == by_index || m.name() == Some(sel))
                .cloned()
                .ok_or_else(|| {
                    let names: Vec<String> = doc
                        .meshes()
                        .map(|m| format!("{} ({})", m.index(), m.name().unwrap_or("unnamed")))
                        .collect();
                    MeshError::invalid(
                        path,
                        format!("no mesh {sel:?}; available: {}", names.join(", ")),
                    )
                })?
        }
        None => instances
            .iter()
            .max_by_key(|(m, _)| vertex_count(m))
            .cloned()
            .ok_or_else(|| MeshError::invalid(path, "file contains no mesh"))?,
    };
    read_mesh(&chosen.0, chosen.1, &buffers, path)
}

fn vertex_count(m: &gltf::Mesh) -> usize {
    m.primitives()
        .filter_map(|p| p.get(&gltf::Semantic::Positions).map(|a| a.count()))
        .sum()
}

fn read_mesh(
    m: &gltf::Mesh,
    world: Mat4,
    buffers: &[gltf::buffer::Data],
    path: &Path,
) -> Result<Mesh, MeshError> {
    let normal_mat = world.inverse().transpose();
    let mut mesh = Mesh::default();
    let mut normals = Some(Vec::new());
    let mut uvs = Some(Vec::new());
    for prim in m.primitives() {
        let mode = prim.mode();
        if !matches!(
            mode,
            Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
        ) {
            continue;
        }
        let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
        let Some(pos) = reader.read_positions() else {
            return Err(MeshError::invalid(path, "primitive has no POSITION data"));
        };
        let base = mesh.positions.len() as u32;
        let pos: Vec<Vec3> = pos.map(|p| world.transform_point3(Vec3::from(p))).collect();
        let n = pos.len() as u32;
        let idx: Vec<u32> = match reader.read_indices() {
            Some(i) => i.into_u32().collect(),
            None => (0..n).collect(),
        };
        if let Some(&bad) = idx.iter().find(|&&i| i >= n) {
            return Err(MeshError::invalid(
                path,
                format!("index {bad} out of range for {n} vertices"),
            ));
        }
        let tris: Vec<[u32; 3]> = match mode {
            Mode::Triangles => idx.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect(),
            Mode::TriangleStrip => (2..idx.len())
                .map(|k| {
                    if k % 2 == 0 {
                        [idx[k - 2], idx[k - 1], idx[k]]
                    } else {
                        [idx[k - 1], idx[k - 2], idx[k]]
                    }
                })
                .collect(),
            _ => (2..idx.len())
                .map(|k| [idx[0], idx[k - 1], idx[k]])
                .collect(),
        };
        mesh.triangles
            .extend(tris.into_iter().map(|t| t.map(|i| i + base)));
        match (&mut normals, reader.read_normals()) {
            (Some(acc), Some(nr)) => {
                let nr: Vec<Vec3> = nr
                    .map(|q| {
                        normal_mat
                            .transform_vector3(Vec3::from(q))
                            .normalize_or_zero()
                    })
                    .collect();
                if nr.len() == pos.len() {
                    acc.extend(nr)
                } else {
                    normals = None
                }
            }
            _ => normals = None,
        }
        match (&mut uvs, reader.read_tex_coords(0)) {
            (Some(acc), Some(t)) => {
                let t: Vec<Vec2> = t.into_f32().map(Vec2::from).collect();
                if t.len() == pos.len() {
                    acc.extend(t)
                } else {
                    uvs = None
                }
            }
            _ => uvs = None,
        }
        mesh.positions.extend(pos);
    }
    if mesh.positions.is_empty() {
        return Err(MeshError::invalid(
            path,
            format!(
                "mesh {:?} has no triangle primitives",
                m.name().unwrap_or("unnamed")
            ),
        ));
    }
    mesh.normals = normals;
    mesh.uvs = uvs;
    mesh.check().map_err(|e| MeshError::invalid(path, e))?;
    Ok(mesh)
}

/// Binary payload and accessors for one mesh, laid out for a single glTF buffer.
pub(crate) struct GltfPayload {
    pub bin: Vec<u8>,
    pub buffer_views: Vec<serde_json::Value>,
    pub accessors: Vec<serde_json::Value>,
    pub attributes: serde_json::Map<String, serde_json::Value>,
    pub indices: usize,
}

impl GltfPayload {
    /// Appends a float VEC3 accessor (with min/max, which the spec requires for POSITION).
    pub fn push_vec3(&mut self, data: &[Vec3], target: Option<u32>) -> usize {
        let (lo, hi) = crate::normalize::bounds(data);
        let raw: Vec<f32> = data.iter().flat_map(|v| v.to_array()).collect();
        let view = self.push_view(bytemuck::cast_slice(&raw), target);
        self.accessors.push(json!({
            "bufferView": view, "componentType": 5126, "count": data.len(), "type": "VEC3",
            "min": lo.to_array(), "max": hi.to_array(),
        }));
        self.accessors.len() - 1
    }

    fn push_view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let mut v = json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.bin.extend_from_slice(bytes);
        self.buffer_views.push(v);
        self.buffer_views.len() - 1
    }

    pub fn new(mesh: &Mesh) -> Self {
        let mut p = Self {
            bin: Vec::new(),
            buffer_views: Vec::new(),
            accessors: Vec::new(),
            attributes: serde_json::Map::new(),
            indices: 0,
        };
        const ARRAY: Option<u32> = Some(34962);
        let pos = p.push_vec3(&mesh.positions, ARRAY);
        p.attributes.insert("POSITION".into(), json!(pos));
        let normals = mesh
            .normals
            .clone()
            .unwrap_or_else(|| mesh.compute_normals());
        let nrm = p.push_vec3(&normals, ARRAY);
        p.attributes.insert("NORMAL".into(), json!(nrm));
        if let Some(uv) = &mesh.uvs {
            let raw: Vec<f32> = uv.iter().flat_map(|v| v.to_array()).collect();
            let view = p.push_view(bytemuck::cast_slice(&raw), ARRAY);
            p.accessors.push(json!({
                "bufferView": view, "componentType": 5126, "count": uv.len(), "type": "VEC2",
            }));
            p.attributes
                .insert("TEXCOORD_0".into(), json!(p.accessors.len() - 1));
        }
        let idx: Vec<u32> = mesh.triangles.iter().flatten().copied().collect();
        let view = p.push_view(bytemuck::cast_slice(&idx), Some(34963));
        p.accessors.push(json!({
            "bufferView": view, "componentType": 5125, "count": idx.len(), "type": "SCALAR",
        }));
        p.indices = p.accessors.len() - 1;
        p
    }

    /// Finishes the document: JSON root plus binary payload, as .glb or .gltf (data URI) bytes.
    pub fn finish(mut self, mut root: serde_json::Value, binary: bool) -> Vec<u8> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        root["asset"] =
            json!({"version": "2.0", "generator": concat!("npt ", env!("CARGO_PKG_VERSION"))});
        root["bufferViews"] = json!(self.buffer_views);
        root["accessors"] = json!(self.accessors);
        if binary {
            root["buffers"] = json!([{"byteLength": self.bin.len()}]);
            glb_bytes(&root.to_string(), &self.bin)
        } else {
            let uri = format!(
                "data:application/octet-stream;base64,{}",
                base64::engine::general_purpose::STANDARD.encode(&self.bin)
            );
            root["buffers"] = json!([{"byteLength": self.bin.len(), "uri": uri}]);
            serde_json::to_vec_pretty(&root).unwrap_or_default()
        }
    }
}

/// Packs a GLB container: 12-byte header, JSON chunk padded with spaces, BIN chunk padded with zeros.
fn glb_bytes(json: &str, bin: &[u8]) -> Vec<u8> {
    let mut j = json.as_bytes().to_vec();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let total = 12 + 8 + j.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(j.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&j);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(bin);
    out
}

pub(crate) fn to_gltf_bytes(mesh: &Mesh, binary: bool) -> Vec<u8> {
    let p = GltfPayload::new(mesh);
    let root = json!({
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": "npt_result"}],
        "meshes": [{"name": "npt_result", "primitives": [{
            "attributes": p.attributes.clone(), "indices": p.indices, "mode": 4,
        }]}],
    });
    p.finish(root, binary)
}

pub fn save_gltf(mesh: &Mesh, path: &Path) -> Result<(), MeshError> {
    let binary = extension(path) == "glb";
    super::write_atomic(path, &to_gltf_bytes(mesh, binary))
}

//! Writing glTF 2.0: a static mesh (one primitive per material group, materials and base colour
//! textures carried over), or a mesh with one morph target per frame and an animation that steps
//! through them. Output is meant to pass the Khronos glTF validator with no errors.

use crate::mesh::material::{Material, MaterialGroup};
use crate::mesh::{Mesh, MeshError};
use base64::Engine as _;
use glam::Vec3;
use serde_json::{json, Value};
use std::path::Path;

const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;

/// Accumulates one binary buffer with its views and accessors; [`GltfBuilder::finish`] adds them to
/// a document root that the caller fills with nodes, meshes, skins and animations.
#[derive(Default)]
pub struct GltfBuilder {
    bin: Vec<u8>,
    buffer_views: Vec<Value>,
    accessors: Vec<Value>,
}

impl GltfBuilder {
    pub fn new() -> Self {
        Self::default()
    }

    /// A buffer view of raw bytes, 4-byte aligned; `target` is ARRAY_BUFFER / ELEMENT_ARRAY_BUFFER.
    pub fn push_view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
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

    /// A float accessor of `kind` ("SCALAR", "VEC2", "VEC3", "VEC4", "MAT4"); `bounds` adds the
    /// min/max the spec requires for POSITION and animation inputs.
    pub fn push_f32(
        &mut self,
        data: &[f32],
        kind: &str,
        target: Option<u32>,
        bounds: bool,
    ) -> usize {
        let width = components(kind);
        let view = self.push_view(bytemuck::cast_slice(data), target);
        let count = data.len() / width.max(1);
        let mut a =
            json!({"bufferView": view, "componentType": FLOAT, "count": count, "type": kind});
        if bounds && count > 0 {
            let mut lo = vec![f32::INFINITY; width];
            let mut hi = vec![f32::NEG_INFINITY; width];
            for row in data.chunks_exact(width) {
                for (k, &x) in row.iter().enumerate() {
                    lo[k] = lo[k].min(x);
                    hi[k] = hi[k].max(x);
                }
            }
            a["min"] = json!(lo);
            a["max"] = json!(hi);
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    pub fn push_vec3(&mut self, data: &[Vec3], bounds: bool) -> usize {
        let raw: Vec<f32> = data.iter().flat_map(|v| v.to_array()).collect();
        self.push_f32(&raw, "VEC3", Some(ARRAY_BUFFER), bounds)
    }

    /// An integer accessor (`component_type` 5121 u8, 5123 u16, 5125 u32) of `kind`.
    pub fn push_ints(
        &mut self,
        bytes: &[u8],
        component_type: u32,
        kind: &str,
        count: usize,
        target: Option<u32>,
    ) -> usize {
        let view = self.push_view(bytes, target);
        self.accessors.push(json!({
            "bufferView": view, "componentType": component_type, "count": count, "type": kind,
        }));
        self.accessors.len() - 1
    }

    pub fn push_indices(&mut self, triangles: &[[u32; 3]]) -> usize {
        let idx: Vec<u32> = triangles.iter().flatten().copied().collect();
        self.push_ints(
            bytemuck::cast_slice(&idx),
            UNSIGNED_INT,
            "SCALAR",
            idx.len(),
            Some(ELEMENT_ARRAY_BUFFER),
        )
    }

    /// Finishes the document: JSON root plus binary payload, as .glb or .gltf (data URI) bytes.
    pub fn finish(mut self, mut root: Value, binary: bool) -> Vec<u8> {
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

fn components(kind: &str) -> usize {
    match kind {
        "SCALAR" => 1,
        "VEC2" => 2,
        "VEC3" => 3,
        "VEC4" => 4,
        "MAT4" => 16,
        _ => 1,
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

/// Vertex attributes, material groups and materials of `mesh`; returns the primitives' JSON and
/// the document's materials/textures/images/samplers.
fn mesh_primitives(
    b: &mut GltfBuilder,
    mesh: &Mesh,
    targets: Option<&[Value]>,
) -> (Vec<Value>, Value) {
    let mut attributes = serde_json::Map::new();
    attributes.insert("POSITION".into(), json!(b.push_vec3(&mesh.positions, true)));
    let normals = mesh
        .normals
        .clone()
        .unwrap_or_else(|| mesh.compute_normals());
    attributes.insert("NORMAL".into(), json!(b.push_vec3(&normals, false)));
    if let Some(uv) = &mesh.uvs {
        let raw: Vec<f32> = uv.iter().flat_map(|v| v.to_array()).collect();
        attributes.insert(
            "TEXCOORD_0".into(),
            json!(b.push_f32(&raw, "VEC2", Some(ARRAY_BUFFER), false)),
        );
    }
    let groups = mesh.surface.groups_for(mesh.triangles.len());
    let mut doc = json!({"materials": [], "textures": [], "images": [], "samplers": []});
    let mut written: Vec<Option<usize>> = vec![None; mesh.surface.materials.len()];
    let mut prims = Vec::new();
    for MaterialGroup {
        first_triangle,
        triangle_count,
        material,
    } in groups
    {
        let (s, e) = (
            first_triangle as usize,
            (first_triangle + triangle_count) as usize,
        );
        let indices = b.push_indices(&mesh.triangles[s..e]);
        let mut p = json!({"attributes": attributes.clone(), "indices": indices, "mode": 4});
        if let Some(m) = material {
            let id = match written[m] {
                Some(id) => id,
                None => {
                    let id = push_material(b, &mut doc, &mesh.surface.materials[m]);
                    written[m] = Some(id);
                    id
                }
            };
            p["material"] = json!(id);
        }
        if let Some(t) = targets {
            p["targets"] = json!(t);
        }
        prims.push(p);
    }
    (prims, doc)
}

fn push_material(b: &mut GltfBuilder, doc: &mut Value, m: &Material) -> usize {
    let mut pbr = json!({
        "baseColorFactor": m.base_color_factor,
        "metallicFactor": m.metallic_factor,
        "roughnessFactor": m.roughness_factor,
    });
    if let Some(img) = &m.base_color_texture {
        let view = b.push_view(&img.bytes, None);
        let images = doc["images"].as_array_mut().map(|a| {
            a.push(json!({"bufferView": view, "mimeType": img.mime_type}));
            a.len() - 1
        });
        let textures = doc["textures"].as_array_mut().map(|a| {
            a.push(json!({"source": images.unwrap_or(0)}));
            a.len() - 1
        });
        pbr["baseColorTexture"] = json!({"index": textures.unwrap_or(0)});
    }
    let mut out = json!({"pbrMetallicRoughness": pbr, "doubleSided": m.double_sided, "alphaMode": m.alpha_mode});
    if let Some(name) = &m.name {
        out["name"] = json!(name);
    }
    if m.alpha_mode == "MASK" {
        out["alphaCutoff"] = json!(m.alpha_cutoff.unwrap_or(0.5));
    }
    let list = doc["materials"].as_array_mut();
    match list {
        Some(a) => {
            a.push(out);
            a.len() - 1
        }
        None => 0,
    }
}

/// Puts the material lists into the root, leaving out empty ones (the validator rejects `[]`).
fn merge_surface(root: &mut Value, doc: Value) {
    for key in ["materials", "textures", "images", "samplers"] {
        if let Some(a) = doc[key].as_array().filter(|a| !a.is_empty()) {
            root[key] = json!(a);
        }
    }
}

pub fn to_gltf_bytes(mesh: &Mesh, binary: bool) -> Vec<u8> {
    let mut b = GltfBuilder::new();
    let (prims, doc) = mesh_primitives(&mut b, mesh, None);
    let mut root = json!({
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": "npt_result"}],
        "meshes": [{"name": "npt_result", "primitives": prims}],
    });
    merge_surface(&mut root, doc);
    b.finish(root, binary)
}

pub fn save_gltf(mesh: &Mesh, path: &Path) -> Result<(), MeshError> {
    let binary = crate::mesh::extension_of(path) == "glb";
    crate::mesh::write_atomic(path, &to_gltf_bytes(mesh, binary))
}

/// `base` with one morph target per frame (positions, and normals recomputed per frame) and an
/// animation named `name` whose STEP sampler sets weight 1 on frame k at `times[k]` and 0 on the
/// others: the file plays the sequence in Blender, three.js and other glTF viewers.
pub fn sequence_to_gltf_bytes(
    base: &Mesh,
    frames: &[Vec<Vec3>],
    times: &[f32],
    name: &str,
    binary: bool,
) -> Result<Vec<u8>, String> {
    if frames.is_empty() || frames.len() != times.len() {
        return Err(format!(
            "{} frames with {} times",
            frames.len(),
            times.len()
        ));
    }
    if let Some((k, f)) = frames
        .iter()
        .enumerate()
        .find(|(_, f)| f.len() != base.positions.len())
    {
        return Err(format!(
            "frame {k} has {} vertices, the mesh {}",
            f.len(),
            base.positions.len()
        ));
    }
    if times.windows(2).any(|w| w[1] <= w[0]) {
        return Err("frame times must increase".into());
    }
    let mut b = GltfBuilder::new();
    let base_normals = base
        .normals
        .clone()
        .unwrap_or_else(|| base.compute_normals());
    let mut targets = Vec::with_capacity(frames.len());
    for f in frames {
        let dp: Vec<Vec3> = f
            .iter()
            .zip(&base.positions)
            .map(|(p, q)| *p - *q)
            .collect();
        let posed = base.with_positions(f.clone());
        let dn: Vec<Vec3> = posed
            .compute_normals()
            .iter()
            .zip(&base_normals)
            .map(|(n, m)| *n - *m)
            .collect();
        targets
            .push(json!({"POSITION": b.push_vec3(&dp, true), "NORMAL": b.push_vec3(&dn, false)}));
    }
    let n = frames.len();
    let mut weights = vec![0.0f32; n * n];
    for k in 0..n {
        weights[k * n + k] = 1.0;
    }
    let input = b.push_f32(times, "SCALAR", None, true);
    let output = b.push_f32(&weights, "SCALAR", None, false);
    let (prims, doc) = mesh_primitives(&mut b, base, Some(&targets));
    let target_names: Vec<String> = (0..n).map(|k| format!("frame_{k:05}")).collect();
    let mut root = json!({
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": "npt_result"}],
        "meshes": [{
            "name": "npt_result", "primitives": prims, "weights": vec![0.0f32; n],
            "extras": {"targetNames": target_names},
        }],
        "animations": [{
            "name": name,
            "samplers": [{"input": input, "output": output, "interpolation": "STEP"}],
            "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}],
        }],
    });
    merge_surface(&mut root, doc);
    Ok(b.finish(root, binary))
}

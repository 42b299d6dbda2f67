//! Writing glTF 2.0: a static mesh (one primitive per material group, materials and base colour
//! textures carried over), or a mesh with one morph target per frame and an animation that steps
//! through them. Output is meant to pass the Khronos glTF validator with no errors.
//!
//! With [`Compression::Quantize`] vertex data uses `KHR_mesh_quantization` (declared as required):
//! positions and position morph targets as normalized int16 (int8 for an in-between frame's
//! residual), dequantized by the node's translation and uniform scale, and normals and normal
//! morph targets as normalized int8; how an animation's frames become targets is `morph.rs`'s.

use crate::material::{Material, MaterialGroup};
use crate::Mesh;
use base64::Engine as _;
use glam::Vec3;
use serde_json::{json, Value};

pub(super) const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
pub(super) const FLOAT: u32 = 5126;
pub(super) const UNSIGNED_INT: u32 = 5125;
pub(super) const UNSIGNED_SHORT: u32 = 5123;
pub(super) const UNSIGNED_BYTE: u32 = 5121;
const BYTE: u32 = 5120;
pub(super) const SHORT: u32 = 5122;
pub(super) const QUANTIZATION: &str = "KHR_mesh_quantization";

/// How glTF output stores vertex positions and normals.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Compression {
    /// float32: exact, 24 bytes per vertex (and per animation frame).
    #[default]
    None,
    /// `KHR_mesh_quantization`: 12 bytes per vertex and frame (int16 positions padded to 8 bytes,
    /// int8 normals padded to 4, as glTF aligns vertex attributes to 4 bytes), 4 for an odd frame of
    /// smooth motion (`morph.rs`); positions to within 1/65,534 of the result's extent plus
    /// displacement (about 15 micrometres for a body).
    Quantize,
}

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

    /// Indices as u16 (every index below 65,535).
    pub(super) fn push_indices_u16(&mut self, triangles: &[[u32; 3]]) -> usize {
        let idx: Vec<u16> = triangles.iter().flatten().map(|&i| i as u16).collect();
        self.push_ints(
            bytemuck::cast_slice(&idx),
            UNSIGNED_SHORT,
            "SCALAR",
            idx.len(),
            Some(ELEMENT_ARRAY_BUFFER),
        )
    }

    /// An accessor the caller describes whole (its `bufferView` already pushed).
    pub(super) fn push_accessor(&mut self, accessor: Value) -> usize {
        self.accessors.push(accessor);
        self.accessors.len() - 1
    }

    /// A normalized int16 VEC3 accessor (stride 8) of already quantized values; `bounds` adds the
    /// raw min/max that POSITION accessors need.
    pub(super) fn push_snorm16(&mut self, data: &[[i16; 3]], bounds: bool) -> usize {
        let mut bytes = Vec::with_capacity(data.len() * 8);
        for q in data {
            for c in q {
                bytes.extend_from_slice(&c.to_le_bytes());
            }
            bytes.extend_from_slice(&[0, 0]);
        }
        self.push_snorm(
            &bytes,
            SHORT,
            8,
            data.len(),
            bounds.then(|| int_bounds(data)),
        )
    }

    /// A normalized int8 VEC3 accessor (stride 4); `bounds` as for [`Self::push_snorm16`].
    pub(super) fn push_snorm8(&mut self, data: &[[i8; 3]], bounds: bool) -> usize {
        let mut bytes = Vec::with_capacity(data.len() * 4);
        for q in data {
            bytes.extend(q.iter().map(|c| c.to_le_bytes()[0]));
            bytes.push(0);
        }
        let bounds = bounds.then(|| {
            let wide: Vec<[i16; 3]> = data.iter().map(|q| q.map(i16::from)).collect();
            int_bounds(&wide)
        });
        self.push_snorm(&bytes, BYTE, 4, data.len(), bounds)
    }

    fn push_snorm(
        &mut self,
        bytes: &[u8],
        component_type: u32,
        stride: usize,
        count: usize,
        bounds: Option<([i32; 3], [i32; 3])>,
    ) -> usize {
        let view = self.push_view(bytes, Some(ARRAY_BUFFER));
        self.buffer_views[view]["byteStride"] = json!(stride);
        let mut a = json!({
            "bufferView": view, "componentType": component_type, "normalized": true,
            "count": count, "type": "VEC3",
        });
        if let Some((lo, hi)) = bounds.filter(|_| count > 0) {
            a["min"] = json!(lo);
            a["max"] = json!(hi);
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    /// A normalized int8 VEC3 accessor of `count` zeros except at `entries` (a sparse accessor
    /// without a buffer view: only the entries take bytes).
    pub(super) fn push_sparse_snorm8(&mut self, count: usize, entries: &[(u32, [i8; 3])]) -> usize {
        let indices: Vec<u8> = entries.iter().flat_map(|(v, _)| v.to_le_bytes()).collect();
        let values: Vec<u8> = entries
            .iter()
            .flat_map(|(_, q)| q.map(|c| c.to_le_bytes()[0]))
            .collect();
        let iv = self.push_view(&indices, None);
        let vv = self.push_view(&values, None);
        self.accessors.push(json!({
            "componentType": BYTE, "normalized": true, "count": count, "type": "VEC3",
            "sparse": {
                "count": entries.len(),
                "indices": {"bufferView": iv, "componentType": UNSIGNED_INT},
                "values": {"bufferView": vv},
            },
        }));
        self.accessors.len() - 1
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

/// Component-wise min and max of quantized values (glTF bounds are the stored integers).
fn int_bounds(data: &[[i16; 3]]) -> ([i32; 3], [i32; 3]) {
    let mut lo = [i32::MAX; 3];
    let mut hi = [i32::MIN; 3];
    for q in data {
        for k in 0..3 {
            lo[k] = lo[k].min(i32::from(q[k]));
            hi[k] = hi[k].max(i32::from(q[k]));
        }
    }
    (lo, hi)
}

/// Maps positions into normalized int16: `p = offset + scale * q / 32767`, the node's transform.
pub(super) struct Quantizer {
    offset: Vec3,
    pub scale: f32,
}

impl Quantizer {
    /// Fits the base positions about their bounding-box centre, and every displacement, in one
    /// scale (morph targets are added before the node transform, so they share it).
    pub(super) fn fit(base: &[Vec3], displacements: &[Vec<Vec3>]) -> Self {
        let (lo, hi) = base.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let offset = if base.is_empty() {
            Vec3::ZERO
        } else {
            (lo + hi) * 0.5
        };
        let reach = |ps: &[Vec3], o: Vec3| {
            ps.iter()
                .map(|p| (*p - o).abs().max_element())
                .fold(0.0f32, f32::max)
        };
        let scale = displacements
            .iter()
            .map(|d| reach(d, Vec3::ZERO))
            .fold(reach(base, offset), f32::max);
        // A single point (or an empty mesh) still needs an invertible node scale.
        let scale = if scale > 0.0 && scale.is_finite() {
            scale
        } else {
            1.0
        };
        Self { offset, scale }
    }

    fn snorm16(v: Vec3) -> [i16; 3] {
        v.to_array()
            .map(|c| (c * 32767.0).round().clamp(-32767.0, 32767.0) as i16)
    }

    pub(super) fn position(&self, p: Vec3) -> [i16; 3] {
        Self::snorm16((p - self.offset) / self.scale)
    }

    pub fn displacement(&self, d: Vec3) -> [i16; 3] {
        Self::snorm16(d / self.scale)
    }

    /// What a reader makes of a quantized position (the node transform applied).
    pub(super) fn position_of(&self, q: [i16; 3]) -> Vec3 {
        self.offset + self.displacement_of(q)
    }

    /// What a reader makes of a quantized displacement.
    pub fn displacement_of(&self, q: [i16; 3]) -> Vec3 {
        Vec3::from(q.map(|c| (f32::from(c) / 32767.0).max(-1.0))) * self.scale
    }
}

pub(super) fn snorm8(v: Vec3) -> [i8; 3] {
    v.to_array()
        .map(|c| (c * 127.0).round().clamp(-127.0, 127.0) as i8)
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

/// Vertex attributes, material groups and materials of `mesh`, quantized by `quant` if given;
/// returns the primitives' JSON and the document's materials/textures/images/samplers.
pub(super) fn mesh_primitives(
    b: &mut GltfBuilder,
    mesh: &Mesh,
    targets: Option<&[Value]>,
    quant: Option<&Quantizer>,
) -> (Vec<Value>, Value) {
    let mut attributes = serde_json::Map::new();
    let normals = mesh
        .normals
        .clone()
        .unwrap_or_else(|| mesh.compute_normals());
    let (position, normal) = match quant {
        Some(q) => {
            let p: Vec<[i16; 3]> = mesh.positions.iter().map(|p| q.position(*p)).collect();
            let n: Vec<[i8; 3]> = normals
                .iter()
                .map(|n| snorm8(n.normalize_or_zero()))
                .collect();
            (b.push_snorm16(&p, true), b.push_snorm8(&n, false))
        }
        None => (
            b.push_vec3(&mesh.positions, true),
            b.push_vec3(&normals, false),
        ),
    };
    attributes.insert("POSITION".into(), json!(position));
    attributes.insert("NORMAL".into(), json!(normal));
    if let Some(uv) = push_uvs(b, mesh) {
        attributes.insert("TEXCOORD_0".into(), json!(uv));
    }
    primitives_with(b, mesh, attributes, targets, false)
}

/// The mesh's UVs as a float VEC2 accessor, if it has UVs.
pub(super) fn push_uvs(b: &mut GltfBuilder, mesh: &Mesh) -> Option<usize> {
    let raw: Vec<f32> = mesh
        .uvs
        .as_ref()?
        .iter()
        .flat_map(|v| v.to_array())
        .collect();
    Some(b.push_f32(&raw, "VEC2", Some(ARRAY_BUFFER), false))
}

/// One primitive per material group of `mesh`, all sharing `attributes`, with the materials and
/// their textures; `short_indices` stores indices as u16 (the mesh must have fewer than 65,535
/// vertices: glTF reserves the largest value).
pub(super) fn primitives_with(
    b: &mut GltfBuilder,
    mesh: &Mesh,
    attributes: serde_json::Map<String, Value>,
    targets: Option<&[Value]>,
    short_indices: bool,
) -> (Vec<Value>, Value) {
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
        let indices = if short_indices {
            b.push_indices_u16(&mesh.triangles[s..e])
        } else {
            b.push_indices(&mesh.triangles[s..e])
        };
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
pub(super) fn merge_surface(root: &mut Value, doc: Value) {
    for key in ["materials", "textures", "images", "samplers"] {
        if let Some(a) = doc[key].as_array().filter(|a| !a.is_empty()) {
            root[key] = json!(a);
        }
    }
}

/// The one node that holds the result; with quantized positions its translation and scale are
/// the dequantization, and the file declares the extension it needs.
pub(super) fn result_node(root: &mut Value, quant: Option<&Quantizer>) {
    let mut node = json!({"mesh": 0, "name": "npt_result"});
    if let Some(q) = quant {
        node["translation"] = json!(q.offset.to_array());
        node["scale"] = json!([q.scale, q.scale, q.scale]);
        root["extensionsUsed"] = json!([QUANTIZATION]);
        root["extensionsRequired"] = json!([QUANTIZATION]);
    }
    root["nodes"] = json!([node]);
}

pub fn to_gltf_bytes(mesh: &Mesh, binary: bool, compress: Compression) -> Vec<u8> {
    let mut b = GltfBuilder::new();
    let quant = (compress == Compression::Quantize).then(|| Quantizer::fit(&mesh.positions, &[]));
    let (prims, doc) = mesh_primitives(&mut b, mesh, None, quant.as_ref());
    let mut root = json!({
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "meshes": [{"name": "npt_result", "primitives": prims}],
    });
    result_node(&mut root, quant.as_ref());
    merge_surface(&mut root, doc);
    b.finish(root, binary)
}

//! Reading one mesh instance: primitives merged and triangulated, skin and morph data kept so the
//! mesh can be posed by an animation, materials carried over.

use super::accessors::read_vec3;
use super::scene::SceneGraph;
use super::{images, Source};
use crate::material::{Material, Surface};
use crate::{Mesh, MeshError};
use glam::{Mat4, Vec2, Vec3};
use gltf::mesh::Mode;
use std::path::Path;

/// Loads one mesh from a glTF or GLB file, all its triangle primitives merged, in scene coordinates:
/// the node's world transform applied, or for a skinned mesh the skin in the scene's rest transforms
/// (what a viewer shows with no animation playing). `select` names a mesh by name or index; without
/// it the mesh instance with the most vertices is taken (the body, not its eyes or accessories).
pub fn load_gltf(path: &Path, select: Option<&str>) -> Result<Mesh, MeshError> {
    let src = Source::read(path)?;
    static_mesh(&src, select)
}

/// [`load_gltf`] on bytes already read; external buffers are resolved next to `path`.
pub fn parse_gltf(bytes: &[u8], path: &Path, select: Option<&str>) -> Result<Mesh, MeshError> {
    let src = Source::parse(bytes, path)?;
    static_mesh(&src, select)
}

pub(crate) fn static_mesh(src: &Source, select: Option<&str>) -> Result<Mesh, MeshError> {
    let graph = SceneGraph::new(src)?;
    let inst = Instance::select(src, &graph, select)?;
    let raw = RawMesh::read(src, inst.mesh)?;
    let world = graph.world(&graph.rest);
    let mesh = raw.pose(src, &inst, &world, raw.default_weights.as_deref())?;
    mesh.check().map_err(|e| src.invalid(e))?;
    Ok(mesh)
}

/// A mesh as placed in the scene: by a node (with its skin), or unplaced.
#[derive(Clone, Copy)]
pub(crate) struct Instance {
    pub mesh: usize,
    pub node: Option<usize>,
    pub skin: Option<usize>,
}

impl Instance {
    pub fn select(
        src: &Source,
        graph: &SceneGraph,
        select: Option<&str>,
    ) -> Result<Self, MeshError> {
        let doc = &src.doc;
        let nodes: Vec<gltf::Node> = doc.nodes().collect();
        let mut all: Vec<Instance> = graph
            .order
            .iter()
            .filter_map(|&i| nodes.get(i).cloned())
            .filter_map(|n| {
                n.mesh().map(|m| Instance {
                    mesh: m.index(),
                    node: Some(n.index()),
                    skin: n.skin().map(|s| s.index()),
                })
            })
            .collect();
        // Meshes referenced by no node in the scene still load, untransformed.
        let placed: std::collections::HashSet<usize> = all.iter().map(|i| i.mesh).collect();
        for m in doc.meshes() {
            if !placed.contains(&m.index()) {
                all.push(Instance {
                    mesh: m.index(),
                    node: None,
                    skin: None,
                });
            }
        }
        let meshes: Vec<gltf::Mesh> = doc.meshes().collect();
        let mesh_of = |i: &Instance| meshes.get(i.mesh).cloned();
        let chosen = match select {
            Some(sel) => {
                let by_index = sel.parse::<usize>().ok();
                all.iter().copied().find(|i| {
                    mesh_of(i).is_some_and(|m| Some(m.index()) == by_index || m.name() == Some(sel))
                })
            }
            None => all
                .iter()
                .copied()
                .max_by_key(|i| mesh_of(i).map_or(0, |m| vertex_count(&m))),
        };
        chosen.ok_or_else(|| {
            if doc.meshes().len() == 0 {
                return src.invalid("file contains no mesh");
            }
            let names: Vec<String> = doc
                .meshes()
                .map(|m| format!("{} ({})", m.index(), m.name().unwrap_or("unnamed")))
                .collect();
            src.invalid(format!(
                "no mesh {:?}; available: {}",
                select.unwrap_or(""),
                names.join(", ")
            ))
        })
    }
}

fn vertex_count(m: &gltf::Mesh) -> usize {
    m.primitives()
        .filter_map(|p| p.get(&gltf::Semantic::Positions).map(|a| a.count()))
        .sum()
}

/// One mesh's vertex data in its own (bind) space, every triangle primitive appended.
pub(crate) struct RawMesh {
    pub name: Option<String>,
    pub positions: Vec<Vec3>,
    pub normals: Option<Vec<Vec3>>,
    pub uvs: Option<Vec<Vec2>>,
    pub triangles: Vec<[u32; 3]>,
    pub surface: Surface,
    /// Per vertex: up to `influences` (joint, weight) pairs, flattened; empty when unskinned.
    pub joints: Vec<u16>,
    pub weights: Vec<f32>,
    pub influences: usize,
    /// Morph target position offsets, one array per target.
    pub targets: Vec<Vec<Vec3>>,
    pub default_weights: Option<Vec<f32>>,
}

impl RawMesh {
    pub fn read(src: &Source, index: usize) -> Result<Self, MeshError> {
        let m = src
            .doc
            .meshes()
            .nth(index)
            .ok_or_else(|| src.invalid(format!("no mesh {index}")))?;
        let name = m.name().map(str::to_owned);
        let tri_prims: Vec<gltf::Primitive> = m
            .primitives()
            .filter(|p| {
                matches!(
                    p.mode(),
                    Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
                )
            })
            .collect();
        let target_count = tri_prims.first().map_or(0, |p| p.morph_targets().len());
        let influences = 4 * tri_prims
            .iter()
            .map(|p| {
                (0..8u32)
                    .take_while(|&s| p.get(&gltf::Semantic::Joints(s)).is_some())
                    .count()
            })
            .max()
            .unwrap_or(0);
        let mut raw = RawMesh {
            name,
            positions: Vec::new(),
            normals: Some(Vec::new()),
            uvs: Some(Vec::new()),
            triangles: Vec::new(),
            surface: Surface::default(),
            joints: Vec::new(),
            weights: Vec::new(),
            influences,
            targets: vec![Vec::new(); target_count],
            default_weights: m.weights().map(<[f32]>::to_vec),
        };
        let mut material_of: Vec<(Option<usize>, usize)> = Vec::new();
        let mut shared: Vec<(usize, u32, usize)> = Vec::new();
        for prim in &tri_prims {
            super::accessors::check_primitive(src, prim)?;
            raw.append(src, prim, &mut material_of, &mut shared)?;
        }
        if raw.surface.materials.is_empty() {
            raw.surface.groups.clear();
        }
        if raw.positions.is_empty() {
            return Err(src.invalid(format!(
                "mesh {:?} has no triangle primitives",
                raw.name.as_deref().unwrap_or("unnamed")
            )));
        }
        Ok(raw)
    }

    fn append(
        &mut self,
        src: &Source,
        prim: &gltf::Primitive,
        material_of: &mut Vec<(Option<usize>, usize)>,
        shared: &mut Vec<(usize, u32, usize)>,
    ) -> Result<(), MeshError> {
        // Primitives that share their POSITION accessor (one per material over one vertex array,
        // as npt and many exporters write) share vertices: append only their triangles.
        let positions = prim
            .get(&gltf::Semantic::Positions)
            .ok_or_else(|| src.invalid("primitive has no POSITION data"))?;
        let reuse = shared
            .iter()
            .find(|(a, _, _)| *a == positions.index())
            .copied();
        let pos: Vec<Vec3> = match reuse {
            Some(_) => Vec::new(),
            None => read_vec3(src, &positions)?,
        };
        let (base, n) = match reuse {
            Some((_, base, n)) => (base, n),
            None => {
                let base = self.positions.len() as u32;
                shared.push((positions.index(), base, pos.len()));
                (base, pos.len())
            }
        };
        let tris = triangles(src, prim, n)?;
        let material = self.material_of(src, prim, material_of);
        let first = self.triangles.len() as u32;
        self.surface.push_group(first, tris.len() as u32, material);
        self.triangles
            .extend(tris.into_iter().map(|t| t.map(|i| i + base)));
        if reuse.is_none() {
            self.append_vertex_attributes(src, prim, n)?;
            self.positions.extend(pos);
        }
        Ok(())
    }

    /// The mesh's material index for the primitive's material: one entry per source material, in
    /// first-use order; none for the default material.
    fn material_of(
        &mut self,
        src: &Source,
        prim: &gltf::Primitive,
        material_of: &mut Vec<(Option<usize>, usize)>,
    ) -> Option<usize> {
        let key = prim.material().index()?;
        if let Some(&(_, m)) = material_of.iter().find(|(k, _)| *k == Some(key)) {
            return Some(m);
        }
        self.surface
            .materials
            .push(convert_material(src, &prim.material()));
        let m = self.surface.materials.len() - 1;
        material_of.push((Some(key), m));
        Some(m)
    }

    /// Normals, UVs, skin influences and morph target offsets of `n` new vertices.
    fn append_vertex_attributes(
        &mut self,
        src: &Source,
        prim: &gltf::Primitive,
        n: usize,
    ) -> Result<(), MeshError> {
        let reader = prim.reader(|b| src.buffer(b));
        let normals = match prim.get(&gltf::Semantic::Normals) {
            Some(a) => Some(read_vec3(src, &a)?),
            None => None,
        };
        push_optional(&mut self.normals, normals, n);
        let uvs = reader
            .read_tex_coords(0)
            .map(|t| t.into_f32().map(Vec2::from).collect::<Vec<_>>());
        push_optional(&mut self.uvs, uvs, n);

        if self.influences > 0 {
            let before = self.joints.len();
            self.joints.resize(before + n * self.influences, 0);
            self.weights.resize(before + n * self.influences, 0.0);
            for set in 0..(self.influences / 4) as u32 {
                let (Some(j), Some(w)) = (reader.read_joints(set), reader.read_weights(set)) else {
                    continue;
                };
                for (v, (j, w)) in j.into_u16().zip(w.into_f32()).enumerate().take(n) {
                    let at = before + v * self.influences + set as usize * 4;
                    self.joints[at..at + 4].copy_from_slice(&j);
                    self.weights[at..at + 4].copy_from_slice(&w);
                }
            }
        }
        let mut targets = prim.morph_targets();
        for t in self.targets.iter_mut() {
            let offsets: Vec<Vec3> = match targets.next().and_then(|m| m.positions()) {
                Some(a) => read_vec3(src, &a)?,
                None => Vec::new(),
            };
            if offsets.len() == n {
                t.extend(offsets);
            } else {
                t.extend(std::iter::repeat_n(Vec3::ZERO, n));
            }
        }
        Ok(())
    }

    /// The mesh posed by `world` (node world matrices) and morph `weights`, in scene coordinates.
    pub fn pose(
        &self,
        src: &Source,
        inst: &Instance,
        world: &[Mat4],
        weights: Option<&[f32]>,
    ) -> Result<Mesh, MeshError> {
        let mut local = self.positions.clone();
        if let Some(w) = weights {
            for (t, &wt) in self.targets.iter().zip(w) {
                if wt != 0.0 {
                    for (p, d) in local.iter_mut().zip(t) {
                        *p += *d * wt;
                    }
                }
            }
        }
        let node_world = inst
            .node
            .and_then(|n| world.get(n).copied())
            .unwrap_or(Mat4::IDENTITY);
        let (positions, normal_mats): (Vec<Vec3>, Option<Vec<Mat4>>) =
            match self.joint_matrices(src, inst, world)? {
                Some(joints) => {
                    let mut out = Vec::with_capacity(local.len());
                    let mut mats = Vec::with_capacity(local.len());
                    for (v, p) in local.iter().enumerate() {
                        let mut m = Mat4::ZERO;
                        let mut total = 0.0;
                        for k in 0..self.influences {
                            let w = self.weights[v * self.influences + k];
                            if w != 0.0 {
                                let j = self.joints[v * self.influences + k] as usize;
                                let jm = joints.get(j).ok_or_else(|| {
                                    src.invalid(format!(
                                        "vertex {v} uses joint {j}, the skin has {}",
                                        joints.len()
                                    ))
                                })?;
                                m += *jm * w;
                                total += w;
                            }
                        }
                        // Vertices with no weight follow the node, as most viewers draw them.
                        let m = if total > 0.0 {
                            m * (1.0 / total)
                        } else {
                            node_world
                        };
                        out.push(m.transform_point3(*p));
                        mats.push(m);
                    }
                    (out, Some(mats))
                }
                None => (
                    local
                        .iter()
                        .map(|p| node_world.transform_point3(*p))
                        .collect(),
                    None,
                ),
            };
        // One normal matrix for the whole node; skinned vertices each need their own.
        let node_normal = node_world.inverse().transpose();
        let normals = self.normals.as_ref().map(|nr| {
            nr.iter()
                .enumerate()
                .map(|(v, n)| {
                    let m = normal_mats
                        .as_ref()
                        .map_or(node_normal, |ms| ms[v].inverse().transpose());
                    m.transform_vector3(*n).normalize_or_zero()
                })
                .collect()
        });
        Ok(Mesh {
            positions,
            triangles: self.triangles.clone(),
            normals,
            uvs: self.uvs.clone(),
            surface: self.surface.clone(),
        })
    }

    /// Joint matrices world(joint) * inverseBind(joint) of the instance's skin, if it has one.
    fn joint_matrices(
        &self,
        src: &Source,
        inst: &Instance,
        world: &[Mat4],
    ) -> Result<Option<Vec<Mat4>>, MeshError> {
        let Some(skin) = inst.skin.and_then(|s| src.doc.skins().nth(s)) else {
            return Ok(None);
        };
        if self.influences == 0 {
            return Ok(None);
        }
        super::accessors::check_skin(src, &skin)?;
        let ibm: Vec<Mat4> = match skin.reader(|b| src.buffer(b)).read_inverse_bind_matrices() {
            Some(it) => it.map(|m| Mat4::from_cols_array_2d(&m)).collect(),
            None => vec![Mat4::IDENTITY; skin.joints().len()],
        };
        if ibm.len() < skin.joints().len() {
            return Err(src.invalid(format!(
                "skin {} has {} inverse bind matrices for {} joints",
                skin.index(),
                ibm.len(),
                skin.joints().len()
            )));
        }
        Ok(Some(
            skin.joints()
                .zip(ibm)
                .map(|(j, b)| world.get(j.index()).copied().unwrap_or(Mat4::IDENTITY) * b)
                .collect(),
        ))
    }
}

/// The primitive's triangles over its `n` vertices (indices checked; strips and fans unrolled).
fn triangles(src: &Source, prim: &gltf::Primitive, n: usize) -> Result<Vec<[u32; 3]>, MeshError> {
    let reader = prim.reader(|b| src.buffer(b));
    let idx: Vec<u32> = match reader.read_indices() {
        Some(i) => i.into_u32().collect(),
        None => (0..n as u32).collect(),
    };
    if let Some(&bad) = idx.iter().find(|&&i| i as usize >= n) {
        return Err(src.invalid(format!("index {bad} out of range for {n} vertices")));
    }
    Ok(match prim.mode() {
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
    })
}

fn push_optional<T>(acc: &mut Option<Vec<T>>, data: Option<Vec<T>>, n: usize) {
    match (acc.as_mut(), data) {
        (Some(a), Some(d)) if d.len() == n => a.extend(d),
        _ => *acc = None,
    }
}

fn convert_material(src: &Source, m: &gltf::Material) -> Material {
    let pbr = m.pbr_metallic_roughness();
    let base_color_texture = pbr
        .base_color_texture()
        .and_then(|info| images::encoded(src, &info.texture().source()));
    Material {
        name: m.name().map(str::to_owned),
        base_color_factor: pbr.base_color_factor(),
        metallic_factor: pbr.metallic_factor(),
        roughness_factor: pbr.roughness_factor(),
        base_color_texture,
        double_sided: m.double_sided(),
        alpha_mode: match m.alpha_mode() {
            gltf::material::AlphaMode::Opaque => "OPAQUE",
            gltf::material::AlphaMode::Mask => "MASK",
            gltf::material::AlphaMode::Blend => "BLEND",
        }
        .into(),
        alpha_cutoff: m.alpha_cutoff(),
    }
}

/// What `npt info` shows about each mesh of a glTF file (to pick one with `--mesh`).
#[derive(Debug, Clone, PartialEq)]
pub struct MeshInfo {
    pub index: usize,
    pub name: Option<String>,
    pub vertices: usize,
    pub primitives: usize,
    pub morph_targets: usize,
    /// Whether a node draws it with a skin.
    pub skinned: bool,
}

pub fn list_meshes(path: &Path) -> Result<Vec<MeshInfo>, MeshError> {
    let src = Source::read(path)?;
    let skinned: Vec<usize> = src
        .doc
        .nodes()
        .filter(|n| n.skin().is_some())
        .filter_map(|n| n.mesh().map(|m| m.index()))
        .collect();
    Ok(src
        .doc
        .meshes()
        .map(|m| MeshInfo {
            index: m.index(),
            name: m.name().map(str::to_owned),
            vertices: vertex_count(&m),
            primitives: m.primitives().len(),
            morph_targets: m.primitives().next().map_or(0, |p| p.morph_targets().len()),
            skinned: skinned.contains(&m.index()),
        })
        .collect())
}

//! A skinned mesh with a skeletal animation as one glTF: the mesh in its bind pose with
//! `JOINTS_n`/`WEIGHTS_n`, a skin (one node per joint, inverse bind matrices) and an animation of
//! the joints' local rotations and translations, LINEAR between frames (a player slerps), so a
//! frame costs a few bytes per joint instead of a whole mesh as a morph target does
//! (`write_sequence.rs`). Nothing here knows what the joints are: the caller gives the tree, the
//! bind pose and the tracks.
//!
//! Positions stay float32 with either [`Compression`]: a skinned mesh's own node transform is
//! ignored by players, so the dequantization that `KHR_mesh_quantization` positions need could
//! only hide in the inverse bind matrices, as a scale that importers building bones from them
//! (Blender) do not expect. `Quantize` stores normals as normalized int8 (the extension), weights
//! as normalized uint16 and rotations as normalized int16 (both core glTF).

use super::write::{
    merge_surface, primitives_with, push_uvs, snorm8, Compression, GltfBuilder, ARRAY_BUFFER,
    FLOAT, QUANTIZATION, SHORT, UNSIGNED_BYTE, UNSIGNED_INT, UNSIGNED_SHORT,
};
use crate::Mesh;
use glam::{Mat4, Quat, Vec3};
use serde_json::{json, Value};

/// One joint of a skin.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    pub name: String,
    /// The parent joint (earlier in the list); `None` for a root, which hangs in the scene.
    pub parent: Option<usize>,
    /// The local transform shown when no animation plays (relative to the parent).
    pub translation: Vec3,
    pub rotation: Quat,
    /// Maps the mesh's bind-pose vertices into the joint's frame (glTF `inverseBindMatrices`).
    pub inverse_bind: Mat4,
}

/// The joints and each vertex's influences.
#[derive(Debug, Clone, PartialEq)]
pub struct Skin {
    pub joints: Vec<Joint>,
    /// Per vertex, (joint, weight) pairs in any order and number; weights need not add up to 1.
    pub influences: Vec<Vec<(u16, f32)>>,
    /// At most this many influences per vertex are written, in sets of four (`JOINTS_0` /
    /// `WEIGHTS_0`, then `_1`, ...): the strongest, renormalised. Players that read one set
    /// (three.js) see the first four, which are the strongest.
    pub max_influences: usize,
}

/// Local rotations and translations of every joint at each frame time.
#[derive(Debug, Clone, PartialEq)]
pub struct JointAnimation {
    pub name: String,
    /// Seconds, increasing.
    pub times: Vec<f32>,
    /// Frame -> joint -> local rotation.
    pub rotations: Vec<Vec<Quat>>,
    /// Frame -> joint -> local translation.
    pub translations: Vec<Vec<Vec3>>,
}

impl Skin {
    /// The influences as written: per vertex, weights of one joint added up, the strongest
    /// `max_influences` (in sets of four slots) renormalised to add up to 1, strongest first,
    /// unused slots (joint 0, weight 0) at the end. What a player computes from the file, and
    /// what [`skinned_to_gltf_bytes`] stores (quantized weights aside).
    pub fn written_influences(&self) -> Vec<Vec<(u16, f32)>> {
        let slots = self.slots();
        self.influences
            .iter()
            .map(|inf| {
                // A joint may appear once per vertex (the validator refuses repeats).
                let mut v: Vec<(u16, f32)> = Vec::new();
                for &(j, w) in inf.iter().filter(|(_, w)| *w > 0.0) {
                    match v.iter_mut().find(|x| x.0 == j) {
                        Some(x) => x.1 += w,
                        None => v.push((j, w)),
                    }
                }
                v.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
                v.truncate(self.max_influences.max(1));
                let sum: f32 = v.iter().map(|x| x.1).sum();
                for x in &mut v {
                    x.1 /= sum;
                }
                v.resize(slots, (0, 0.0));
                v
            })
            .collect()
    }

    /// Slots per vertex: `max_influences` rounded up to a multiple of four (at least four).
    fn slots(&self) -> usize {
        self.max_influences.max(1).div_ceil(4) * 4
    }
}

fn check(base: &Mesh, skin: &Skin, anim: &JointAnimation) -> Result<(), String> {
    let j = skin.joints.len();
    if j == 0 {
        return Err("a skin needs at least one joint".into());
    }
    if let Some((c, _)) = skin
        .joints
        .iter()
        .enumerate()
        .find(|(c, jt)| jt.parent.is_some_and(|p| p >= *c))
    {
        return Err(format!("joint {c}'s parent does not come before it"));
    }
    if skin.influences.len() != base.positions.len() {
        return Err(format!(
            "{} vertices but influences for {}",
            base.positions.len(),
            skin.influences.len()
        ));
    }
    for (v, inf) in skin.influences.iter().enumerate() {
        if let Some((b, _)) = inf.iter().find(|(b, _)| *b as usize >= j) {
            return Err(format!("vertex {v} names joint {b}, the skin has {j}"));
        }
        if !inf.iter().any(|(_, w)| *w > 0.0) || inf.iter().any(|(_, w)| !w.is_finite()) {
            return Err(format!("vertex {v} has no positive, finite weight"));
        }
    }
    let frames = anim.times.len();
    if frames == 0 || anim.rotations.len() != frames || anim.translations.len() != frames {
        return Err(format!(
            "{frames} frame times, {} rotation and {} translation frames",
            anim.rotations.len(),
            anim.translations.len()
        ));
    }
    if anim.times.windows(2).any(|w| w[1] <= w[0]) {
        return Err("frame times must increase".into());
    }
    if anim
        .rotations
        .iter()
        .zip(&anim.translations)
        .any(|(r, t)| r.len() != j || t.len() != j)
    {
        return Err(format!("every frame needs {j} rotations and translations"));
    }
    let finite = |q: &Quat| q.is_finite() && q.length() > 0.5;
    if !anim.rotations.iter().flatten().all(finite)
        || !anim.translations.iter().flatten().all(|t| t.is_finite())
        || !skin.joints.iter().all(|jt| {
            finite(&jt.rotation) && jt.translation.is_finite() && jt.inverse_bind.is_finite()
        })
    {
        return Err("a joint transform is not finite (or a rotation not a unit quaternion)".into());
    }
    Ok(())
}

/// `base` (its bind pose: positions, triangles, UVs, materials) skinned by `skin` and animated by
/// `anim`, as glTF (or GLB) bytes. Node 0 holds the mesh (no transform of its own, as the
/// specification asks of a skinned mesh); joint c is node c + 1. A joint's track is written
/// only where it moves off the node's own transform.
pub fn skinned_to_gltf_bytes(
    base: &Mesh,
    skin: &Skin,
    anim: &JointAnimation,
    binary: bool,
    compress: Compression,
) -> Result<Vec<u8>, String> {
    check(base, skin, anim)?;
    let quantize = compress == Compression::Quantize;
    let mut b = GltfBuilder::new();
    let mut attributes = serde_json::Map::new();
    attributes.insert("POSITION".into(), json!(b.push_vec3(&base.positions, true)));
    let normals = base
        .normals
        .clone()
        .unwrap_or_else(|| base.compute_normals());
    let normal = if quantize {
        let n: Vec<[i8; 3]> = normals
            .iter()
            .map(|n| snorm8(n.normalize_or_zero()))
            .collect();
        b.push_snorm8(&n, false)
    } else {
        b.push_vec3(&normals, false)
    };
    attributes.insert("NORMAL".into(), json!(normal));
    if let Some(uv) = push_uvs(&mut b, base) {
        attributes.insert("TEXCOORD_0".into(), json!(uv));
    }
    push_influences(&mut b, &mut attributes, skin, quantize);
    let short = base.positions.len() < usize::from(u16::MAX);
    let (prims, doc) = primitives_with(&mut b, base, attributes, None, short);
    let ibm: Vec<f32> = skin
        .joints
        .iter()
        .flat_map(|j| j.inverse_bind.to_cols_array())
        .collect();
    let ibm = b.push_f32(&ibm, "MAT4", None, false);
    let animation = push_animation(&mut b, skin, anim, quantize);
    let roots: Vec<usize> = (0..skin.joints.len())
        .filter(|&c| skin.joints[c].parent.is_none())
        .map(|c| c + 1)
        .collect();
    let mut nodes = vec![json!({"name": "npt_result", "mesh": 0, "skin": 0})];
    nodes.extend(joint_nodes(skin));
    let mut skin_json = json!({
        "joints": (1..=skin.joints.len()).collect::<Vec<_>>(),
        "inverseBindMatrices": ibm,
    });
    if let [root] = roots.as_slice() {
        skin_json["skeleton"] = json!(root);
    }
    let mut scene_nodes = vec![0];
    scene_nodes.extend(&roots);
    let mut root = json!({
        "scene": 0,
        "scenes": [{"nodes": scene_nodes}],
        "nodes": nodes,
        "meshes": [{"name": "npt_result", "primitives": prims}],
        "skins": [skin_json],
        "animations": [animation],
    });
    if quantize {
        root["extensionsUsed"] = json!([QUANTIZATION]);
        root["extensionsRequired"] = json!([QUANTIZATION]);
    }
    merge_surface(&mut root, doc);
    Ok(b.finish(root, binary))
}

/// `JOINTS_n` (uint8 when the skin has at most 256 joints, else uint16) and `WEIGHTS_n` (float,
/// or normalized uint16 with the rounding absorbed by each vertex's strongest weight, so that its
/// weights add up to exactly 1 as the validator checks; a slot whose weight rounds to 0 names
/// joint 0, as the validator asks of unused slots).
fn push_influences(
    b: &mut GltfBuilder,
    attributes: &mut serde_json::Map<String, Value>,
    skin: &Skin,
    quantize: bool,
) {
    let mut written = skin.written_influences();
    let n = written.len();
    let slots = skin.slots();
    let mut quantized: Vec<Vec<u16>> = Vec::new();
    if quantize {
        for v in &mut written {
            let mut q: Vec<u16> = v.iter().map(|x| (x.1 * 65535.0).round() as u16).collect();
            let rest: u32 = q[1..].iter().map(|&x| u32::from(x)).sum();
            q[0] = (65535u32.saturating_sub(rest)) as u16;
            for (x, w) in v.iter_mut().zip(&q) {
                if *w == 0 {
                    *x = (0, 0.0);
                }
            }
            quantized.push(q);
        }
    }
    let byte_joints = skin.joints.len() <= 256;
    for s in 0..slots / 4 {
        let range = 4 * s..4 * s + 4;
        // Vertices with a weight in this set: every vertex for the first, few for later ones.
        let used: Vec<u32> = (0..n as u32)
            .filter(|&v| written[v as usize][range.clone()].iter().any(|x| x.1 > 0.0))
            .collect();
        if s > 0 && used.is_empty() {
            // Sets fill strongest first: no vertex needs this one or any after it.
            break;
        }
        let sparse = s > 0 && 2 * used.len() < n;
        let joint_rows: Vec<Vec<u8>> = written
            .iter()
            .map(|v| {
                v[range.clone()]
                    .iter()
                    .flat_map(|&(j, _)| {
                        if byte_joints {
                            vec![j as u8]
                        } else {
                            j.to_le_bytes().to_vec()
                        }
                    })
                    .collect()
            })
            .collect();
        let kind = if byte_joints {
            UNSIGNED_BYTE
        } else {
            UNSIGNED_SHORT
        };
        let joints = push_rows(b, &joint_rows, &used, kind, false, sparse);
        attributes.insert(format!("JOINTS_{s}"), json!(joints));
        let weights = if quantize {
            let rows: Vec<Vec<u8>> = quantized
                .iter()
                .map(|v| {
                    v[range.clone()]
                        .iter()
                        .flat_map(|w| w.to_le_bytes())
                        .collect()
                })
                .collect();
            push_rows(b, &rows, &used, UNSIGNED_SHORT, true, sparse)
        } else {
            let rows: Vec<Vec<u8>> = written
                .iter()
                .map(|v| {
                    v[range.clone()]
                        .iter()
                        .flat_map(|x| x.1.to_le_bytes())
                        .collect()
                })
                .collect();
            push_rows(b, &rows, &used, FLOAT, false, sparse)
        };
        attributes.insert(format!("WEIGHTS_{s}"), json!(weights));
    }
}

/// A VEC4 vertex accessor of `rows` (each one element's bytes): dense, or, with `sparse`, zeros
/// but for the rows of `used` (sparse indices and values, no buffer view of its own). A later
/// JOINTS/WEIGHTS set serves only the vertices with more than four influences (13% of a kit
/// body's), so it costs a tenth of its dense size.
fn push_rows(
    b: &mut GltfBuilder,
    rows: &[Vec<u8>],
    used: &[u32],
    component_type: u32,
    normalized: bool,
    sparse: bool,
) -> usize {
    let n = rows.len();
    let mut accessor = json!({"componentType": component_type, "count": n, "type": "VEC4"});
    if normalized {
        accessor["normalized"] = json!(true);
    }
    if sparse {
        let (indices, index_type): (Vec<u8>, u32) = if n <= usize::from(u16::MAX) {
            (
                used.iter()
                    .flat_map(|&v| (v as u16).to_le_bytes())
                    .collect(),
                UNSIGNED_SHORT,
            )
        } else {
            (
                used.iter().flat_map(|&v| v.to_le_bytes()).collect(),
                UNSIGNED_INT,
            )
        };
        let values: Vec<u8> = used
            .iter()
            .flat_map(|&v| rows[v as usize].clone())
            .collect();
        let iv = b.push_view(&indices, None);
        let vv = b.push_view(&values, None);
        accessor["sparse"] = json!({
            "count": used.len(),
            "indices": {"bufferView": iv, "componentType": index_type},
            "values": {"bufferView": vv},
        });
    } else {
        let bytes: Vec<u8> = rows.concat();
        accessor["bufferView"] = json!(b.push_view(&bytes, Some(ARRAY_BUFFER)));
    }
    b.push_accessor(accessor)
}

/// One node per joint, at its own transform, with its children.
fn joint_nodes(skin: &Skin) -> Vec<Value> {
    let j = skin.joints.len();
    skin.joints
        .iter()
        .enumerate()
        .map(|(c, jt)| {
            let mut node = json!({
                "name": jt.name,
                "translation": jt.translation.to_array(),
                "rotation": jt.rotation.normalize().to_array(),
            });
            let children: Vec<usize> = (0..j)
                .filter(|&k| skin.joints[k].parent == Some(c))
                .map(|k| k + 1)
                .collect();
            if !children.is_empty() {
                node["children"] = json!(children);
            }
            node
        })
        .collect()
}

/// Samplers and channels for every joint whose rotation or translation leaves its node's value
/// at some frame. Quaternions are written in one hemisphere from frame to frame (q and -q are one
/// rotation; a sign flip would make a player's slerp take the long way round).
fn push_animation(
    b: &mut GltfBuilder,
    skin: &Skin,
    anim: &JointAnimation,
    quantize: bool,
) -> Value {
    let input = b.push_f32(&anim.times, "SCALAR", None, true);
    let mut samplers = Vec::new();
    let mut channels = Vec::new();
    for (c, jt) in skin.joints.iter().enumerate() {
        let mut track: Vec<Quat> = anim.rotations.iter().map(|f| f[c].normalize()).collect();
        let mut last = jt.rotation.normalize();
        for q in &mut track {
            if q.dot(last) < 0.0 {
                *q = -*q;
            }
            last = *q;
        }
        let rest = jt.rotation.normalize();
        // An animation needs a channel: a still one gets the last joint's (constant) rotation.
        let still = c + 1 == skin.joints.len() && samplers.is_empty();
        if still || track.iter().any(|q| q.dot(rest).abs() < 1.0 - 1e-7) {
            let out = if quantize {
                let q: Vec<i16> = track
                    .iter()
                    .flat_map(|q| q.to_array())
                    .map(|x| (x * 32767.0).round().clamp(-32767.0, 32767.0) as i16)
                    .collect();
                let view = b.push_view(bytemuck::cast_slice(&q), None);
                b.push_accessor(json!({
                    "bufferView": view, "componentType": SHORT, "normalized": true,
                    "count": track.len(), "type": "VEC4",
                }))
            } else {
                let raw: Vec<f32> = track.iter().flat_map(|q| q.to_array()).collect();
                b.push_f32(&raw, "VEC4", None, false)
            };
            samplers.push(json!({"input": input, "output": out, "interpolation": "LINEAR"}));
            channels.push(json!({"sampler": samplers.len() - 1,
                "target": {"node": c + 1, "path": "rotation"}}));
        }
        let moves: Vec<Vec3> = anim.translations.iter().map(|f| f[c]).collect();
        if moves.iter().any(|t| *t != jt.translation) {
            let raw: Vec<f32> = moves.iter().flat_map(|t| t.to_array()).collect();
            let out = b.push_f32(&raw, "VEC3", None, false);
            samplers.push(json!({"input": input, "output": out, "interpolation": "LINEAR"}));
            channels.push(json!({"sampler": samplers.len() - 1,
                "target": {"node": c + 1, "path": "translation"}}));
        }
    }
    json!({"name": anim.name, "samplers": samplers, "channels": channels})
}

//! A kit identity as a rigged glTF: its rest mesh skinned to the Anny bone tree, with an animation
//! through stored poses. This is how npt makes skinned, animated pose sources for tests and samples,
//! and it checks npt-core's glTF skinning against the kit's own posing.
//!
//! With the notation of `skinning.rs`, joint c's world matrix is J_c = [G_c A_c | w_c] and its
//! inverse bind matrix the translation by -h_c, so J_c * IBM_c = T_c, the kit's skinning transform.
//! Locally, J_p^-1 J_c = [A_p^T D_c A_c | h_c - h_p]: the joint's translation is constant and its
//! rotation A_p^T D_c A_c follows the pose. The root's local matrix is J_0 = [U_0^T D_0 A_0 | U_0^T d_0].

use crate::benchmark::PoseRef;
use crate::error::KitError;
use crate::kit::Kit;
use crate::skinning::{rotvec_to_matrix, IdentityRig};
use glam::{DMat3, DQuat, Vec3};
use npt_mesh::gltf::GltfBuilder;
use serde_json::json;

/// One key of the exported animation: a stored pose at a time (seconds).
#[derive(Debug, Clone, Copy)]
pub struct Keyframe {
    pub time: f32,
    pub pose: PoseRef,
}

/// Influences per vertex the export keeps: three JOINTS/WEIGHTS sets of four (the kit has up to 9).
const SETS: usize = 3;
/// Joint nodes start here: node 0 is the skinned mesh, node 1 the Z-up to Y-up rig root.
const FIRST_JOINT: usize = 2;

/// Per-bone rotation keys (xyzw per key) and the root's translation keys (xyz per key).
struct Tracks {
    rotations: Vec<Vec<f32>>,
    root_translation: Vec<f32>,
}

impl Kit {
    /// glTF (or GLB) bytes of `identity` skinned to the kit's bones, with one animation that moves
    /// through `keys` with linear (slerp) interpolation. The rig sits under a node that turns the
    /// kit's Z-up frame into glTF's Y up.
    pub fn skinned_gltf(
        &self,
        identity: usize,
        keys: &[Keyframe],
        animation_name: &str,
        binary: bool,
    ) -> Result<Vec<u8>, KitError> {
        if keys.is_empty() || keys.windows(2).any(|w| w[1].time <= w[0].time) {
            return Err(KitError::Metadata(
                "keyframes must be given in increasing time".into(),
            ));
        }
        let ident = self.identity_data(identity)?;
        let bones = self.bone_count();
        let mut b = GltfBuilder::new();
        let mesh = self.rest(identity)?;
        let attributes = self.skin_attributes(&mut b, &mesh);
        let indices = b.push_indices(&mesh.triangles);
        let tracks = self.tracks(ident, keys)?;
        let mut nodes = vec![
            json!({"name": "body", "mesh": 0, "skin": 0}),
            json!({
                "name": "rig",
                "rotation": glam::Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2).to_array(),
                "children": [FIRST_JOINT],
            }),
        ];
        nodes.extend(self.joint_nodes(ident, &tracks));
        let ibm: Vec<f32> = (0..bones)
            .flat_map(|c| glam::Mat4::from_translation(-ident.heads[c].as_vec3()).to_cols_array())
            .collect();
        let ibm = b.push_f32(&ibm, "MAT4", None, false);
        let animation = animation(&mut b, keys, &tracks, animation_name);
        let root = json!({
            "scene": 0,
            "scenes": [{"nodes": [0, 1]}],
            "nodes": nodes,
            "meshes": [{"name": "body", "primitives": [{
                "attributes": attributes, "indices": indices, "mode": 4,
            }]}],
            "skins": [{
                "joints": (0..bones).map(|c| c + FIRST_JOINT).collect::<Vec<_>>(),
                "inverseBindMatrices": ibm,
                "skeleton": FIRST_JOINT,
            }],
            "animations": [animation],
        });
        Ok(b.finish(root, binary))
    }

    /// Rest positions, normals, and three sets of joints/weights: the strongest 12 influences per
    /// vertex, weights renormalized in f32 as the validator checks their sums.
    fn skin_attributes(
        &self,
        b: &mut GltfBuilder,
        mesh: &npt_mesh::Mesh,
    ) -> serde_json::Map<String, serde_json::Value> {
        let inf = self.influences();
        let n = mesh.positions.len();
        let mut joints = vec![vec![0u16; n * 4]; SETS];
        let mut weights = vec![vec![0f32; n * 4]; SETS];
        for v in 0..n {
            let (s, e) = (inf.offsets[v] as usize, inf.offsets[v + 1] as usize);
            let total: f32 = inf.weights[s..e].iter().sum();
            let mut slots: Vec<(u16, f32)> = (s..e)
                .map(|k| (inf.bones[k], inf.weights[k] / total))
                .collect();
            slots.sort_by(|a, b| b.1.total_cmp(&a.1));
            slots.truncate(4 * SETS);
            let sum: f32 = slots.iter().map(|s| s.1).sum();
            if let Some(first) = slots.first_mut() {
                first.1 += 1.0 - sum;
            }
            for (k, (j, w)) in slots.into_iter().enumerate() {
                joints[k / 4][v * 4 + k % 4] = j;
                weights[k / 4][v * 4 + k % 4] = w;
            }
        }
        let mut attributes = serde_json::Map::new();
        attributes.insert("POSITION".into(), json!(b.push_vec3(&mesh.positions, true)));
        attributes.insert(
            "NORMAL".into(),
            json!(b.push_vec3(&mesh.compute_normals(), false)),
        );
        for s in 0..SETS {
            let j = b.push_ints(
                bytemuck::cast_slice(&joints[s]),
                5123,
                "VEC4",
                n,
                Some(34962),
            );
            let w = b.push_f32(&weights[s], "VEC4", Some(34962), false);
            attributes.insert(format!("JOINTS_{s}"), json!(j));
            attributes.insert(format!("WEIGHTS_{s}"), json!(w));
        }
        attributes
    }

    /// Each bone's local rotation and the root's translation at every key.
    fn tracks(&self, ident: &IdentityRig, keys: &[Keyframe]) -> Result<Tracks, KitError> {
        let rig = self.rig();
        let local_rotation = |c: usize, rotvecs: &[[f32; 3]]| -> DQuat {
            let d = rotvec_to_matrix(rotvecs[c]);
            let m: DMat3 = match rig.parents[c] {
                Some(p) => ident.a[p].transpose() * d * ident.a[c],
                None => rig.ref_orientations[0].transpose() * d * ident.a[0],
            };
            DQuat::from_mat3(&m).normalize()
        };
        let mut rotations = vec![Vec::with_capacity(keys.len() * 4); self.bone_count()];
        let mut root_translation = Vec::with_capacity(keys.len() * 3);
        for k in keys {
            let (rotvecs, trans) = self.pose_parameters(k.pose)?;
            for (c, out) in rotations.iter_mut().enumerate() {
                out.extend(local_rotation(c, rotvecs).as_quat().to_array());
            }
            let d0 = glam::DVec3::from(trans.map(f64::from));
            root_translation.extend(
                (rig.ref_orientations[0].transpose() * d0)
                    .as_vec3()
                    .to_array(),
            );
        }
        Ok(Tracks {
            rotations,
            root_translation,
        })
    }

    /// The joint nodes at the first key's pose: constant translations (head offsets), rotations.
    fn joint_nodes(&self, ident: &IdentityRig, tracks: &Tracks) -> Vec<serde_json::Value> {
        let rig = self.rig();
        let bones = self.bone_count();
        (0..bones)
            .map(|c| {
                let t: Vec3 = match rig.parents[c] {
                    Some(p) => (ident.heads[c] - ident.heads[p]).as_vec3(),
                    None => Vec3::from_slice(&tracks.root_translation[0..3]),
                };
                let children: Vec<usize> = (0..bones)
                    .filter(|&k| rig.parents[k] == Some(c))
                    .map(|k| k + FIRST_JOINT)
                    .collect();
                let mut node = json!({
                    "name": self.bone_labels().get(c).cloned().unwrap_or_else(|| format!("bone_{c}")),
                    "translation": t.to_array(),
                    "rotation": &tracks.rotations[c][0..4],
                });
                if !children.is_empty() {
                    node["children"] = json!(children);
                }
                node
            })
            .collect()
    }
}

/// One LINEAR sampler per bone rotation and one for the root translation, over the key times.
fn animation(
    b: &mut GltfBuilder,
    keys: &[Keyframe],
    tracks: &Tracks,
    name: &str,
) -> serde_json::Value {
    let times: Vec<f32> = keys.iter().map(|k| k.time).collect();
    let input = b.push_f32(&times, "SCALAR", None, true);
    let mut samplers = Vec::new();
    let mut channels = Vec::new();
    for (c, rot) in tracks.rotations.iter().enumerate() {
        let out = b.push_f32(rot, "VEC4", None, false);
        samplers.push(json!({"input": input, "output": out, "interpolation": "LINEAR"}));
        channels.push(json!({"sampler": samplers.len() - 1,
            "target": {"node": c + FIRST_JOINT, "path": "rotation"}}));
    }
    let out = b.push_f32(&tracks.root_translation, "VEC3", None, false);
    samplers.push(json!({"input": input, "output": out, "interpolation": "LINEAR"}));
    channels.push(json!({"sampler": samplers.len() - 1,
        "target": {"node": FIRST_JOINT, "path": "translation"}}));
    json!({"name": name, "samplers": samplers, "channels": channels})
}

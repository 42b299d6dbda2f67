//! The kit file: loading, checking, and posing its identities.

use std::collections::BTreeMap;
use std::path::Path;

use glam::{DMat3, DVec3, Vec3};
use npt_mesh::Mesh;
use rayon::prelude::*;

use crate::benchmark::{BenchmarkPair, PoseKind, PoseRef, PoseSet};
use crate::error::KitError;
use crate::manifest::parse_table;
use crate::skinning::{bone_transforms, skin, IdentityRig, Influences, Rig};
use npt_core::tensors::Safetensors;

pub const FORMAT: &str = "npt-anny-kit";
pub const FORMAT_VERSION: &str = "1";
/// Identity sets, in file order.
pub const IDENTITY_SETS: [&str; 4] = ["train", "test", "val", "train_ext"];
const INFLUENCES: usize = 9;
const PHENOTYPES: usize = 6;

/// One stored pose set: per-bone rotations (axis-angle, radians), root translations, sampler kinds.
struct PoseData {
    rotvecs: Vec<[f32; 3]>,
    translations: Vec<[f32; 3]>,
    kinds: Vec<PoseKind>,
}

struct Identity {
    rest: Vec<Vec3>,
    rig: IdentityRig,
    phenotype: [f32; PHENOTYPES],
}

/// A mesh that Anny itself posed, stored for testing posing code.
#[derive(Debug, Clone)]
pub struct CheckMesh {
    pub identity: usize,
    pub pose: PoseRef,
    pub positions: Vec<Vec3>,
}

/// A loaded kit (see `docs/DATA.md`).
pub struct Kit {
    triangles: Vec<[u32; 3]>,
    influences: Influences,
    rig: Rig,
    identities: Vec<Identity>,
    identity_sets: Vec<Vec<usize>>,
    poses: Vec<PoseData>,
    benchmark: Vec<BenchmarkPair>,
    checks: Vec<CheckMesh>,
    bone_labels: Vec<String>,
    metadata: BTreeMap<String, String>,
}

impl Kit {
    pub fn load(path: &Path) -> Result<Kit, KitError> {
        let bytes = std::fs::read(path).map_err(|source| KitError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(&bytes)
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<Kit, KitError> {
        let t = Safetensors::parse(bytes)?;
        let metadata = t.metadata.clone();
        check_format(&metadata)?;

        let (_, faces) = t.i32("faces", &[None, Some(3)])?;
        let (s, rest_mean) = t.f32("rest_mean", &[None, Some(3)])?;
        let v = s[0];
        let triangles = faces
            .chunks_exact(3)
            .map(|f| {
                let mut tri = [0u32; 3];
                for (k, &i) in f.iter().enumerate() {
                    tri[k] = index(i, v, "faces", "vertex")? as u32;
                }
                Ok(tri)
            })
            .collect::<Result<Vec<_>, KitError>>()?;

        let (s, parents_raw) = t.i32("bone_parents", &[None])?;
        let j = s[0];
        let rig = Rig {
            parents: parse_parents(&parents_raw)?,
            ref_orientations: mat3s(&t.f32("ref_orientations", &[Some(j), Some(3), Some(3)])?.1),
        };
        let influences = parse_influences(&t, v, j)?;

        let (s, fit) = t.f32("rest_fit", &[None, Some(2), Some(3)])?;
        let n = s[0];
        let (_, delta) = t.i16("rest_delta", &[Some(n), Some(v), Some(3)])?;
        let (_, step) = t.f32("rest_step", &[Some(n), Some(3)])?;
        let (_, bone_poses) = t.f32("rest_bone_poses", &[Some(n), Some(j), Some(4), Some(4)])?;
        let (_, phen) = t.f32("phenotypes", &[Some(n), Some(PHENOTYPES)])?;
        let identities = (0..n)
            .map(|i| {
                let rest = decode_rest(
                    &rest_mean,
                    &fit[i * 6..i * 6 + 6],
                    &delta[i * v * 3..(i + 1) * v * 3],
                    &step[i * 3..i * 3 + 3],
                );
                let (rots, heads) = rest_bones(&bone_poses[i * j * 16..(i + 1) * j * 16]);
                let mut phenotype = [0.0; PHENOTYPES];
                phenotype.copy_from_slice(&phen[i * PHENOTYPES..(i + 1) * PHENOTYPES]);
                Identity {
                    rest,
                    rig: IdentityRig::new(&rig, &rots, heads),
                    phenotype,
                }
            })
            .collect();

        let identity_sets = IDENTITY_SETS
            .iter()
            .map(|name| {
                let key = format!("ids_{name}");
                let (_, ids) = t.i32(&key, &[None])?;
                ids.iter().map(|&i| index(i, n, &key, "identity")).collect()
            })
            .collect::<Result<Vec<Vec<usize>>, KitError>>()?;

        let poses = PoseSet::ALL
            .iter()
            .map(|set| parse_pose_set(&t, set.as_str(), j))
            .collect::<Result<Vec<_>, _>>()?;
        let pose_len = |s: PoseSet| poses[s.code()].kinds.len();
        let (_, table) = t.i32("benchmark", &[None, Some(7)])?;
        let benchmark = parse_table(&table, n, pose_len)?;
        let checks = parse_checks(&t, n, v, &pose_len)?;

        let bone_labels = match metadata.get("bone_labels") {
            Some(s) => serde_json::from_str::<Vec<String>>(s)
                .map_err(|e| KitError::Metadata(format!("bone_labels: {e}")))?,
            None => (0..j).map(|b| format!("bone{b}")).collect(),
        };
        if bone_labels.len() != j {
            return Err(KitError::Metadata(format!(
                "{} bone labels for {j} bones",
                bone_labels.len()
            )));
        }
        Ok(Kit {
            triangles,
            influences,
            rig,
            identities,
            identity_sets,
            poses,
            benchmark,
            checks,
            bone_labels,
            metadata,
        })
    }

    pub fn vertex_count(&self) -> usize {
        self.identities.first().map_or(0, |i| i.rest.len())
    }

    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    pub fn bone_count(&self) -> usize {
        self.rig.parents.len()
    }

    pub fn bone_labels(&self) -> &[String] {
        &self.bone_labels
    }

    pub fn identity_count(&self) -> usize {
        self.identities.len()
    }

    /// Identity indices of "train", "test", "val" or "train_ext".
    pub fn identity_set(&self, name: &str) -> Option<&[usize]> {
        let k = IDENTITY_SETS.iter().position(|s| *s == name)?;
        Some(&self.identity_sets[k])
    }

    /// gender, age, muscle, weight, height, proportions (Anny's phenotype values in [0, 1]).
    pub fn phenotype(&self, identity: usize) -> Option<[f32; PHENOTYPES]> {
        self.identities.get(identity).map(|i| i.phenotype)
    }

    pub fn pose_set_len(&self, set: PoseSet) -> usize {
        self.poses[set.code()].kinds.len()
    }

    /// A stored pose: one rotation per bone (axis-angle, radians, Anny local-ref) and the root translation.
    pub fn pose_parameters(&self, pose: PoseRef) -> Result<(&[[f32; 3]], [f32; 3]), KitError> {
        self.check_pose(pose)?;
        let data = &self.poses[pose.set.code()];
        let j = self.bone_count();
        Ok((
            &data.rotvecs[pose.index * j..(pose.index + 1) * j],
            data.translations[pose.index],
        ))
    }

    pub fn benchmark(&self) -> &[BenchmarkPair] {
        &self.benchmark
    }

    /// The meshes Anny posed itself when the kit was made.
    pub fn checks(&self) -> &[CheckMesh] {
        &self.checks
    }

    pub fn metadata(&self, key: &str) -> Option<&str> {
        self.metadata.get(key).map(String::as_str)
    }

    /// The identity's rest mesh (Anny's `rest_vertices`; not the reference pose).
    pub fn rest(&self, identity: usize) -> Result<Mesh, KitError> {
        Ok(self.mesh(self.identity(identity)?.rest.clone()))
    }

    /// `identity` in a stored pose.
    pub fn posed(&self, identity: usize, pose: PoseRef) -> Result<Mesh, KitError> {
        let (rotvecs, translation) = self.pose_parameters(pose)?;
        self.posed_with(identity, rotvecs, translation)
    }

    /// `identity` in any pose: one rotation per bone (axis-angle, radians, Anny local-ref).
    pub fn posed_with(
        &self,
        identity: usize,
        rotvecs: &[[f32; 3]],
        translation: [f32; 3],
    ) -> Result<Mesh, KitError> {
        let ident = self.identity(identity)?;
        if rotvecs.len() != self.bone_count() {
            return Err(KitError::PoseLength {
                expected: self.bone_count(),
                found: rotvecs.len(),
            });
        }
        let transforms = bone_transforms(&self.rig, &ident.rig, rotvecs, translation);
        Ok(self.mesh(skin(&ident.rest, &self.influences, &transforms)))
    }

    /// Many posed meshes, in parallel (rayon); the first error, if any, is returned.
    pub fn posed_batch(&self, requests: &[(usize, PoseRef)]) -> Result<Vec<Mesh>, KitError> {
        requests
            .par_iter()
            .map(|&(i, p)| self.posed(i, p))
            .collect()
    }

    pub(crate) fn identity_data(&self, identity: usize) -> Result<&IdentityRig, KitError> {
        Ok(&self.identity(identity)?.rig)
    }

    pub(crate) fn rig(&self) -> &Rig {
        &self.rig
    }

    pub(crate) fn influences(&self) -> &Influences {
        &self.influences
    }

    fn identity(&self, identity: usize) -> Result<&Identity, KitError> {
        self.identities
            .get(identity)
            .ok_or(KitError::IdentityOutOfRange {
                index: identity,
                count: self.identities.len(),
            })
    }

    fn check_pose(&self, pose: PoseRef) -> Result<(), KitError> {
        let len = self.pose_set_len(pose.set);
        if pose.index < len {
            Ok(())
        } else {
            Err(KitError::PoseOutOfRange {
                set: pose.set,
                index: pose.index,
                len,
            })
        }
    }

    fn mesh(&self, positions: Vec<Vec3>) -> Mesh {
        Mesh {
            positions,
            triangles: self.triangles.clone(),
            normals: None,
            uvs: None,
            surface: Default::default(),
        }
    }
}

fn check_format(metadata: &BTreeMap<String, String>) -> Result<(), KitError> {
    match metadata.get("format").map(String::as_str) {
        Some(FORMAT) => {}
        other => {
            return Err(KitError::Metadata(format!(
                "format is {other:?}, expected \"{FORMAT}\""
            )))
        }
    }
    match metadata.get("format_version").map(String::as_str) {
        Some(FORMAT_VERSION) => Ok(()),
        other => Err(KitError::Metadata(format!(
            "format_version is {other:?}, this reader knows \"{FORMAT_VERSION}\""
        ))),
    }
}

/// A stored index, checked against its bound.
fn index(value: i32, bound: usize, tensor: &str, what: &str) -> Result<usize, KitError> {
    usize::try_from(value)
        .ok()
        .filter(|&i| i < bound)
        .ok_or_else(|| {
            KitError::invalid(
                tensor,
                format!("{what} index {value} is out of range (< {bound})"),
            )
        })
}

fn parse_parents(raw: &[i32]) -> Result<Vec<Option<usize>>, KitError> {
    raw.iter()
        .enumerate()
        .map(|(c, &p)| match (c, p) {
            (0, -1) => Ok(None),
            (0, _) => Err(KitError::invalid(
                "bone_parents",
                "bone 0 must be the root (parent -1)",
            )),
            (_, p) => index(p, c, "bone_parents", "parent (must precede its child)").map(Some),
        })
        .collect()
}

fn parse_influences(t: &Safetensors, v: usize, j: usize) -> Result<Influences, KitError> {
    let (_, idx) = t.i32("skin_indices", &[Some(v), Some(INFLUENCES)])?;
    let (_, w) = t.f32("skin_weights", &[Some(v), Some(INFLUENCES)])?;
    let mut inf = Influences {
        offsets: vec![0],
        bones: Vec::new(),
        weights: Vec::new(),
    };
    for (bi, wi) in idx.chunks_exact(INFLUENCES).zip(w.chunks_exact(INFLUENCES)) {
        for (&b, &wk) in bi.iter().zip(wi) {
            if wk != 0.0 {
                inf.bones.push(index(b, j, "skin_indices", "bone")? as u16);
                inf.weights.push(wk);
            }
        }
        inf.offsets.push(inf.bones.len() as u32);
    }
    Ok(inf)
}

fn parse_pose_set(t: &Safetensors, name: &str, j: usize) -> Result<PoseData, KitError> {
    let (s, rot) = t.f32(&format!("pose_{name}_rotvec"), &[None, Some(j), Some(3)])?;
    let p = s[0];
    let (_, tr) = t.f32(&format!("pose_{name}_transl"), &[Some(p), Some(3)])?;
    let kind_key = format!("pose_{name}_kind");
    let (_, kinds) = t.i32(&kind_key, &[Some(p)])?;
    let triples = |v: &[f32]| {
        v.chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect::<Vec<_>>()
    };
    Ok(PoseData {
        rotvecs: triples(&rot),
        translations: triples(&tr),
        kinds: kinds
            .iter()
            .map(|&k| {
                PoseKind::from_code(k)
                    .ok_or_else(|| KitError::invalid(&kind_key, format!("unknown pose kind {k}")))
            })
            .collect::<Result<_, _>>()?,
    })
}

fn parse_checks(
    t: &Safetensors,
    n: usize,
    v: usize,
    pose_len: &dyn Fn(PoseSet) -> usize,
) -> Result<Vec<CheckMesh>, KitError> {
    let (s, ids) = t.i32("check_identity", &[None])?;
    let c = s[0];
    let (_, poses) = t.i32("check_pose", &[Some(c), Some(2)])?;
    let (_, verts) = t.f32("check_vertices", &[Some(c), Some(v), Some(3)])?;
    (0..c)
        .map(|k| {
            let set = PoseSet::from_code(poses[2 * k]).ok_or_else(|| {
                KitError::invalid(
                    "check_pose",
                    format!("unknown pose set code {}", poses[2 * k]),
                )
            })?;
            Ok(CheckMesh {
                identity: index(ids[k], n, "check_identity", "identity")?,
                pose: PoseRef::new(
                    set,
                    index(poses[2 * k + 1], pose_len(set), "check_pose", "pose")?,
                ),
                positions: verts[k * v * 3..(k + 1) * v * 3]
                    .chunks_exact(3)
                    .map(|p| Vec3::new(p[0], p[1], p[2]))
                    .collect(),
            })
        })
        .collect()
}

/// rest = mean * fit[0] + fit[1] + delta * step, per axis, in f32 (as the Python reader computes it).
fn decode_rest(mean: &[f32], fit: &[f32], delta: &[i16], step: &[f32]) -> Vec<Vec3> {
    mean.chunks_exact(3)
        .zip(delta.chunks_exact(3))
        .map(|(m, d)| {
            let axis = |a: usize| m[a] * fit[a] + fit[3 + a] + d[a] as f32 * step[a];
            Vec3::new(axis(0), axis(1), axis(2))
        })
        .collect()
}

/// Row-major [J, 4, 4] rest poses -> rotations R_c and heads h_c.
fn rest_bones(poses: &[f32]) -> (Vec<DMat3>, Vec<DVec3>) {
    poses
        .chunks_exact(16)
        .map(|m| {
            let e = |r: usize, c: usize| m[r * 4 + c] as f64;
            let rot = DMat3::from_cols(
                DVec3::new(e(0, 0), e(1, 0), e(2, 0)),
                DVec3::new(e(0, 1), e(1, 1), e(2, 1)),
                DVec3::new(e(0, 2), e(1, 2), e(2, 2)),
            );
            (rot, DVec3::new(e(0, 3), e(1, 3), e(2, 3)))
        })
        .unzip()
}

/// Row-major [J, 3, 3] -> matrices.
fn mat3s(data: &[f32]) -> Vec<DMat3> {
    data.chunks_exact(9)
        .map(|m| {
            let e = |r: usize, c: usize| m[r * 3 + c] as f64;
            DMat3::from_cols(
                DVec3::new(e(0, 0), e(1, 0), e(2, 0)),
                DVec3::new(e(0, 1), e(1, 1), e(2, 1)),
                DVec3::new(e(0, 2), e(1, 2), e(2, 2)),
            )
        })
        .collect()
}

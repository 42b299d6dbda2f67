//! Stylized proportions through the kit's skeleton (big heads, short legs), in Rust for `npt eval`'s
//! stylized rows; the same construction as the correspondence network's training data
//! (training/npt_train/kit/stylize.py). In the rest pose each bone c gets a scale S_c in its own
//! frame (the bone's axis is the local Y column of its rest rotation R_c: S_c = R_c diag(across,
//! along, across) R_c^T), its head moves with its parent's scale, and the skin follows:
//!
//!   h'_c = h'_p + S_p (h_c - h_p),      v' = sum_k w_k (h'_k + S_k (v - h_k)),
//!
//! so children follow a lengthened limb and the skin weights blend the scales across joints. The
//! stylized body is then posed by the kit's own forward kinematics on the moved heads.

use glam::{DMat3, DVec3, Vec3};
use npt_mesh::random::SplitMix64;
use npt_mesh::Mesh;

use crate::benchmark::PoseRef;
use crate::error::KitError;
use crate::kit::Kit;
use crate::skinning::{bone_transforms, skin, IdentityRig};

/// Ranges drawn by [`Proportions::draw`] (the issue's: head x0.8-1.8, limb lengths and girths
/// x0.7-1.4; torso girth x0.8-1.3 as in training).
pub const HEAD_RANGE: (f64, f64) = (0.8, 1.8);
pub const LIMB_RANGE: (f64, f64) = (0.7, 1.4);
pub const TORSO_GIRTH_RANGE: (f64, f64) = (0.8, 1.3);

const ARM: [&str; 4] = ["upperarm01", "upperarm02", "lowerarm01", "lowerarm02"];
const LEG: [&str; 4] = ["upperleg01", "upperleg02", "lowerleg01", "lowerleg02"];
const HEAD: [&str; 3] = ["head", "eye.L", "eye.R"];
const TORSO: [&str; 5] = ["spine01", "spine02", "spine03", "spine04", "spine05"];

/// Per-part scale factors (1: as the kit made the body).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Proportions {
    /// Head, along and across.
    pub head: f64,
    pub arm_length: f64,
    pub arm_girth: f64,
    pub leg_length: f64,
    pub leg_girth: f64,
    pub torso_girth: f64,
}

impl Default for Proportions {
    fn default() -> Self {
        Self {
            head: 1.0,
            arm_length: 1.0,
            arm_girth: 1.0,
            leg_length: 1.0,
            leg_girth: 1.0,
            torso_girth: 1.0,
        }
    }
}

impl Proportions {
    /// Uniform draws from the ranges above.
    pub fn draw(rng: &mut SplitMix64) -> Self {
        let mut u = |(lo, hi): (f64, f64)| lo + (hi - lo) * rng.uniform();
        Self {
            head: u(HEAD_RANGE),
            arm_length: u(LIMB_RANGE),
            arm_girth: u(LIMB_RANGE),
            leg_length: u(LIMB_RANGE),
            leg_girth: u(LIMB_RANGE),
            torso_girth: u(TORSO_GIRTH_RANGE),
        }
    }

    /// (along, across) per bone of the kit, by its labels.
    fn per_bone(&self, labels: &[String]) -> Result<Vec<(f64, f64)>, KitError> {
        let is = |names: &[&str], sides: &[&str], label: &str| {
            names
                .iter()
                .any(|n| sides.iter().any(|s| format!("{n}{s}") == label))
        };
        let mut found = [false; 3];
        let scales = labels
            .iter()
            .map(|l| {
                if is(&HEAD, &[""], l) {
                    found[0] = true;
                    (self.head, self.head)
                } else if is(&ARM, &[".L", ".R"], l) {
                    found[1] = true;
                    (self.arm_length, self.arm_girth)
                } else if is(&LEG, &[".L", ".R"], l) {
                    found[2] = true;
                    (self.leg_length, self.leg_girth)
                } else if is(&TORSO, &[""], l) {
                    (1.0, self.torso_girth)
                } else {
                    (1.0, 1.0)
                }
            })
            .collect();
        if found.contains(&false) {
            return Err(KitError::invalid(
                "bone_labels",
                "no head, arm or leg bones: cannot stylize",
            ));
        }
        Ok(scales)
    }
}

impl Kit {
    /// `identity` with `proportions`, in `pose`.
    pub fn stylized_posed(
        &self,
        identity: usize,
        proportions: &Proportions,
        pose: PoseRef,
    ) -> Result<Mesh, KitError> {
        let scales = proportions.per_bone(self.bone_labels())?;
        let (rots, heads) = self.rest_bones(identity)?;
        let s: Vec<DMat3> = rots
            .iter()
            .zip(&scales)
            .map(|(r, &(along, across))| {
                *r * DMat3::from_diagonal(DVec3::new(across, along, across)) * r.transpose()
            })
            .collect();
        let parents = &self.rig().parents;
        let mut moved = heads.clone();
        for c in 0..heads.len() {
            if let Some(p) = parents[c] {
                moved[c] = moved[p] + s[p] * (heads[c] - heads[p]);
            }
        }
        let influences = self.influences();
        let rest = self.rest(identity)?.positions;
        let styled: Vec<Vec3> = rest
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let (a, b) = (
                    influences.offsets[i] as usize,
                    influences.offsets[i + 1] as usize,
                );
                let v = v.as_dvec3();
                (a..b)
                    .map(|k| {
                        let c = influences.bones[k] as usize;
                        (moved[c] + s[c] * (v - heads[c])) * f64::from(influences.weights[k])
                    })
                    .sum::<DVec3>()
                    .as_vec3()
            })
            .collect();
        let rig = IdentityRig::new(self.rig(), &rots, moved);
        let (rotvecs, translation) = self.pose_parameters(pose)?;
        let transforms = bone_transforms(self.rig(), &rig, rotvecs, translation);
        let mut mesh = self.rest(identity)?;
        mesh.positions = skin(&styled, influences, &transforms);
        Ok(mesh)
    }
}

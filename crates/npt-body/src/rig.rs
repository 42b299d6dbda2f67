//! The fit route's result as a skeleton: what a skinned file needs so that any player replays
//! `fit::reskin` by linear blend skinning.
//!
//! `reskin` unposes each identity point by the blend of its template vertex's skinning
//! transforms under the identity's fit, T_c = [G_c A_c | w_c - G_c A_c h_c] (`skinning.rs`'s
//! notation), and poses the unposed point by the blend of the pose fit's transforms on the
//! identity's own fitted skeleton. Posing a fixed point by a blend of transforms is linear blend
//! skinning, so with the unposed points as the bind pose, joint c's world frame
//! J_c = [G_c A_c | w_c] and its inverse bind matrix the translation by -h_c (J_c at rest is the
//! translation by h_c; J_c * IBM_c = T_c), a skin reproduces `reskin` exactly; the identity's own
//! fit as the joints' pose gives the identity back.

use glam::{DMat3, DVec3, Vec3};

use crate::fit::{BodyFit, FitError};
use crate::model::BodyModel;
use crate::skinning::IdentityRig;

/// A joint's world frame or a skinning transform: x -> rot x + trans.
pub type Frame = (DMat3, DVec3);

/// The identity's skeleton (its fitted shape's), its points unposed by its fit, and each point's
/// influences.
pub struct BodyRig {
    skeleton: IdentityRig,
    rest: Vec<Vec3>,
    influences: Vec<Vec<(u16, f32)>>,
}

impl BodyRig {
    /// The rig of `identity` (point i on template vertex `correspondence[i]`) under its fit.
    pub fn new(
        model: &BodyModel,
        identity: &[Vec3],
        correspondence: &[u32],
        identity_fit: &BodyFit,
    ) -> Result<Self, FitError> {
        if identity.len() != correspondence.len() {
            return Err(FitError::Length {
                points: identity.len(),
                correspondence: correspondence.len(),
            });
        }
        let count = model.vertex_count();
        if let Some((point, &vertex)) = correspondence
            .iter()
            .enumerate()
            .find(|(_, &v)| v as usize >= count)
        {
            return Err(FitError::Vertex {
                point,
                vertex,
                count,
            });
        }
        if let Some(i) = identity.iter().position(|p| !p.is_finite()) {
            return Err(FitError::NotFinite(i));
        }
        check_fit(model, identity_fit)?;
        let skeleton = model.skeleton(&identity_fit.shape);
        let from = transforms(model, &skeleton, identity_fit);
        let influences: Vec<Vec<(u16, f32)>> = correspondence
            .iter()
            .map(|&row| {
                model
                    .influences(row as usize)
                    .map(|(b, w)| (b as u16, w as f32))
                    .collect()
            })
            .collect();
        let rest = identity
            .iter()
            .zip(correspondence)
            .map(|(p, &row)| {
                let p = p.as_dvec3();
                let (m, t) = model
                    .influences(row as usize)
                    .fold((DMat3::ZERO, DVec3::ZERO), |(m, t), (b, w)| {
                        (m + from[b].0 * w, t + from[b].1 * w)
                    });
                // As `reskin` does: a blend of rotations that nearly cancel is not inverted; the
                // point is unposed by the blend of the inverse transforms, which is bounded.
                let rest = if m.determinant() > 0.05 {
                    m.inverse() * (p - t)
                } else {
                    model
                        .influences(row as usize)
                        .map(|(b, w)| from[b].0.transpose() * (p - from[b].1) * w)
                        .sum()
                };
                rest.as_vec3()
            })
            .collect();
        Ok(Self {
            skeleton,
            rest,
            influences,
        })
    }

    /// The identity's points unposed by its fit: the bind pose.
    pub fn rest(&self) -> &[Vec3] {
        &self.rest
    }

    /// The joints' rest positions h_c (the bind frames are the translations by them).
    pub fn heads(&self) -> &[DVec3] {
        &self.skeleton.heads
    }

    /// Each point's (bone, weight) pairs, its template vertex's.
    pub fn influences(&self) -> &[Vec<(u16, f32)>] {
        &self.influences
    }

    /// Every joint's world frame J_c = [G_c A_c | w_c] in `fit`'s pose on the identity's skeleton.
    pub fn joint_frames(&self, model: &BodyModel, fit: &BodyFit) -> Result<Vec<Frame>, FitError> {
        check_fit(model, fit)?;
        let chain = model.chain(&self.skeleton, &fit.rotations, fit.root);
        Ok((0..model.bone_count())
            .map(|c| (chain.g[c] * self.skeleton.a[c], chain.w[c]))
            .collect())
    }

    /// The bind pose posed by joint frames (as [`BodyRig::joint_frames`] gives them) through
    /// `influences` (per point, (bone, weight)): linear blend skinning, what a player computes.
    pub fn skin(&self, frames: &[Frame], influences: &[Vec<(u16, f32)>]) -> Vec<Vec3> {
        let heads = self.heads();
        self.rest
            .iter()
            .zip(influences)
            .map(|(p, inf)| {
                let p = p.as_dvec3();
                inf.iter()
                    .map(|&(b, w)| {
                        let (rot, trans) = frames[b as usize];
                        (rot * (p - heads[b as usize]) + trans) * f64::from(w)
                    })
                    .sum::<DVec3>()
                    .as_vec3()
            })
            .collect()
    }
}

fn transforms(model: &BodyModel, skeleton: &IdentityRig, fit: &BodyFit) -> Vec<Frame> {
    let chain = model.chain(skeleton, &fit.rotations, fit.root);
    (0..model.bone_count())
        .map(|c| chain.transform(skeleton, c))
        .collect()
}

fn check_fit(model: &BodyModel, fit: &BodyFit) -> Result<(), FitError> {
    if fit.rotations.len() != model.bone_count() || fit.shape.len() != model.shape_count() {
        return Err(FitError::FitShape {
            expected: model.bone_count(),
            shape: model.shape_count(),
        });
    }
    Ok(())
}

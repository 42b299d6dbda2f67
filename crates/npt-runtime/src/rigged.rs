//! Rigged output of the fit route: the identity with its fitted skeleton, its skinning weights and
//! the pose source's frames as joint rotations, for a skinned glTF
//! (`npt_mesh::gltf::skinned_to_gltf_bytes`) instead of one morph target per frame.
//!
//! The fits live in the network frame (Z up, metres, centred, facing its front); the file wants
//! the identity's own frame and the output's axes. That map F(x) = A x + c is a similarity
//! (placement: quarter turns, up axis, uniform scale, offset; output axes: a rotation), A = s R.
//! Joint c's world frame in the network frame is J_c = [M_c | w_c] (`npt_body::BodyRig`), bind
//! frame the translation by h_c; in the file it is [R M_c R^T | F(w_c)], bind frame the
//! translation by F(h_c), so that skinning the file's bind pose F(rest) gives F of the network
//! frame's skinning: the transfer's result in the file's frame. Locally a joint turns by
//! R M_p^T M_c R^T under its parent p and sits at the constant offset F(h_c) - F(h_p); only the
//! root moves.

use crate::fit_route::FitTransfer;
use glam::{DMat3, DQuat, DVec3, Mat4, Vec3};
use npt_body::{BodyFit, FitError, Frame};
use npt_mesh::gltf::{Joint, JointAnimation, Skin};

#[derive(Debug, thiserror::Error)]
pub enum RiggedError {
    #[error(transparent)]
    Fit(#[from] FitError),
    #[error("{fits} pose fits for {times} frame times")]
    Frames { fits: usize, times: usize },
    #[error("the map into the output's frame is not a rotation and a uniform scale ({0})")]
    NotSimilar(String),
}

/// What a skinned file of the fit route's result holds, in the output file's frame.
pub struct Rigged {
    /// The bind pose: the identity's points unposed by its fit.
    pub rest: Vec<Vec3>,
    pub skin: Skin,
    pub animation: JointAnimation,
}

/// An affine map x -> s R x + c from the images of the origin and the axes.
struct Similarity {
    rot: DMat3,
    scale: f64,
    offset: DVec3,
}

impl Similarity {
    fn of(map: &dyn Fn(&[Vec3]) -> Vec<Vec3>) -> Result<Self, RiggedError> {
        let pts = map(&[Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z]);
        let [o, x, y, z] = pts.as_slice() else {
            return Err(RiggedError::NotSimilar("the map lost points".into()));
        };
        let (o, x, y, z) = (o.as_dvec3(), x.as_dvec3(), y.as_dvec3(), z.as_dvec3());
        let a = DMat3::from_cols(x - o, y - o, z - o);
        let det = a.determinant();
        if !(det > 0.0 && det.is_finite()) {
            return Err(RiggedError::NotSimilar(format!("determinant {det}")));
        }
        let scale = det.cbrt();
        let rot = a / scale;
        let off = (rot.transpose() * rot - DMat3::IDENTITY)
            .to_cols_array()
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        if off > 1e-4 {
            return Err(RiggedError::NotSimilar(format!(
                "R^T R differs from I by {off}"
            )));
        }
        Ok(Self {
            rot,
            scale,
            offset: o,
        })
    }

    fn point(&self, p: DVec3) -> DVec3 {
        self.rot * p * self.scale + self.offset
    }

    /// A joint frame's rotation seen in the output frame.
    fn turn(&self, m: DMat3) -> DMat3 {
        self.rot * m * self.rot.transpose()
    }
}

fn quat(m: DMat3) -> glam::Quat {
    DQuat::from_mat3(&m).normalize().as_quat()
}

/// The rigged form of `fits` (one per frame at `times`, as the fit route made them with
/// `fitted`'s identity fit): the joints are posed by the identity's own fit where no animation
/// plays, so the file shows the identity as given. `to_output` maps points of the identity's
/// frame into the output file's (its axes). `max_influences` per vertex are written (the kit's
/// skin has up to 9; players such as three.js read 4).
pub fn rigged(
    fitted: &FitTransfer,
    fits: &[BodyFit],
    times: &[f32],
    name: &str,
    max_influences: usize,
    to_output: &dyn Fn(Vec<Vec3>) -> Vec<Vec3>,
) -> Result<Rigged, RiggedError> {
    if fits.len() != times.len() || fits.is_empty() {
        return Err(RiggedError::Frames {
            fits: fits.len(),
            times: times.len(),
        });
    }
    let place = fitted.placement();
    let map = |p: &[Vec3]| to_output(place.from_network(p));
    let f = Similarity::of(&map)?;
    let model = fitted.model();
    let rig = fitted.rig()?;
    let heads: Vec<DVec3> = rig.heads().iter().map(|h| f.point(*h)).collect();
    let parents = model.parents();
    // Local rotation and translation of every joint for one set of world frames.
    let locals = |frames: &[Frame]| -> (Vec<glam::Quat>, Vec<Vec3>) {
        (0..frames.len())
            .map(|c| match parents[c] {
                Some(p) => (
                    quat(f.turn(frames[p].0.transpose() * frames[c].0)),
                    (heads[c] - heads[p]).as_vec3(),
                ),
                None => (quat(f.turn(frames[c].0)), f.point(frames[c].1).as_vec3()),
            })
            .unzip()
    };
    let (rest_rot, rest_trans) = locals(&rig.joint_frames(model, &fitted.identity_fit().fit)?);
    let labels = model.bone_labels();
    let joints = (0..model.bone_count())
        .map(|c| Joint {
            name: labels
                .get(c)
                .cloned()
                .unwrap_or_else(|| format!("bone_{c}")),
            parent: parents[c],
            translation: rest_trans[c],
            rotation: rest_rot[c],
            inverse_bind: Mat4::from_translation(-heads[c].as_vec3()),
        })
        .collect();
    let mut rotations = Vec::with_capacity(fits.len());
    let mut translations = Vec::with_capacity(fits.len());
    for fit in fits {
        let (r, t) = locals(&rig.joint_frames(model, fit)?);
        rotations.push(r);
        translations.push(t);
    }
    Ok(Rigged {
        rest: map(rig.rest()),
        skin: Skin {
            joints,
            influences: rig.influences().to_vec(),
            max_influences,
        },
        animation: JointAnimation {
            name: name.to_string(),
            times: times.to_vec(),
            rotations,
            translations,
        },
    })
}

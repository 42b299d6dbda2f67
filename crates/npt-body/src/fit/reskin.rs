//! Transfer by re-skinning: the identity unposed by its own fit and posed by another fit's rotations
//! on the identity's own fitted skeleton.

use glam::{DMat3, DVec3, Vec3};

use super::types::{transforms, BodyFit};
use super::{check_input, FitError};
use crate::model::BodyModel;

/// The identity's points in the pose of `pose_fit`. Each point takes the skinning weights of its
/// template vertex (`correspondence`) and keeps its own offset from the model: it is moved back to
/// rest by the inverse of its blended transform under `identity_fit`, then posed with the pose fit's
/// rotations and root on the identity's skeleton (the identity's fitted shape).
pub fn reskin(
    model: &BodyModel,
    identity: &[Vec3],
    correspondence: &[u32],
    identity_fit: &BodyFit,
    pose_fit: &BodyFit,
) -> Result<Vec<Vec3>, FitError> {
    check_input(model, identity, correspondence)?;
    check_fit(model, identity_fit)?;
    check_fit(model, pose_fit)?;
    let skeleton = model.skeleton(&identity_fit.shape);
    let from = transforms(
        &skeleton,
        &model.chain(&skeleton, &identity_fit.rotations, identity_fit.root),
    );
    let to = transforms(
        &skeleton,
        &model.chain(&skeleton, &pose_fit.rotations, pose_fit.root),
    );
    let blend = |tf: &[(DMat3, DVec3)], row: u32| {
        model
            .influences(row as usize)
            .fold((DMat3::ZERO, DVec3::ZERO), |(m, t), (b, w)| {
                (m + tf[b].0 * w, t + tf[b].1 * w)
            })
    };
    Ok(identity
        .iter()
        .zip(correspondence)
        .map(|(p, &row)| {
            let (m, t) = blend(&from, row);
            let (m2, t2) = blend(&to, row);
            // A blend of rotations is invertible unless they nearly cancel (bones more than ~150
            // degrees apart, a fit gone wrong on a small bone): such a point is unposed by the blend
            // of the inverse transforms instead, which is bounded.
            let rest = if m.determinant() > 0.05 {
                m.inverse() * (p.as_dvec3() - t)
            } else {
                model
                    .influences(row as usize)
                    .map(|(b, w)| from[b].0.transpose() * (p.as_dvec3() - from[b].1) * w)
                    .sum()
            };
            (m2 * rest + t2).as_vec3()
        })
        .collect())
}

/// The whole template posed by a fit (shape, rotations, root), in template order.
pub fn model_points(model: &BodyModel, fit: &BodyFit) -> Result<Vec<Vec3>, FitError> {
    check_fit(model, fit)?;
    model
        .posed(&fit.shape, &fit.rotations, fit.root)
        .map_err(|_| FitError::FitShape {
            expected: model.bone_count(),
            shape: model.shape_count(),
        })
}

pub(super) fn check_fit(model: &BodyModel, fit: &BodyFit) -> Result<(), FitError> {
    if fit.rotations.len() != model.bone_count() || fit.shape.len() != model.shape_count() {
        return Err(FitError::FitShape {
            expected: model.bone_count(),
            shape: model.shape_count(),
        });
    }
    Ok(())
}

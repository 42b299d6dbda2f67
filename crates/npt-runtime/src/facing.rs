//! How the pipeline settles `auto` facings, one function per route, so that every caller (the
//! pipeline, `npt eval`'s rows) decides them the same way.

use glam::Vec3;
use npt_core::correspondence::pose_facing_by_order;
use npt_core::facing::detect_facing;
use npt_core::transfer::TransferOptions;
use npt_core::{Backend, BackendError};
use npt_geom::facing::{facing_from_shape, Facing, FacingChoice};

/// The facings a route settled on, and why one stayed doubtful (for the report line).
#[derive(Debug, Clone, PartialEq)]
pub struct Facings {
    pub identity: Facing,
    pub pose: Facing,
    pub doubt: Option<String>,
}

impl Facings {
    /// `opts` with these facings.
    pub fn apply(&self, opts: &TransferOptions) -> TransferOptions {
        TransferOptions {
            identity_facing: self.identity,
            pose_facing: self.pose,
            ..*opts
        }
    }
}

/// A side's choice with an `auto` one read from the body's shape where it says (a standing body
/// faces where its feet point); still `Auto` where the shape leaves it open.
pub fn by_shape(
    choice: FacingChoice,
    points: &[Vec3],
    triangles: &[[u32; 3]],
    opts_up: npt_mesh::UpAxis,
) -> FacingChoice {
    match choice {
        FacingChoice::Auto => facing_from_shape(points, triangles, opts_up)
            .map_or(FacingChoice::Auto, |s| FacingChoice::Fixed(s.facing)),
        given => given,
    }
}

/// The network route's facings (also the learned and best-fit routes'): from the shape first,
/// then, for a side the shape leaves open, by the network's plausibility ([`detect_facing`]).
/// `pose` is a source's first frame; `pose_triangles` may be empty (no shape judgement).
#[allow(clippy::too_many_arguments)]
pub fn network_facings(
    backend: &mut dyn Backend,
    identity: &[Vec3],
    triangles: &[[u32; 3]],
    identity_choice: FacingChoice,
    pose: &[Vec3],
    pose_triangles: &[[u32; 3]],
    pose_choice: FacingChoice,
    opts: &TransferOptions,
) -> Result<Facings, BackendError> {
    let identity_choice = by_shape(identity_choice, identity, triangles, opts.identity_up);
    let pose_choice = by_shape(pose_choice, pose, pose_triangles, opts.pose_up);
    if let (FacingChoice::Fixed(identity), FacingChoice::Fixed(pose)) =
        (identity_choice, pose_choice)
    {
        return Ok(Facings {
            identity,
            pose,
            doubt: None,
        });
    }
    let found = detect_facing(
        backend,
        identity,
        triangles,
        pose,
        opts,
        identity_choice,
        pose_choice,
    )?;
    let rivals: Vec<String> = [
        ("identity", found.identity, found.identity_rival),
        ("pose", found.pose, found.pose_rival),
    ]
    .into_iter()
    .filter_map(|(side, kept, rival)| {
        rival.map(|r| {
            format!("the {side} scored better turned to {r} (kept {kept}; --{side}-facing {r} takes it)")
        })
    })
    .collect();
    let doubt = (!rivals.is_empty()).then(|| {
        format!(
            "facing doubtful: {}, by less than the margin that turns a body",
            rivals.join("; ")
        )
    });
    Ok(Facings {
        identity: found.identity,
        pose: found.pose,
        doubt,
    })
}

/// The vertex-order route's facings (two bodies of one template): the identity's from its shape
/// (else the convention), the pose's from its shape, else the quarter turn of a robust fit through
/// the shared vertex order ([`pose_facing_by_order`]: torso-led, so two different poses are not
/// turned by their limbs, and a body that is itself yawed keeps its yaw). Where that fit names no
/// quarter turn the pose keeps the identity's facing and `doubt` says so.
pub fn order_facings(
    identity: &[Vec3],
    triangles: &[[u32; 3]],
    identity_choice: FacingChoice,
    pose: &[Vec3],
    pose_choice: FacingChoice,
    opts: &TransferOptions,
) -> Facings {
    let identity_facing = by_shape(identity_choice, identity, triangles, opts.identity_up)
        .known()
        .unwrap_or_default();
    let placed = TransferOptions {
        identity_facing,
        ..*opts
    };
    let (pose_facing, doubt) = match by_shape(pose_choice, pose, triangles, opts.pose_up) {
        FacingChoice::Fixed(f) => (f, None),
        FacingChoice::Auto => {
            let found = pose_facing_by_order(identity, pose, triangles, &placed);
            (found.facing, found.doubt())
        }
    };
    Facings {
        identity: identity_facing,
        pose: pose_facing,
        doubt,
    }
}

//! Pose transfer in the meshes' own frames: bring each mesh into the network's frame (Z up, metres,
//! bounding-box centred: how the training data looks), run, map results back into the identity's
//! frame and units.

use crate::backend::{Backend, BackendError};
use glam::Vec3;
use npt_geom::facing::{quarter_turns, Facing};
use npt_mesh::bounds::bounds;
use npt_mesh::UpAxis;
use npt_mesh::Welded;

/// Height of the training bodies (metres), what `ScaleMode::Fit` scales to.
pub const TRAINING_HEIGHT: f32 = 1.7;
/// Heights `ScaleMode::Auto` accepts as metres; outside it the mesh is scaled to the training height.
pub const PLAUSIBLE_HEIGHT: std::ops::RangeInclusive<f32> = 0.5..=3.0;

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum ScaleMode {
    /// Meshes whose height is outside 0.5-3 units (centimetres, millimetres, inches) are scaled to
    /// the training height; others are taken as metres.
    #[default]
    Auto,
    /// Always scale each mesh to the training height (1.7 m).
    Fit,
    /// Never scale.
    None,
    /// Multiply coordinates by this factor (e.g. 0.01 for centimetres).
    Factor(f32),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransferOptions {
    pub identity_up: UpAxis,
    pub pose_up: UpAxis,
    /// Which way each body faces in its file (see [`Facing`]); both are turned to the network's front.
    pub identity_facing: Facing,
    pub pose_facing: Facing,
    pub scale: ScaleMode,
    /// Merge vertices at identical positions before the network (see [`Welded`]).
    pub weld: bool,
}

impl Default for TransferOptions {
    fn default() -> Self {
        Self {
            identity_up: UpAxis::Z,
            pose_up: UpAxis::Z,
            identity_facing: Facing::PlusZ,
            pose_facing: Facing::PlusZ,
            scale: ScaleMode::Auto,
            weld: true,
        }
    }
}

impl TransferOptions {
    /// The reference's protocol exactly: bounding-box centring only (no rotation, scale or welding).
    /// What `npt eval` uses, so benchmark numbers compare with the paper's.
    pub fn reference() -> Self {
        Self {
            identity_up: UpAxis::Z,
            pose_up: UpAxis::Z,
            identity_facing: Facing::PlusZ,
            pose_facing: Facing::PlusZ,
            scale: ScaleMode::None,
            weld: false,
        }
    }
}

/// How one mesh was moved into the network frame: p_net = turn(up(p - centre)) * scale, where
/// `turn` is `turns` counter-clockwise quarter turns about the network's up axis (the facing).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    pub up: UpAxis,
    pub turns: u8,
    pub center: Vec3,
    pub scale: f32,
}

impl Placement {
    pub fn new(points: &[Vec3], up: UpAxis, mode: ScaleMode) -> Self {
        let (lo, hi) = bounds(points);
        let center = (lo + hi) * 0.5;
        let height = (up.to_network(hi - lo)).z.abs();
        let fit = if height > 0.0 {
            TRAINING_HEIGHT / height
        } else {
            1.0
        };
        let scale = match mode {
            ScaleMode::Auto if !PLAUSIBLE_HEIGHT.contains(&height) => fit,
            ScaleMode::Auto | ScaleMode::None => 1.0,
            ScaleMode::Fit => fit,
            ScaleMode::Factor(f) => f,
        };
        Self {
            up,
            turns: 0,
            center,
            scale,
        }
    }

    /// The same placement, also turning a body that faces `facing` to the network's front.
    pub fn facing(self, facing: Facing) -> Self {
        Self {
            turns: facing.turns(),
            ..self
        }
    }

    pub fn to_network(&self, points: &[Vec3]) -> Vec<Vec3> {
        points
            .iter()
            .map(|&p| quarter_turns(self.up.to_network(p - self.center), self.turns) * self.scale)
            .collect()
    }

    pub fn from_network(&self, points: &[Vec3]) -> Vec<Vec3> {
        points
            .iter()
            .map(|&p| {
                self.up
                    .from_network(quarter_turns(p / self.scale, 4 - self.turns % 4))
                    + self.center
            })
            .collect()
    }
}

/// Transfers every pose onto `identity` with the default options (Z up, auto scale, welding).
pub fn transfer(
    backend: &mut dyn Backend,
    identity: &[Vec3],
    poses: &[&[Vec3]],
) -> Result<Vec<Vec<Vec3>>, BackendError> {
    transfer_with(backend, identity, poses, &TransferOptions::default())
}

/// Transfers every pose onto `identity`; results are in the identity's frame and vertex order.
pub fn transfer_with(
    backend: &mut dyn Backend,
    identity: &[Vec3],
    poses: &[&[Vec3]],
    opts: &TransferOptions,
) -> Result<Vec<Vec<Vec3>>, BackendError> {
    let place = Placement::new(identity, opts.identity_up, opts.scale).facing(opts.identity_facing);
    let id_weld = opts.weld.then(|| Welded::new(identity));
    let id_points = id_weld.as_ref().map_or(identity, |w| w.points.as_slice());
    let id_net = finite_in_network(place.to_network(id_points), "identity")?;
    let pose_net: Vec<Vec<Vec3>> = poses
        .iter()
        .map(|p| {
            let pw = opts.weld.then(|| Welded::new(p));
            let pts = pw.as_ref().map_or(*p, |w| w.points.as_slice());
            finite_in_network(
                Placement::new(pts, opts.pose_up, opts.scale)
                    .facing(opts.pose_facing)
                    .to_network(pts),
                "pose",
            )
        })
        .collect::<Result<_, _>>()?;
    // Welding may leave poses of one batch with different counts: run those one by one.
    let same = pose_net.windows(2).all(|w| w[0].len() == w[1].len());
    let out: Vec<Vec<Vec3>> = if same {
        let refs: Vec<&[Vec3]> = pose_net.iter().map(Vec::as_slice).collect();
        backend.forward(&id_net, &refs)?
    } else {
        let mut all = Vec::with_capacity(pose_net.len());
        for p in &pose_net {
            all.extend(backend.forward(&id_net, &[p.as_slice()])?);
        }
        all
    };
    out.into_iter()
        .map(|m| {
            let back = place.from_network(&m);
            if back.iter().any(|p| !p.is_finite()) {
                return Err(BackendError::Input(
                    "the result has non-finite coordinates in the identity's frame \
                     (are its coordinates near the floating-point limit?)"
                        .into(),
                ));
            }
            Ok(match &id_weld {
                Some(w) => w.unweld(&back),
                None => back,
            })
        })
        .collect()
}

/// Coordinates far beyond any body (near `f32::MAX`) overflow the bounding box (its size becomes
/// infinite and the auto scale 0, collapsing the mesh to a point) or the scaled points; such a mesh
/// is an input error, not a result of infinities or zeros.
pub(crate) fn finite_in_network(points: Vec<Vec3>, what: &str) -> Result<Vec<Vec3>, BackendError> {
    let (lo, hi) = bounds(&points);
    let size = hi - lo;
    if size.is_finite() && size.max_element() > 0.0 && points.iter().all(|p| p.is_finite()) {
        Ok(points)
    } else {
        Err(BackendError::Input(format!(
            "the {what} mesh overflows when centred and scaled (coordinates near the \
             floating-point limit?)"
        )))
    }
}

/// `identity` with a result's `positions` (in the identity's frame, up axis `up`), ready to write
/// to `output`: glTF files are Y up whatever the identity's axes, OBJ files keep them; normals are
/// recomputed so viewers and DCC tools shade it right away. Faces, UVs and materials are the
/// identity's. The one place `npt transfer` and the viewer's export make a result mesh.
pub fn output_mesh(
    identity: &npt_mesh::Mesh,
    mut positions: Vec<Vec3>,
    up: UpAxis,
    output: &std::path::Path,
) -> npt_mesh::Mesh {
    up.points_for_output(&mut positions, output);
    let mut m = identity.with_positions(positions);
    m.normals = Some(m.compute_normals());
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use npt_mesh::bounds::bbox_center;

    #[test]
    fn coordinates_near_the_float_limit_are_an_error_not_infinities() {
        let cfg = crate::testing::parity::awkward(crate::Variant::MaxPool);
        let mut be = crate::reference::CpuReference::new(crate::Network::random(cfg, 1));
        let body = crate::resample::body_cloud(64, 3);
        let mut huge = body.clone();
        huge[0] = Vec3::splat(f32::MAX * 0.9);
        huge[1] = Vec3::splat(-f32::MAX * 0.9);
        for (id, pose) in [(&huge, &body), (&body, &huge)] {
            let err = transfer(&mut be, id, &[pose.as_slice()]).unwrap_err();
            assert!(err.to_string().contains("floating-point limit"), "{err}");
        }
        let ok = transfer(&mut be, &body, &[body.as_slice()]).unwrap();
        assert!(ok[0].iter().all(|p| p.is_finite()));
    }

    #[test]
    fn placement_round_trips_and_rotates_y_up_to_z_up() {
        let pts = vec![Vec3::new(0.0, 0.0, 0.0), Vec3::new(40.0, 170.0, 20.0)];
        let p = Placement::new(&pts, UpAxis::Y, ScaleMode::Auto);
        assert!(
            (p.scale - 0.01).abs() < 1e-6,
            "170 cm tall: scaled to 1.7 m"
        );
        let net = p.to_network(&pts);
        let (lo, hi) = bounds(&net);
        assert!(
            ((hi - lo).z - 1.7).abs() < 1e-5,
            "height lands on the network's Z axis"
        );
        assert!((bbox_center(&net)).length() < 1e-6);
        for (a, b) in p.from_network(&net).iter().zip(&pts) {
            assert!((*a - *b).length() < 1e-4);
        }
        let metres = Placement::new(
            &[Vec3::ZERO, Vec3::new(0.3, 0.2, 1.8)],
            UpAxis::Z,
            ScaleMode::Auto,
        );
        assert_eq!(metres.scale, 1.0);
        let none = Placement::new(&pts, UpAxis::Y, ScaleMode::None);
        assert_eq!(none.scale, 1.0);
    }
}

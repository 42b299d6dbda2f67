//! The fit route: the body model (`npt_body::model`) fitted to the identity and to each pose
//! frame in the network's frame (Z up, metres, facing its front), and the identity re-skinned into
//! the frame's fitted rotations on its own fitted skeleton (`npt_body::reskin`; docs/FIT.md).
//! A body of the model's template starts from its vertex order (exact); any other mesh from the
//! correspondence network's canonical coordinates, then closest-point re-matching rounds
//! (`npt_body::fit_body_surface`). An animation's frames after its first start from the frame
//! before (they share their vertices): fewer iterations, and a fit that stays on its track.

use glam::Vec3;
use npt_body::fit::matching::rows_from_canonical;
use npt_body::{
    fit_body_surface, reskin, BodyFit, BodyModel, BodyRig, FitError, FitOptions, Kit, ModelError,
    SurfaceFit, SurfaceOptions, SurfaceStart,
};
use npt_core::transfer::{Placement, TransferOptions};
use std::sync::Arc;

/// A fit whose RMS residual (metres) is above this is not trusted, and the source goes the
/// vertex-order route instead. Fits of kit bodies in template order leave 0.4 mm; a template order
/// moved by a smooth 2 cm field leaves 14 mm and a PMD x1e-4 of 1.6 (docs/FIT.md), so 1 cm keeps
/// every clean fit and none that has lost its way.
pub const TRUSTED_RESIDUAL: f64 = 0.01;

/// Shape components of the model the apps build (docs/FIT.md: K by held-out reconstruction).
pub const COMPONENTS: usize = 20;

/// The body model the apps (and `npt eval`) fit: [`COMPONENTS`] components from the kit's
/// training identities.
pub fn body_model(kit: &Kit) -> Result<BodyModel, ModelError> {
    BodyModel::build(kit, COMPONENTS)
}

/// Where a mesh's fit starts.
#[derive(Debug, Clone, Copy)]
pub enum FitStart<'a> {
    /// A body of the model's template: its vertex order is the correspondence, exactly.
    TemplateOrder,
    /// The correspondence network's canonical coordinates of the mesh, placed as the fit places
    /// it (`Placement` with the transfer options' up axis, scale and facing).
    Canonical(&'a [Vec3]),
}

/// The identity fitted once, for every pose frame after it.
pub struct FitTransfer {
    model: Arc<BodyModel>,
    options: FitOptions,
    surface: SurfaceOptions,
    identity_net: Vec<Vec3>,
    identity_place: Placement,
    identity_fit: SurfaceFit,
}

impl FitTransfer {
    /// Fits the model to `identity` (with its `triangles`) placed as `opts` says.
    pub fn new(
        model: Arc<BodyModel>,
        identity: &[Vec3],
        triangles: &[[u32; 3]],
        start: FitStart<'_>,
        opts: &TransferOptions,
    ) -> Result<Self, FitError> {
        let identity_place =
            Placement::new(identity, opts.identity_up, opts.scale).facing(opts.identity_facing);
        let identity_net = identity_place.to_network(identity);
        let options = FitOptions::default();
        let surface = SurfaceOptions::default();
        let identity_fit = fit_mesh(
            &model,
            &identity_net,
            triangles,
            start,
            None,
            &options,
            &surface,
        )?;
        Ok(Self {
            model,
            options,
            surface,
            identity_net,
            identity_place,
            identity_fit,
        })
    }

    /// Whether the identity was fitted placed as `opts` places it (its up axis, scale and
    /// facing): a later source that places it otherwise needs a fit of its own.
    pub fn placed_as(&self, identity: &[Vec3], opts: &TransferOptions) -> bool {
        Placement::new(identity, opts.identity_up, opts.scale).facing(opts.identity_facing)
            == self.identity_place
    }

    /// RMS residual (metres) of the identity's fit.
    pub fn identity_residual(&self) -> f64 {
        self.identity_fit.fit.rms
    }

    /// The identity's fit and each of its vertices' template row.
    pub fn identity_fit(&self) -> &SurfaceFit {
        &self.identity_fit
    }

    /// The body model fitted.
    pub fn model(&self) -> &Arc<BodyModel> {
        &self.model
    }

    /// Fits one pose frame (placed as `opts` says): from `start` for a source's first frame, from
    /// `previous` (the fit of the frame before, whose vertices this frame shares) otherwise.
    pub fn fit_pose(
        &self,
        pose: &[Vec3],
        triangles: &[[u32; 3]],
        start: FitStart<'_>,
        previous: Option<&SurfaceFit>,
        opts: &TransferOptions,
    ) -> Result<SurfaceFit, FitError> {
        let pose_net = Placement::new(pose, opts.pose_up, opts.scale)
            .facing(opts.pose_facing)
            .to_network(pose);
        fit_mesh(
            &self.model,
            &pose_net,
            triangles,
            start,
            previous,
            &self.options,
            &self.surface,
        )
    }

    /// The identity re-skinned into a pose fit, in the identity's own frame.
    pub fn reskin(&self, pose_fit: &BodyFit) -> Result<Vec<Vec3>, FitError> {
        let out = reskin(
            &self.model,
            &self.identity_net,
            &self.identity_fit.rows,
            &self.identity_fit.fit,
            pose_fit,
        )?;
        Ok(self.identity_place.from_network(&out))
    }

    /// The identity in the pose of one frame (placed as `opts` says), in the identity's frame,
    /// and the frame's fit.
    pub fn transfer(
        &self,
        pose: &[Vec3],
        triangles: &[[u32; 3]],
        start: FitStart<'_>,
        previous: Option<&SurfaceFit>,
        opts: &TransferOptions,
    ) -> Result<(Vec<Vec3>, SurfaceFit), FitError> {
        let fit = self.fit_pose(pose, triangles, start, previous, opts)?;
        Ok((self.reskin(&fit.fit)?, fit))
    }

    /// How the identity was placed in the network frame (where the fits live).
    pub fn placement(&self) -> Placement {
        self.identity_place
    }

    /// The identity's skeleton, its points unposed by its fit and their skinning weights
    /// (network frame): what rigged output is made of.
    pub fn rig(&self) -> Result<BodyRig, FitError> {
        BodyRig::new(
            &self.model,
            &self.identity_net,
            &self.identity_fit.rows,
            &self.identity_fit.fit,
        )
    }
}

/// One mesh (in the network's frame) fitted: in template order exactly, or from canonical
/// coordinates with closest-point rounds; warm from `previous` when given.
fn fit_mesh(
    model: &BodyModel,
    points: &[Vec3],
    triangles: &[[u32; 3]],
    start: FitStart<'_>,
    previous: Option<&SurfaceFit>,
    options: &FitOptions,
    surface: &SurfaceOptions,
) -> Result<SurfaceFit, FitError> {
    match (start, previous) {
        (FitStart::TemplateOrder, previous) => {
            let order: Vec<u32> = (0..points.len() as u32).collect();
            let start = match previous {
                Some(p) => SurfaceStart::Warm {
                    fit: &p.fit,
                    rows: &order,
                    canonical: None,
                },
                None => SurfaceStart::Rows {
                    rows: &order,
                    distance: None,
                    canonical: None,
                },
            };
            // The vertex order is exact: no re-matching.
            let exact = SurfaceOptions {
                rounds: 0,
                ..surface.clone()
            };
            fit_body_surface(model, points, triangles, start, options, &exact)
        }
        (FitStart::Canonical(canonical), Some(p)) => {
            // The frame before already re-matched these vertices: one round follows the motion.
            let warm = SurfaceOptions {
                rounds: 1,
                ..surface.clone()
            };
            let start = SurfaceStart::Warm {
                fit: &p.fit,
                rows: &p.rows,
                canonical: Some(canonical),
            };
            fit_body_surface(model, points, triangles, start, options, &warm)
        }
        (FitStart::Canonical(canonical), None) => {
            if canonical.len() != points.len() {
                return Err(FitError::Length {
                    points: points.len(),
                    correspondence: canonical.len(),
                });
            }
            let (rows, distance) = rows_from_canonical(model, canonical)?;
            let start = SurfaceStart::Rows {
                rows: &rows,
                distance: Some(&distance),
                canonical: Some(canonical),
            };
            fit_body_surface(model, points, triangles, start, options, surface)
        }
    }
}

/// Whether meshes of `vertices` vertices and `triangles` are bodies of the model's template.
pub fn is_template(model: &BodyModel, vertices: usize, triangles: &[[u32; 3]]) -> bool {
    model.vertex_count() == vertices && model.triangles() == triangles
}

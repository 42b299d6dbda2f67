//! The fit route: the body model (`npt_body::model`) fitted to the identity and to each pose
//! frame in the network's frame (Z up, metres, facing its front), and the identity re-skinned into
//! the frame's fitted rotations on its own fitted skeleton (`npt_body::reskin`; docs/FIT.md).
//! Bodies of the model's template only (their vertex order is the correspondence) until the fit
//! starts from the correspondence network.

use glam::Vec3;
use npt_body::{
    fit_body, reskin, BodyFit, BodyModel, BodyRig, FitError, FitOptions, Kit, ModelError,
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

/// The identity fitted once, for every pose frame after it.
pub struct FitTransfer {
    model: Arc<BodyModel>,
    options: FitOptions,
    order: Vec<u32>,
    identity_net: Vec<Vec3>,
    identity_place: Placement,
    identity_fit: BodyFit,
}

impl FitTransfer {
    /// Fits the model to `identity` placed as `opts` says.
    pub fn new(
        model: Arc<BodyModel>,
        identity: &[Vec3],
        opts: &TransferOptions,
    ) -> Result<Self, FitError> {
        let identity_place =
            Placement::new(identity, opts.identity_up, opts.scale).facing(opts.identity_facing);
        let identity_net = identity_place.to_network(identity);
        let order: Vec<u32> = (0..identity.len() as u32).collect();
        let options = FitOptions::default();
        let identity_fit = fit_body(&model, &identity_net, &order, &options)?;
        Ok(Self {
            model,
            options,
            order,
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
        self.identity_fit.rms
    }

    /// The identity in the pose of `pose` (placed as `opts` says), in the identity's frame, and the
    /// pose fit's RMS residual (metres).
    pub fn transfer(
        &self,
        pose: &[Vec3],
        opts: &TransferOptions,
    ) -> Result<(Vec<Vec3>, f64), FitError> {
        self.transfer_fitted(pose, opts)
            .map(|(out, fit)| (out, fit.rms))
    }

    /// [`FitTransfer::transfer`] with the pose's whole fit (network frame), which rigged output
    /// turns into joint rotations ([`crate::rigged`]).
    pub fn transfer_fitted(
        &self,
        pose: &[Vec3],
        opts: &TransferOptions,
    ) -> Result<(Vec<Vec3>, BodyFit), FitError> {
        let pose_net = Placement::new(pose, opts.pose_up, opts.scale)
            .facing(opts.pose_facing)
            .to_network(pose);
        let pose_fit = fit_body(&self.model, &pose_net, &self.order, &self.options)?;
        let out = reskin(
            &self.model,
            &self.identity_net,
            &self.order,
            &self.identity_fit,
            &pose_fit,
        )?;
        Ok((self.identity_place.from_network(&out), pose_fit))
    }

    /// The model fitted.
    pub fn model(&self) -> &BodyModel {
        &self.model
    }

    /// The identity's fit, in the network frame.
    pub fn identity_fit(&self) -> &BodyFit {
        &self.identity_fit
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
            &self.order,
            &self.identity_fit,
        )
    }
}

/// Whether meshes of `vertices` vertices and `triangles` are bodies of the model's template.
pub fn is_template(model: &BodyModel, vertices: usize, triangles: &[[u32; 3]]) -> bool {
    model.vertex_count() == vertices && model.triangles() == triangles
}

//! What the fit's stages share: its settings, its result, the model's state during a fit, and
//! posing the model's points (the fitter in `fit.rs`, the solver in `lm.rs`, the transfer in
//! `reskin.rs` all read them).

use glam::{DMat3, DQuat, DVec3, Vec3};

use crate::model::BodyModel;
use crate::skinning::{Chain, IdentityRig};

/// The fitter's settings; `Default` is what the measurements in `docs/FIT.md` use.
#[derive(Debug, Clone)]
pub struct FitOptions {
    /// Points the Levenberg-Marquardt iterations use (a random subset when the mesh has more).
    pub samples: usize,
    pub iterations: usize,
    /// Huber threshold on a point's distance (metres).
    pub huber: f64,
    /// Weight of 0.5 |beta|^2 (squared metres per unit coefficient, beside the data's squared metres).
    pub shape_prior: f64,
    /// Weight of 0.5 |log D_c|^2 for every bone but the root (squared metres per squared radian).
    pub pose_prior: f64,
    /// Weight of 0.5 (r_c - mean_c)^T P_c (r_c - mean_c) for every bone but the root, r_c = log D_c,
    /// mean and precision P_c from the `train_ext` poses (`BodyModel::pose_prior`); 0 turns it off.
    pub learned_pose_prior: f64,
    /// When the first pass's RMS residual (metres) is below this, a second pass runs with the
    /// priors scaled by (residual / this)^2; 0 turns the second pass off.
    pub prior_residual: f64,
    /// A bone's rotation is fitted when its skin weights over the samples add up to at least this;
    /// the others keep the initial pose's rotation.
    pub active_mass: f64,
    /// A bone gets its own initial rigid fit when its skin weights over all points add up to this;
    /// the others start turned like their parent.
    pub init_mass: f64,
    pub seed: u64,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            samples: 1500,
            iterations: 30,
            huber: 0.05,
            shape_prior: 1e-3,
            pose_prior: 0.0,
            prior_residual: 0.01,
            learned_pose_prior: 1e-3,
            active_mass: 2.0,
            init_mass: 10.0,
            seed: 0x5eed,
        }
    }
}

/// The closest-point rounds of a fit to a mesh whose vertex order is not the template's
/// ([`crate::fit::fit_body_surface`]); `Default` is what docs/FIT.md measures.
#[derive(Debug, Clone)]
pub struct SurfaceOptions {
    /// Re-matching rounds after the first fit.
    pub rounds: usize,
    /// Cosine two normals must reach for their points to pair.
    pub min_cos: f32,
    /// Farthest (metres) a model vertex looks for its mesh point.
    pub reach: f32,
    /// Canonical distance (metres of the template) beyond which a starting match sits out the
    /// first fit.
    pub start_distance: f32,
    /// Share (0..1, of the squared offset) that the part of a pair's offset across its target's
    /// normal counts in the rounds' fits: 1 is point-to-point, 0 point-to-plane.
    pub tangent_weight: f32,
    /// Weight of the canonical coordinates beside position when the first round matches points
    /// (both in metres; it falls linearly to 0 by the last round).
    pub canonical_weight: f32,
}

impl Default for SurfaceOptions {
    fn default() -> Self {
        Self {
            rounds: 8,
            min_cos: 0.5,
            reach: 0.05,
            start_distance: 0.03,
            tangent_weight: 0.1,
            canonical_weight: 0.5,
        }
    }
}

/// Where a fit to a mesh without the template's vertex order starts.
#[derive(Debug, Clone, Copy)]
pub enum SurfaceStart<'a> {
    /// Each point's template row (e.g. from canonical coordinates,
    /// [`crate::fit::matching::rows_from_canonical`]) and, optionally, how sure each is (a
    /// canonical distance, metres); the initial pose from per-bone rigid fits.
    Rows {
        rows: &'a [u32],
        distance: Option<&'a [f32]>,
        /// The points' canonical coordinates, which also guide the re-matching rounds.
        canonical: Option<&'a [Vec3]>,
    },
    /// A fit and rows to continue from: the previous frame of an animation, whose vertices these
    /// points share.
    Warm {
        fit: &'a BodyFit,
        rows: &'a [u32],
        canonical: Option<&'a [Vec3]>,
    },
}

/// A fit to a mesh and each of its points' template row.
#[derive(Debug, Clone)]
pub struct SurfaceFit {
    pub fit: BodyFit,
    pub rows: Vec<u32>,
}

/// A fitted body: shape coefficients, local rotations D_c (Anny `local-ref`, one per bone) and the
/// root joint w_0 in the mesh's frame.
#[derive(Debug, Clone)]
pub struct BodyFit {
    pub shape: Vec<f64>,
    pub rotations: Vec<DMat3>,
    pub root: DVec3,
    /// RMS distance (metres) of the sampled points from their model points after the fit.
    pub rms: f64,
    pub iterations: usize,
}

impl BodyFit {
    /// The rotations as axis-angle vectors (radians), as the kit stores poses.
    pub fn rotvecs(&self) -> Vec<[f32; 3]> {
        self.rotations
            .iter()
            .map(|r| DQuat::from_mat3(r).to_scaled_axis().as_vec3().to_array())
            .collect()
    }

    /// The root translation d_0 in the kit's convention (w_0 = U_0^T d_0).
    pub fn translation(&self, model: &BodyModel) -> [f32; 3] {
        (model.ref_orientation(0) * self.root).as_vec3().to_array()
    }
}

/// The model's state during a fit.
#[derive(Clone)]
pub(crate) struct State {
    pub beta: Vec<f64>,
    pub rotations: Vec<DMat3>,
    pub root: DVec3,
}

/// Skinning transforms (f64) of every bone for a skeleton and chain.
pub(crate) fn transforms(skeleton: &IdentityRig, chain: &Chain) -> Vec<(DMat3, DVec3)> {
    (0..chain.g.len())
        .map(|c| chain.transform(skeleton, c))
        .collect()
}

/// The model points of `rows` (rest points `rest`) posed in `state` with `skeleton`.
pub(crate) fn pose_points(
    model: &BodyModel,
    skeleton: &IdentityRig,
    state: &State,
    rest: &[DVec3],
    rows: &[u32],
) -> Vec<DVec3> {
    let chain = model.chain(skeleton, &state.rotations, state.root);
    let tf = transforms(skeleton, &chain);
    rest.iter()
        .zip(rows)
        .map(|(x, &r)| {
            model
                .influences(r as usize)
                .map(|(b, w)| (tf[b].0 * *x + tf[b].1) * w)
                .sum()
        })
        .collect()
}

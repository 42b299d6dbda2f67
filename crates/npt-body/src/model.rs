//! A parametric body model made from the kit: the mean rest shape and K principal components of the
//! training identities' rest shapes (coefficients of unit variance), linear regressors from the
//! coefficients to the rest bone heads and orientations, and the kit's own skinning weights, bone tree
//! and `local-ref` forward kinematics (`skinning`).
//!
//! Only the `train`, `train_ext` and `val` identities feed it: the benchmark's `test` identities stay
//! unseen, so fitting one of them measures how the model generalises.

use glam::{DMat3, DVec3, Vec3};

use crate::benchmark::{PoseRef, PoseSet};
use crate::error::KitError;
use crate::kit::Kit;
use crate::skinning::{Chain, IdentityRig, Influences, Rig};

pub mod file;

/// The identity sets a model may learn from; `test` is never among them.
pub const TRAINING_SETS: [&str; 3] = ["train", "train_ext", "val"];

/// The pose sets the pose prior learns from: the extra training poses only, none of the
/// benchmark's (`seen`, `unseen`, `wide_unseen`).
pub const POSE_PRIOR_SETS: [PoseSet; 1] = [PoseSet::TrainExt];

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error(transparent)]
    Kit(#[from] KitError),
    #[error("the kit has no identity set `{0}`")]
    MissingSet(&'static str),
    #[error("identity {0} is a `test` identity")]
    TestIdentity(usize),
    #[error("{components} shape components need at least {} training identities, the kit has {identities}", components + 1)]
    TooFewIdentities {
        components: usize,
        identities: usize,
    },
    #[error("a pose needs {expected} bone rotations, got {found}")]
    PoseLength { expected: usize, found: usize },
    #[error("the shape space's eigen-decomposition failed: {0}")]
    Eigen(String),
}

/// Mean shape, shape components, skeleton regressors and skinning (see the module comment).
#[derive(Clone)]
pub struct BodyModel {
    mean: Vec<Vec3>,
    /// K components of V points each, scaled by their standard deviation so that a coefficient of 1
    /// is one standard deviation of the training identities.
    components: Vec<Vec<Vec3>>,
    /// Standard deviation (metres, over all 3V coordinates) of each component's coefficient.
    sd: Vec<f64>,
    /// Rest bone heads: intercept (row 0) and one slope per coefficient (rows 1..=K), J each.
    head_regressor: Vec<Vec<DVec3>>,
    /// Rest bone rotations R_c, the same layout; orthonormalised after blending.
    rotation_regressor: Vec<Vec<DMat3>>,
    rig: Rig,
    influences: Influences,
    triangles: Vec<[u32; 3]>,
    identities: Vec<usize>,
    pose_prior: PosePrior,
    /// The kit's bone names (for rigged output).
    bone_labels: Vec<String>,
}

/// How the `train_ext` poses turn each bone: per bone, the mean local rotation (axis-angle) and the
/// precision of each axis-angle coordinate (1 / (variance + floor^2)). No benchmark pose feeds it.
#[derive(Clone, Debug)]
pub struct PosePrior {
    pub mean: Vec<DVec3>,
    pub precision: Vec<DVec3>,
}

/// Spread (radians) below which a bone's coordinate counts as fixed: bones `train_ext` never turns
/// are held this loosely, not rigidly.
const POSE_FLOOR: f64 = 0.05;

impl PosePrior {
    /// From the kit's `train_ext` poses only ([`POSE_PRIOR_SETS`]; the benchmark's pose sets are
    /// `seen`, `unseen` and `wide_unseen`).
    pub fn from_kit(kit: &Kit) -> Result<Self, KitError> {
        let j = kit.bone_count();
        let [set] = POSE_PRIOR_SETS;
        let n = kit.pose_set_len(set);
        let mut sum = vec![DVec3::ZERO; j];
        let mut sq = vec![DVec3::ZERO; j];
        for k in 0..n {
            let (rotvecs, _) = kit.pose_parameters(PoseRef::new(set, k))?;
            for (c, r) in rotvecs.iter().enumerate() {
                let v = Vec3::from_array(*r).as_dvec3();
                sum[c] += v;
                sq[c] += v * v;
            }
        }
        let count = n.max(1) as f64;
        let mean: Vec<DVec3> = sum.iter().map(|s| *s / count).collect();
        let precision = sq
            .iter()
            .zip(&mean)
            .map(|(q, m)| {
                let var = (*q / count - *m * *m).max(DVec3::ZERO);
                DVec3::ONE / (var + DVec3::splat(POSE_FLOOR * POSE_FLOOR))
            })
            .collect();
        Ok(Self { mean, precision })
    }
}

/// The identities a model learns from: the union of `TRAINING_SETS`, sorted, checked against `test`.
pub fn training_identities(kit: &Kit) -> Result<Vec<usize>, ModelError> {
    let test = kit
        .identity_set("test")
        .ok_or(ModelError::MissingSet("test"))?;
    let mut ids = Vec::new();
    for set in TRAINING_SETS {
        ids.extend_from_slice(kit.identity_set(set).ok_or(ModelError::MissingSet(set))?);
    }
    ids.sort_unstable();
    ids.dedup();
    if let Some(&i) = ids.iter().find(|i| test.contains(i)) {
        return Err(ModelError::TestIdentity(i));
    }
    Ok(ids)
}

impl BodyModel {
    /// Builds the model with `components` shape components from the kit's training identities.
    pub fn build(kit: &Kit, components: usize) -> Result<Self, ModelError> {
        Self::build_from(kit, training_identities(kit)?, components)
    }

    /// Builds the model from some of the training identities (e.g. without `val`, to choose
    /// settings on bodies the model has not seen); a `test` identity is refused.
    pub fn build_from(
        kit: &Kit,
        mut ids: Vec<usize>,
        components: usize,
    ) -> Result<Self, ModelError> {
        let test = kit
            .identity_set("test")
            .ok_or(ModelError::MissingSet("test"))?;
        if let Some(&i) = ids.iter().find(|i| test.contains(i)) {
            return Err(ModelError::TestIdentity(i));
        }
        ids.sort_unstable();
        ids.dedup();
        let n = ids.len();
        if components + 1 > n {
            return Err(ModelError::TooFewIdentities {
                components,
                identities: n,
            });
        }
        let rests = ids
            .iter()
            .map(|&i| kit.rest(i).map(|m| m.positions))
            .collect::<Result<Vec<_>, _>>()?;
        let v = kit.vertex_count();
        let mean = mean_shape(&rests, v);
        let Pca {
            components: components_v,
            sd,
            coefficients,
        } = principal_components(&rests, &mean, components)?;

        // The coefficients of the training identities have mean 0 and variance 1 and are mutually
        // orthogonal, so the least-squares regression on [1, beta] is the mean and one covariance
        // per coefficient: no solve needed.
        let bones = ids
            .iter()
            .map(|&i| kit.rest_bones(i))
            .collect::<Result<Vec<_>, _>>()?;
        let j = kit.bone_count();
        let mut head_regressor = vec![vec![DVec3::ZERO; j]; components + 1];
        let mut rotation_regressor = vec![vec![DMat3::ZERO; j]; components + 1];
        for (s, (rots, heads)) in bones.iter().enumerate() {
            for k in 0..=components {
                let a = if k == 0 { 1.0 } else { coefficients[s][k - 1] } / n as f64;
                for c in 0..j {
                    head_regressor[k][c] += heads[c] * a;
                    rotation_regressor[k][c] += rots[c] * a;
                }
            }
        }
        Ok(Self {
            mean,
            components: components_v,
            sd,
            head_regressor,
            rotation_regressor,
            rig: kit.rig().clone(),
            influences: kit.influences().clone(),
            triangles: kit.triangles().to_vec(),
            identities: ids,
            pose_prior: PosePrior::from_kit(kit)?,
            bone_labels: kit.bone_labels().to_vec(),
        })
    }

    /// The name of each bone (the kit's labels).
    pub fn bone_labels(&self) -> &[String] {
        &self.bone_labels
    }

    /// The `train_ext` poses' spread per bone (used by `FitOptions::learned_pose_prior`).
    pub fn pose_prior(&self) -> &PosePrior {
        &self.pose_prior
    }

    /// K, the number of shape coefficients.
    pub fn shape_count(&self) -> usize {
        self.components.len()
    }

    pub fn vertex_count(&self) -> usize {
        self.mean.len()
    }

    pub fn bone_count(&self) -> usize {
        self.rig.parents.len()
    }

    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The kit identities the model learnt from.
    pub fn identities(&self) -> &[usize] {
        &self.identities
    }

    /// Standard deviation (metres per coordinate) of each shape coefficient over the training bodies.
    pub fn shape_sd(&self) -> &[f64] {
        &self.sd
    }

    pub fn mean_shape(&self) -> &[Vec3] {
        &self.mean
    }

    /// The mean shape centred on its bounding box: the body the correspondence network's canonical
    /// coordinates name (training/npt_train/corr_train.py, `canonical_template`: the mean of the
    /// `train` and `train_ext` identities' rests; this mean adds `val`'s, docs/FIT.md gives the
    /// difference).
    pub fn canonical_template(&self) -> Vec<Vec3> {
        let c = npt_mesh::bounds::bbox_center(&self.mean);
        self.mean.iter().map(|p| *p - c).collect()
    }

    /// Parent of each bone (`None` for the root).
    pub fn parents(&self) -> &[Option<usize>] {
        &self.rig.parents
    }

    /// The rest shape for coefficients `beta` (extra coefficients are ignored, missing ones are 0).
    pub fn rest_shape(&self, beta: &[f64]) -> Vec<Vec3> {
        let mut out: Vec<DVec3> = self.mean.iter().map(|p| p.as_dvec3()).collect();
        for (c, &b) in self.components.iter().zip(beta) {
            for (o, p) in out.iter_mut().zip(c) {
                *o += p.as_dvec3() * b;
            }
        }
        out.iter().map(|p| p.as_vec3()).collect()
    }

    /// Rest points of template vertices `rows` (each < `vertex_count`) for coefficients `beta`.
    pub(crate) fn rest_points(&self, beta: &[f64], rows: &[u32]) -> Vec<DVec3> {
        rows.iter()
            .map(|&r| {
                let r = r as usize;
                let mut p = self.mean[r].as_dvec3();
                for (c, &b) in self.components.iter().zip(beta) {
                    p += c[r].as_dvec3() * b;
                }
                p
            })
            .collect()
    }

    /// The coefficients whose rest shape is closest (least squares) to `rest`, a mesh in template
    /// order with the model's vertex count.
    pub fn project(&self, rest: &[Vec3]) -> Vec<f64> {
        self.components
            .iter()
            .zip(&self.sd)
            .map(|(c, sd)| {
                let dot: f64 = c
                    .iter()
                    .zip(rest.iter().zip(&self.mean))
                    .map(|(ck, (x, m))| ck.as_dvec3().dot((*x - *m).as_dvec3()))
                    .sum();
                // The stored component is the unit direction times sd.
                dot / (sd * sd)
            })
            .collect()
    }

    /// Rest bone rotations R_c (orthonormal) and heads h_c for coefficients `beta`.
    pub fn rest_bones(&self, beta: &[f64]) -> (Vec<DMat3>, Vec<DVec3>) {
        let mut heads = self.head_regressor[0].clone();
        let mut rots = self.rotation_regressor[0].clone();
        for (k, &b) in beta.iter().enumerate().take(self.shape_count()) {
            for c in 0..heads.len() {
                heads[c] += self.head_regressor[k + 1][c] * b;
                rots[c] += self.rotation_regressor[k + 1][c] * b;
            }
        }
        (rots.into_iter().map(nearest_orthonormal).collect(), heads)
    }

    /// The skeleton for coefficients `beta`, as the kit's posing code wants it.
    pub(crate) fn skeleton(&self, beta: &[f64]) -> IdentityRig {
        let (rots, heads) = self.rest_bones(beta);
        IdentityRig::new(&self.rig, &rots, heads)
    }

    pub(crate) fn chain(&self, skeleton: &IdentityRig, rotations: &[DMat3], root: DVec3) -> Chain {
        Chain::new(&self.rig, skeleton, rotations, root)
    }

    pub(crate) fn ref_orientation(&self, bone: usize) -> DMat3 {
        self.rig.ref_orientations[bone]
    }

    /// (bone, weight) of template vertex `row`; none when `row` is not below `vertex_count`.
    pub fn influences(&self, row: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let inf = &self.influences;
        let (s, e) = match (inf.offsets.get(row), inf.offsets.get(row + 1)) {
            (Some(&s), Some(&e)) => (s as usize, e as usize),
            _ => (0, 0),
        };
        inf.bones[s..e]
            .iter()
            .zip(&inf.weights[s..e])
            .map(|(&b, &w)| (b as usize, w as f64))
    }

    /// The model's vertices (template order, `triangles`) for coefficients `beta` in a pose: local
    /// rotations D_c (one per bone) and root joint w_0.
    pub fn posed(
        &self,
        beta: &[f64],
        rotations: &[DMat3],
        root: DVec3,
    ) -> Result<Vec<Vec3>, ModelError> {
        if rotations.len() != self.bone_count() {
            return Err(ModelError::PoseLength {
                expected: self.bone_count(),
                found: rotations.len(),
            });
        }
        let skeleton = self.skeleton(beta);
        let chain = self.chain(&skeleton, rotations, root);
        let transforms: Vec<(DMat3, DVec3)> = (0..self.bone_count())
            .map(|c| chain.transform(&skeleton, c))
            .collect();
        let rest = self.rest_shape(beta);
        Ok(rest
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let p = p.as_dvec3();
                self.influences(i)
                    .map(|(b, w)| (transforms[b].0 * p + transforms[b].1) * w)
                    .sum::<DVec3>()
                    .as_vec3()
            })
            .collect())
    }
}

impl Kit {
    /// An identity's rest bone rotations R_c and heads h_c (from the kit's `rest_bone_poses`).
    pub fn rest_bones(&self, identity: usize) -> Result<(Vec<DMat3>, Vec<DVec3>), KitError> {
        let ident = self.identity_data(identity)?;
        // A_c = U_c R_c^T, so R_c = A_c^T U_c.
        let rots = ident
            .a
            .iter()
            .zip(&self.rig().ref_orientations)
            .map(|(a, u)| a.transpose() * *u)
            .collect();
        Ok((rots, ident.heads.clone()))
    }
}

fn mean_shape(rests: &[Vec<Vec3>], v: usize) -> Vec<Vec3> {
    let mut sum = vec![DVec3::ZERO; v];
    for r in rests {
        for (s, p) in sum.iter_mut().zip(r) {
            *s += p.as_dvec3();
        }
    }
    let n = rests.len() as f64;
    sum.iter().map(|s| (*s / n).as_vec3()).collect()
}

/// The shape space: components scaled by their standard deviation, the deviations, and each
/// training identity's coefficients.
struct Pca {
    components: Vec<Vec<Vec3>>,
    sd: Vec<f64>,
    coefficients: Vec<Vec<f64>>,
}

/// PCA through the n x n Gram matrix of the centred shapes (n identities << 3V coordinates).
fn principal_components(rests: &[Vec<Vec3>], mean: &[Vec3], k: usize) -> Result<Pca, ModelError> {
    let n = rests.len();
    let v = mean.len();
    let x = faer::Mat::<f64>::from_fn(n, 3 * v, |s, c| {
        (rests[s][c / 3][c % 3] - mean[c / 3][c % 3]) as f64
    });
    let gram = &x * x.transpose();
    let eig = gram
        .self_adjoint_eigen(faer::Side::Lower)
        .map_err(|e| ModelError::Eigen(format!("{e:?}")))?;
    let (vectors, values) = (eig.U(), eig.S().column_vector());
    let mut components = Vec::with_capacity(k);
    let mut sd = Vec::with_capacity(k);
    let mut coefficients = vec![vec![0.0; k]; n];
    // Eigenvalues come in increasing order: the largest are last.
    for m in 0..k {
        let col = n - 1 - m;
        let lambda = values[col];
        if lambda <= 0.0 {
            return Err(ModelError::Eigen(format!(
                "component {m} has no variance ({lambda})"
            )));
        }
        // Unit direction u = X^T e / sqrt(lambda); sd = sqrt(lambda / n); stored: u * sd.
        let e = vectors.col(col);
        let dir = x.transpose() * e;
        let scale = (1.0 / n as f64).sqrt();
        components.push(
            (0..v)
                .map(|p| {
                    DVec3::new(dir[3 * p], dir[3 * p + 1], dir[3 * p + 2]).as_vec3() * scale as f32
                })
                .collect(),
        );
        sd.push((lambda / n as f64).sqrt());
        for (s, c) in coefficients.iter_mut().enumerate() {
            // beta = x_s . u / sd = e_s sqrt(lambda) / sd = e_s sqrt(n).
            c[m] = e[s] * (n as f64).sqrt();
        }
    }
    Ok(Pca {
        components,
        sd,
        coefficients,
    })
}

/// The orthonormal factor of a near-rotation (Newton's polar iteration X <- (X + X^-T) / 2, which
/// converges in a few steps from a blend of rotations).
pub(crate) fn nearest_orthonormal(m: DMat3) -> DMat3 {
    let mut x = m;
    for _ in 0..30 {
        if x.determinant().abs() < 1e-12 {
            return DMat3::IDENTITY;
        }
        let next = (x + x.inverse().transpose()) * 0.5;
        let change = (next - x)
            .to_cols_array()
            .iter()
            .map(|d| d.abs())
            .sum::<f64>();
        x = next;
        if change < 1e-14 {
            break;
        }
    }
    x
}

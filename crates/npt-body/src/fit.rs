//! Fitting the body model to a mesh: shape coefficients, every bone's rotation and the root's
//! position, so that each mesh point lands on its template vertex of the posed model.
//!
//! The initial pose comes from per-bone rigid fits of the mean shape onto the points (weighted by the
//! skinning weights); then Levenberg-Marquardt over shape and pose together, on a random subset of
//! the points. Rotations are updated by world-axis turns about each bone's joint: a turn w of bone c
//! moves point i by w x S_ic, S_ic = sum over bones b under c of W_ib (y_ib - w_c), y_ib being bone
//! b's rigid image of the point (Jacobian -[S_ic]x, exact at w = 0). The shape Jacobian is taken by
//! forward differences (the skeleton's dependence on shape goes through an orthonormalisation).
//! The loss is Huber's on each point's distance, with a Gaussian prior on the shape coefficients
//! (unit variance by construction) and a light one on each bone's local rotation.

use glam::{DMat3, DVec3, Vec3};

use crate::model::BodyModel;

#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error("{points} points but {correspondence} correspondence entries")]
    Length {
        points: usize,
        correspondence: usize,
    },
    #[error("point {point} corresponds to template vertex {vertex}, the model has {count}")]
    Vertex {
        point: usize,
        vertex: u32,
        count: usize,
    },
    #[error("point {0} is not finite")]
    NotFinite(usize),
    #[error("{0} points are too few to fit a body")]
    TooFew(usize),
    #[error("a fit for {expected} bones and {shape} shape coefficients was expected")]
    FitShape { expected: usize, shape: usize },
}

/// Fits `model` to `points`, point i corresponding to template vertex `correspondence[i]`.
pub fn fit_body(
    model: &BodyModel,
    points: &[Vec3],
    correspondence: &[u32],
    options: &FitOptions,
) -> Result<BodyFit, FitError> {
    check_input(model, points, correspondence)?;
    let targets: Vec<DVec3> = points.iter().map(|p| p.as_dvec3()).collect();
    let start = initial_pose(model, &targets, correspondence, options.init_mass);
    Ok(fit_from(model, &targets, correspondence, options, start))
}

/// `fit_body`, then `rounds` times: each point re-matched to the nearest vertex of the fitted model
/// (the whole template, posed) and the fit continued from where it stopped. Returns the last fit and
/// the correspondence it used. A correspondence that is right on the whole but not to the vertex
/// (a learned one, or a noisy one) is pulled towards the fitted body's own.
pub fn fit_body_rematched(
    model: &BodyModel,
    points: &[Vec3],
    correspondence: &[u32],
    options: &FitOptions,
    rounds: usize,
) -> Result<(BodyFit, Vec<u32>), FitError> {
    use kiddo::immutable::float::kdtree::ImmutableKdTree;
    let mut fit = fit_body(model, points, correspondence, options)?;
    let mut corr = correspondence.to_vec();
    let targets: Vec<DVec3> = points.iter().map(|p| p.as_dvec3()).collect();
    for _ in 0..rounds {
        let posed: Vec<[f32; 3]> = model_points(model, &fit)?
            .iter()
            .map(|p| p.to_array())
            .collect();
        let tree: ImmutableKdTree<f32, u32, 3, 32> = ImmutableKdTree::new_from_slice(&posed);
        corr = points
            .iter()
            .map(|p| {
                tree.nearest_one::<kiddo::SquaredEuclidean>(&p.to_array())
                    .item
            })
            .collect();
        let iterations = fit.iterations;
        let start = State {
            beta: fit.shape,
            rotations: fit.rotations,
            root: fit.root,
        };
        fit = fit_from(model, &targets, &corr, options, start);
        fit.iterations += iterations;
    }
    Ok((fit, corr))
}

/// Fits `model` to a mesh whose vertex order is not the template's (any order, density and units,
/// placed in the model's frame): a first fit from `start`, then `surface.rounds` rounds of
/// closest-point re-matching in both directions ([`matching`]), each fit continued from the last.
/// Returns the last fit and each point's template row (its nearest agreeing model vertex).
pub fn fit_body_surface(
    model: &BodyModel,
    points: &[Vec3],
    triangles: &[[u32; 3]],
    start: SurfaceStart<'_>,
    options: &FitOptions,
    surface: &SurfaceOptions,
) -> Result<SurfaceFit, FitError> {
    let targets: Vec<DVec3> = points.iter().map(|p| p.as_dvec3()).collect();
    let (mut rows, canonical, mut fit) = match start {
        SurfaceStart::Rows {
            rows,
            distance,
            canonical,
        } => {
            check_input(model, points, rows)?;
            // Matches the network placed far from the template sit out the first fit.
            let mut keep: Vec<usize> = match distance {
                Some(d) if d.len() == rows.len() => (0..rows.len())
                    .filter(|&i| d[i] <= surface.start_distance)
                    .collect(),
                _ => Vec::new(),
            };
            if keep.len() < 16 {
                keep = (0..rows.len()).collect();
            }
            let pts: Vec<DVec3> = keep.iter().map(|&i| targets[i]).collect();
            let sub: Vec<u32> = keep.iter().map(|&i| rows[i]).collect();
            let state = initial_pose(model, &pts, &sub, options.init_mass);
            (
                rows.to_vec(),
                canonical,
                fit_from(model, &pts, &sub, options, state),
            )
        }
        SurfaceStart::Warm {
            fit,
            rows,
            canonical,
        } => {
            check_input(model, points, rows)?;
            reskin::check_fit(model, fit)?;
            let state = State {
                beta: fit.shape.clone(),
                rotations: fit.rotations.clone(),
                root: fit.root,
            };
            (
                rows.to_vec(),
                canonical,
                fit_from(model, &targets, rows, options, state),
            )
        }
    };
    if let Some(c) = canonical.filter(|c| c.len() != points.len()) {
        return Err(FitError::Length {
            points: points.len(),
            correspondence: c.len(),
        });
    }
    let template = canonical.map(|_| model.canonical_template());
    let normals = npt_mesh::vertex_normals(points, triangles);
    let mesh_side = matching::Side {
        points,
        normals: &normals,
        canonical,
    };
    let half = options.samples / 2;
    // The canonical coordinates' weight falls linearly to 0 over the rounds: early on they keep
    // parts apart that a rough fit has brought together, at the end the surfaces decide.
    let decay = |round: usize| 1.0 - round as f32 / surface.rounds.max(1) as f32;
    for round in 0..surface.rounds {
        let posed = model_points(model, &fit)?;
        let posed_normals = npt_mesh::vertex_normals(&posed, model.triangles());
        // Each direction gets half of the samples (drawn afresh each round), so a mesh denser
        // than the template does not outvote the model's own pull.
        let seed = options.seed ^ (round as u64 + 1);
        let model_side = matching::Side {
            points: &posed,
            normals: &posed_normals,
            canonical: template.as_deref(),
        };
        let (pair_rows, pair_targets, pair_normals) = matching::closest_pairs(
            model_side,
            mesh_side,
            (
                &sample_indices(points.len(), half, seed),
                &sample_indices(posed.len(), half, seed.wrapping_add(1)),
            ),
            (
                surface.min_cos,
                surface.reach,
                surface.canonical_weight * decay(round),
            ),
        );
        let iterations = fit.iterations;
        let start = State {
            beta: fit.shape,
            rotations: fit.rotations,
            root: fit.root,
        };
        let planes = Some((&pair_normals[..], f64::from(surface.tangent_weight)));
        fit = fit_rows(model, pair_rows, pair_targets, planes, options, start);
        fit.iterations += iterations;
    }
    if surface.rounds > 0 {
        let posed = model_points(model, &fit)?;
        let posed_normals = npt_mesh::vertex_normals(&posed, model.triangles());
        let model_side = matching::Side {
            points: &posed,
            normals: &posed_normals,
            canonical: template.as_deref(),
        };
        rows = matching::rows_of(
            model_side,
            mesh_side,
            surface.min_cos,
            surface.canonical_weight * decay(surface.rounds),
        );
    }
    Ok(SurfaceFit { fit, rows })
}

/// The fit from a starting state (checked input): a first pass, and a second with lighter priors
/// when the first fits closely.
fn fit_from(
    model: &BodyModel,
    targets: &[DVec3],
    correspondence: &[u32],
    options: &FitOptions,
    start: State,
) -> BodyFit {
    let sample = sample_indices(targets.len(), options.samples, options.seed);
    fit_rows(
        model,
        sample.iter().map(|&i| correspondence[i]).collect(),
        sample.iter().map(|&i| targets[i]).collect(),
        None,
        options,
        start,
    )
}

/// The fit of template rows `rows` to `targets` (pair by pair, all of them used); with `planes`
/// (each target's normal, and the share of the offset across it that counts), offsets are
/// measured mostly along the normals.
fn fit_rows(
    model: &BodyModel,
    rows: Vec<u32>,
    targets: Vec<DVec3>,
    planes: Option<(&[DVec3], f64)>,
    options: &FitOptions,
    start: State,
) -> BodyFit {
    let mut problem = Problem::new(model, rows, targets, options);
    if let Some((normals, tangent)) = planes {
        problem = problem.with_planes(normals, tangent);
    }
    let first = problem.solve(start);
    if first.rms >= options.prior_residual {
        return first;
    }
    // The priors stand in for what noisy data cannot tell; a close fit says the data is good, so
    // a second pass weighs them by the squared residual (as a Gaussian likelihood would), keeping
    // a floor so that weakly seen bones stay held.
    let scale = (first.rms / options.prior_residual).powi(2).max(1e-3);
    problem.scale_priors(scale);
    let mut second = problem.solve(State {
        beta: first.shape,
        rotations: first.rotations,
        root: first.root,
    });
    second.iterations += first.iterations;
    second
}

fn check_input(model: &BodyModel, points: &[Vec3], corr: &[u32]) -> Result<(), FitError> {
    if points.len() != corr.len() {
        return Err(FitError::Length {
            points: points.len(),
            correspondence: corr.len(),
        });
    }
    if points.len() < 16 {
        return Err(FitError::TooFew(points.len()));
    }
    let count = model.vertex_count();
    if let Some((point, &vertex)) = corr.iter().enumerate().find(|(_, &v)| v as usize >= count) {
        return Err(FitError::Vertex {
            point,
            vertex,
            count,
        });
    }
    if let Some(i) = points.iter().position(|p| !p.is_finite()) {
        return Err(FitError::NotFinite(i));
    }
    Ok(())
}

/// Per-bone rigid fits of the mean shape onto the points, turned into local rotations.
fn initial_pose(model: &BodyModel, targets: &[DVec3], corr: &[u32], init_mass: f64) -> State {
    let j = model.bone_count();
    let beta = vec![0.0; model.shape_count()];
    let rest = model.rest_points(&beta, corr);
    let skeleton = model.skeleton(&beta);
    // Weighted sums per bone: mass, first moments of rest and target, and sum w y x^T.
    let mut mass = vec![0.0; j];
    let mut sx = vec![DVec3::ZERO; j];
    let mut sy = vec![DVec3::ZERO; j];
    let mut syx = vec![DMat3::ZERO; j];
    for (i, (&x, &y)) in rest.iter().zip(targets).enumerate() {
        for (b, w) in model.influences(corr[i] as usize) {
            mass[b] += w;
            sx[b] += x * w;
            sy[b] += y * w;
            syx[b] += outer(y, x) * w;
        }
    }
    let fit = |b: usize| {
        let (xm, ym) = (sx[b] / mass[b], sy[b] / mass[b]);
        nearest_rotation(syx[b] - outer(ym, xm) * mass[b])
    };
    // World orientations G_c = rot_c A_c^T (A_c is orthonormal).
    let mut g = vec![DMat3::IDENTITY; j];
    for c in 0..j {
        let parent = model.parents()[c];
        g[c] = match parent {
            _ if mass[c] >= init_mass => fit(c) * skeleton.a[c].transpose(),
            Some(p) => g[p],
            None => whole_body_rotation(&rest, targets) * skeleton.a[0].transpose(),
        };
    }
    let mut rotations = vec![DMat3::IDENTITY; j];
    rotations[0] = model.ref_orientation(0) * g[0];
    for c in 1..j {
        if let Some(p) = model.parents()[c] {
            rotations[c] = g[p].transpose() * g[c];
        }
    }
    // The root joint: the mean offset of the points from the model posed at the origin.
    let mut state = State {
        beta,
        rotations,
        root: DVec3::ZERO,
    };
    let posed = pose_points(model, &skeleton, &state, &rest, corr);
    let offset = targets
        .iter()
        .zip(&posed)
        .map(|(t, p)| *t - *p)
        .sum::<DVec3>()
        / targets.len() as f64;
    state.root = offset;
    state
}

fn whole_body_rotation(rest: &[DVec3], targets: &[DVec3]) -> DMat3 {
    let n = rest.len() as f64;
    let xm = rest.iter().sum::<DVec3>() / n;
    let ym = targets.iter().sum::<DVec3>() / n;
    let cov = rest
        .iter()
        .zip(targets)
        .map(|(x, y)| outer(*y - ym, *x - xm))
        .fold(DMat3::ZERO, |a, b| a + b);
    nearest_rotation(cov)
}

/// y x^T.
pub(crate) fn outer(y: DVec3, x: DVec3) -> DMat3 {
    DMat3::from_cols(y * x.x, y * x.y, y * x.z)
}

/// The rotation R maximising tr(R^T m) (Kabsch: m = sum w y x^T of centred points), via the SVD.
pub(crate) fn nearest_rotation(m: DMat3) -> DMat3 {
    let a = faer::Mat::<f64>::from_fn(3, 3, |r, c| m.col(c)[r]);
    let Ok(svd) = a.svd() else {
        return DMat3::IDENTITY;
    };
    let (u, v) = (svd.U(), svd.V());
    let to_glam = |x: faer::MatRef<'_, f64>| {
        DMat3::from_cols(
            DVec3::new(x[(0, 0)], x[(1, 0)], x[(2, 0)]),
            DVec3::new(x[(0, 1)], x[(1, 1)], x[(2, 1)]),
            DVec3::new(x[(0, 2)], x[(1, 2)], x[(2, 2)]),
        )
    };
    let (u, v) = (to_glam(u), to_glam(v));
    // A reflection is turned into the closest proper rotation by flipping the weakest direction.
    let d = (u * v.transpose()).determinant().signum();
    u * DMat3::from_diagonal(DVec3::new(1.0, 1.0, d)) * v.transpose()
}

/// `count` distinct indices below `n` (all of them when n <= count), in increasing order.
pub(crate) fn sample_indices(n: usize, count: usize, seed: u64) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..n).collect();
    if n <= count {
        return idx;
    }
    let mut rng = SplitMix(seed);
    for k in 0..count {
        let r = k + (rng.next() % (n - k) as u64) as usize;
        idx.swap(k, r);
    }
    idx.truncate(count);
    idx.sort_unstable();
    idx
}

/// SplitMix64: a small, seedable generator (the sample must be reproducible, not secure).
pub(crate) struct SplitMix(pub u64);

impl SplitMix {
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
}

mod lm;
pub mod matching;
mod reskin;
mod types;

use lm::Problem;
pub use reskin::{model_points, reskin};
use types::{pose_points, State};
pub use types::{BodyFit, FitOptions, SurfaceFit, SurfaceOptions, SurfaceStart};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::nearest_orthonormal;

    fn turn(axis: DVec3, angle: f64) -> DMat3 {
        DMat3::from_axis_angle(axis.normalize(), angle)
    }

    #[test]
    fn kabsch_recovers_a_rotation() {
        let r = turn(DVec3::new(1.0, -2.0, 0.5), 2.3);
        let xs = [DVec3::X, DVec3::Y, DVec3::Z, DVec3::new(1.0, 1.0, -2.0)];
        let mean = xs.iter().sum::<DVec3>() / 4.0;
        let cov = xs
            .iter()
            .map(|x| outer(r * (*x - mean), *x - mean))
            .fold(DMat3::ZERO, |a, b| a + b);
        assert!(nearest_rotation(cov).abs_diff_eq(r, 1e-9));
        // A reflection's closest proper rotation has determinant +1.
        let flip = nearest_rotation(DMat3::from_diagonal(DVec3::new(1.0, 1.0, -1.0)));
        assert!((flip.determinant() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn polar_and_log_are_exact_on_rotations() {
        let r = turn(DVec3::new(0.3, 0.1, -1.0), 1.1);
        let noisy = r + DMat3::from_cols(DVec3::X, DVec3::ZERO, DVec3::Y) * 0.01;
        let o = nearest_orthonormal(noisy);
        assert!((o.transpose() * o).abs_diff_eq(DMat3::IDENTITY, 1e-12));
        assert!(nearest_orthonormal(r).abs_diff_eq(r, 1e-12));
        for angle in [0.0, 1e-9, 0.7, std::f64::consts::PI - 1e-6] {
            let axis = DVec3::new(0.0, 0.6, 0.8);
            let v = lm::log_rotation(turn(axis, angle.max(1e-300)));
            assert!((v - axis * angle).length() < 1e-6, "{angle}: {v}");
        }
    }

    #[test]
    fn samples_are_distinct_sorted_and_reproducible() {
        let a = sample_indices(1000, 100, 7);
        assert_eq!(a.len(), 100);
        assert!(a.windows(2).all(|w| w[0] < w[1]) && a[99] < 1000);
        assert_eq!(a, sample_indices(1000, 100, 7));
        assert_eq!(sample_indices(5, 100, 7), vec![0, 1, 2, 3, 4]);
    }
}

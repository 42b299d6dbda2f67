//! The factored refinement against the one it replaced: the same objective solved by
//! Jacobi-preconditioned conjugate gradients with rotations by Mueller et al.'s iteration
//! (the former `npt_core::refine`, kept compact here as the oracle), on a kit-sized body.
//!
//! The two differ in two places: the linear solve (Cholesky instead of CG) and the rotation fit
//! (Horn's closed form instead of Mueller's iteration, which stops short on ill-conditioned
//! covariances). With the oracle's rotations fitted exactly, the solves must agree to rounding;
//! against the former code as it was, the new rotations must fit at least as well everywhere and
//! the results agree to a fraction of a millimetre.

mod kit;

use glam::{DMat3, DQuat, DVec3, Vec3};
use npt_deform::refine::{Refiner, DEFAULT_SMOOTHING};
use npt_geom::metrics::{edge_distortion, unique_edges};
use npt_mesh::random::SplitMix64;
use npt_mesh::Welded;

/// How a rotation is fitted to a covariance, from the last alternation's rotation.
type Fit = fn(&DMat3, DQuat) -> DQuat;

/// How well rotation `r` turns the rest edges into the current ones: tr(R^T m).
fn score(m: &DMat3, r: DQuat) -> f64 {
    let r = DMat3::from_quat(r);
    r.x_axis.dot(m.x_axis) + r.y_axis.dot(m.y_axis) + r.z_axis.dot(m.z_axis)
}

/// The former refinement: 4 alternations of warm-started rotations (`fit`) and a CG solve
/// (relative residual 1e-8, at most 2000 steps). Also returns the worst shortfall of the
/// former rotation fit (Mueller's) against Horn's, in tr(R^T m) relative to |m|.
fn cg_refine(
    identity: &[Vec3],
    triangles: &[[u32; 3]],
    smoothing: f64,
    result: &[Vec3],
    fit: Fit,
) -> (Vec<Vec3>, f64) {
    let welded = Welded::new(identity);
    let rest: Vec<DVec3> = welded.points.iter().map(|p| p.as_dvec3()).collect();
    let n = rest.len();
    let on_welded: Vec<[u32; 3]> = triangles
        .iter()
        .map(|t| t.map(|i| welded.map[i as usize]))
        .collect();
    let edges = unique_edges(&on_welded, n);
    let mean_edge = edges
        .iter()
        .map(|&[a, b]| rest[a as usize].distance(rest[b as usize]))
        .sum::<f64>()
        / edges.len() as f64;
    let area: f64 = on_welded
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| rest[i as usize]);
            0.5 * (b - a).cross(c - a).length()
        })
        .sum();
    let lambda = (mean_edge / (smoothing * area.sqrt())).powi(2);
    let mut diagonal = vec![lambda; n];
    for &[a, b] in &edges {
        diagonal[a as usize] += 1.0;
        diagonal[b as usize] += 1.0;
    }
    let mut target = vec![DVec3::ZERO; n];
    let mut count = vec![0.0; n];
    for (&w, p) in welded.map.iter().zip(result) {
        target[w as usize] += p.as_dvec3();
        count[w as usize] += 1.0;
    }
    for (t, c) in target.iter_mut().zip(&count) {
        *t /= f64::max(*c, 1.0);
    }
    let apply = |v: &[DVec3], out: &mut [DVec3]| {
        for ((o, x), d) in out.iter_mut().zip(v).zip(&diagonal) {
            *o = *x * *d;
        }
        for &[i, j] in &edges {
            out[i as usize] -= v[j as usize];
            out[j as usize] -= v[i as usize];
        }
    };
    let dot = |a: &[DVec3], b: &[DVec3]| -> DVec3 { a.iter().zip(b).map(|(a, b)| *a * *b).sum() };
    let safe_div = |a: DVec3, b: DVec3| DVec3::select(b.cmpeq(DVec3::ZERO), DVec3::ZERO, a / b);
    let mut x = target.clone();
    let mut turns = vec![DQuat::IDENTITY; n];
    let mut horn_worse = f64::NEG_INFINITY;
    for _ in 0..4 {
        let mut cov = vec![DMat3::ZERO; n];
        for &[a, b] in &edges {
            let (a, b) = (a as usize, b as usize);
            let (dx, dp) = (x[a] - x[b], rest[a] - rest[b]);
            let outer = DMat3::from_cols(dx * dp.x, dx * dp.y, dx * dp.z);
            cov[a] += outer;
            cov[b] += outer;
        }
        for (q, m) in turns.iter_mut().zip(&cov) {
            let (former, exact) = (mueller(m, *q), horn(m, *q));
            let size = m.x_axis.length() + m.y_axis.length() + m.z_axis.length();
            horn_worse = horn_worse.max((score(m, former) - score(m, exact)) / size.max(1e-300));
            *q = fit(m, *q);
        }
        let mut b: Vec<DVec3> = target.iter().map(|t| *t * lambda).collect();
        for &[i, j] in &edges {
            let (i, j) = (i as usize, j as usize);
            let dp = rest[i] - rest[j];
            let g = 0.5 * (turns[i] * dp + turns[j] * dp);
            b[i] += g;
            b[j] -= g;
        }
        let mut ax = vec![DVec3::ZERO; n];
        apply(&x, &mut ax);
        let mut r: Vec<DVec3> = b.iter().zip(&ax).map(|(b, a)| *b - *a).collect();
        let mut z: Vec<DVec3> = r.iter().zip(&diagonal).map(|(r, d)| *r / *d).collect();
        let mut p = z.clone();
        let mut rz = dot(&r, &z);
        let stop = dot(&b, &b) * 1e-16;
        let mut ap = vec![DVec3::ZERO; n];
        for _ in 0..2000 {
            if dot(&r, &r).cmple(stop).all() {
                break;
            }
            apply(&p, &mut ap);
            let alpha = safe_div(rz, dot(&p, &ap));
            for k in 0..n {
                x[k] += alpha * p[k];
                r[k] -= alpha * ap[k];
                z[k] = r[k] / diagonal[k];
            }
            let rz_next = dot(&r, &z);
            let beta = safe_div(rz_next, rz);
            rz = rz_next;
            for k in 0..n {
                p[k] = z[k] + beta * p[k];
            }
        }
    }
    let out = welded
        .map
        .iter()
        .map(|&w| x[w as usize].as_vec3())
        .collect();
    (out, horn_worse)
}

/// The new rotation fit (closed form, no warm start).
fn horn(m: &DMat3, _start: DQuat) -> DQuat {
    npt_deform::polar::rotation_part(m)
}

/// Mueller et al. 2016's rotation extraction from a warm start.
fn mueller(m: &DMat3, start: DQuat) -> DQuat {
    let mut q = start;
    for _ in 0..200 {
        let r = DMat3::from_quat(q);
        let torque = r.x_axis.cross(m.x_axis) + r.y_axis.cross(m.y_axis) + r.z_axis.cross(m.z_axis);
        let alignment = r.x_axis.dot(m.x_axis) + r.y_axis.dot(m.y_axis) + r.z_axis.dot(m.z_axis);
        let omega = torque / (alignment.abs() + 1e-12);
        let angle = omega.length();
        if !angle.is_finite() || angle < 1e-9 {
            break;
        }
        q = (DQuat::from_axis_angle(omega / angle, angle) * q).normalize();
    }
    q
}

#[test]
fn factored_refinement_matches_the_conjugate_gradient_one_on_a_kit_body() {
    let kit = kit::load();
    let triangles = kit.triangles();
    // A validation identity, and as the "network's result" another body in another pose,
    // jittered by 3 mm: wrong shape, ragged edges, like a raw result.
    let identity = kit::posed(&kit, 30, 0);
    let mut rng = SplitMix64::new(11);
    let mut jitter = || (rng.uniform() as f32 * 2.0 - 1.0) * 0.003;
    let result: Vec<Vec3> = kit::posed(&kit, 33, 5)
        .iter()
        .map(|p| *p + Vec3::new(jitter(), jitter(), jitter()))
        .collect();
    assert!(identity.len() > 10_000);

    let refiner = Refiner::new(&identity, triangles, DEFAULT_SMOOTHING).unwrap();
    let ours = refiner.refine(&result).unwrap();
    let distances = |a: &[Vec3], b: &[Vec3]| -> (f32, f32) {
        let d: Vec<f32> = a.iter().zip(b).map(|(a, b)| a.distance(*b)).collect();
        (
            d.iter().copied().fold(0.0, f32::max),
            d.iter().sum::<f32>() / d.len() as f32,
        )
    };
    // The solve: CG with the same (exact) rotations.
    let (exact, _) = cg_refine(&identity, triangles, DEFAULT_SMOOTHING, &result, horn);
    let (worst, _) = distances(&ours, &exact);
    // The former refinement as it was.
    let (former, horn_worse) = cg_refine(&identity, triangles, DEFAULT_SMOOTHING, &result, mueller);
    let (worst_former, mean_former) = distances(&ours, &former);
    let (moved, _) = distances(&ours, &result);
    println!(
        "max distance to CG with the same rotations {worst:.2e} m; to the former refinement max \
         {worst_former:.2e} m, mean {mean_former:.2e} m (refinement moves up to {moved:.3} m); \
         former rotation fit minus Horn's, at most {horn_worse:.2e} of |m|"
    );
    assert!(worst < 1e-5, "{worst} m from CG with the same rotations");
    assert!(
        worst_former < 5e-4 && mean_former < 1e-5,
        "{worst_former} / {mean_former} m from the former refinement"
    );
    assert!(
        horn_worse < 1e-12,
        "the former fit beat the closed form by {horn_worse}"
    );
    // Not trivially equal: the refinement did something.
    assert!(moved > 3e-3, "{moved}");
    let before = edge_distortion(triangles, &result, &identity).unwrap();
    let after = edge_distortion(triangles, &ours, &identity).unwrap();
    assert!(after < 0.5 * before, "edge distortion {before} -> {after}");
}

//! Gives the network's result the identity's surface back: as-rigid-as-possible refinement.
//!
//! The network places every vertex on its own, so its result is right at the scale of limbs but
//! ragged edge by edge: edge-length distortion against the identity 0.27-0.30 on the kit benchmark,
//! where the ground truth has 0.02-0.04 (`docs/MODEL_CARD.md`). The refinement keeps what the network
//! knows (where the body's parts go) and takes the detail from the identity: it finds the mesh `x`
//! whose edges are the identity's edges, each turned by a local rotation (ARAP, Sorkine and Alexa
//! 2007), that stays closest to the network's result `r`:
//!
//! min over x and rotations R_i of  sum over edges ij of |(x_i - x_j) - R_ij (p_i - p_j)|^2
//!                                   + lambda * sum over vertices of |x_i - r_i|^2
//!
//! with `p` the identity and R_ij the mean of the two ends' rotations. It alternates the best
//! rotation per vertex (for fixed `x`) with the best `x` (a sparse linear system, solved by
//! conjugate gradients). `lambda` sets the length below which the identity's shape wins: a result
//! detail shorter than `smoothing` x the body's size is the identity's, a longer one the
//! network's, whatever the mesh's density (see [`Refiner::new`]). It needs the identity's
//! triangles and runs on the CPU after any backend.

use crate::mesh::Welded;
use crate::metrics::unique_edges;
use glam::{DMat3, DQuat, DVec3, Vec3};

/// The default `smoothing`, a fraction of the square root of the identity's surface area (a size
/// that does not change with its pose): 0.19 m on an average kit body (1.7 m^2). Chosen on kit
/// validation pairs with the shipped model (`docs/MODEL_CARD.md`, "Refinement"): of lengths from
/// 0.03 to 0.6 m it lowered PMD the most, with edge distortion near the ground truth's.
pub const DEFAULT_SMOOTHING: f64 = 0.15;

/// Alternations of rotations and positions: enough for the figures to settle (measured in the
/// model card's sweep: 4 and 8 agree to 1%).
const ITERATIONS: usize = 4;
/// Conjugate-gradient steps per solve at most, and the relative residual that ends one.
const CG_STEPS: usize = 2000;
const CG_TOLERANCE: f64 = 1e-8;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RefineError {
    #[error("the identity mesh has no triangles to refine the result on")]
    NoTriangles,
    #[error("the result has {got} vertices but the identity {expected}")]
    VertexCount { got: usize, expected: usize },
    #[error("refinement needs a positive smoothing length, got {0}")]
    Smoothing(f64),
}

/// The refinement of results onto one identity mesh (built once, used for every pose).
pub struct Refiner {
    welded: Welded,
    /// The identity, welded (seams closed, so the refinement cannot open them).
    rest: Vec<DVec3>,
    edges: Vec<[u32; 2]>,
    /// Vertex degree + lambda: the system's diagonal, and the conjugate gradients' preconditioner.
    diagonal: Vec<f64>,
    lambda: f64,
}

impl Refiner {
    /// `smoothing` is a fraction of the square root of the identity's surface area. `lambda` is
    /// (mean edge length / that length)^2, about the system's eigenvalue for a shape detail of
    /// that length, so the same `smoothing` means the same length on any mesh density.
    pub fn new(
        identity: &[Vec3],
        triangles: &[[u32; 3]],
        smoothing: f64,
    ) -> Result<Self, RefineError> {
        if !(smoothing.is_finite() && smoothing > 0.0) {
            return Err(RefineError::Smoothing(smoothing));
        }
        let welded = Welded::new(identity);
        let rest: Vec<DVec3> = welded.points.iter().map(|p| p.as_dvec3()).collect();
        let n = rest.len() as u32;
        // Corners outside the identity map to `n`, which `unique_edges` leaves out.
        let on_welded: Vec<[u32; 3]> = triangles
            .iter()
            .map(|t| t.map(|i| welded.map.get(i as usize).copied().unwrap_or(n)))
            .collect();
        let edges = unique_edges(&on_welded, rest.len());
        if edges.is_empty() {
            return Err(RefineError::NoTriangles);
        }
        let mean_edge = edges
            .iter()
            .map(|&[a, b]| rest[a as usize].distance(rest[b as usize]))
            .sum::<f64>()
            / edges.len() as f64;
        let area: f64 = triangles
            .iter()
            .filter_map(|t| {
                let [a, b, c] = t.map(|i| welded.map.get(i as usize).map(|&w| rest[w as usize]));
                Some(0.5 * (b? - a?).cross(c? - a?).length())
            })
            .sum();
        let size = area.sqrt().max(f64::MIN_POSITIVE);
        let lambda = (mean_edge / (smoothing * size)).powi(2).max(1e-12);
        let mut diagonal = vec![lambda; rest.len()];
        for &[a, b] in &edges {
            diagonal[a as usize] += 1.0;
            diagonal[b as usize] += 1.0;
        }
        Ok(Self {
            welded,
            rest,
            edges,
            diagonal,
            lambda,
        })
    }

    /// The refined result, in the identity's vertex order. `result` is the network's, in the
    /// identity's vertex order and frame (any frame: the refinement commutes with rotations,
    /// translations and uniform scales of both meshes together).
    pub fn refine(&self, result: &[Vec3]) -> Result<Vec<Vec3>, RefineError> {
        if result.len() != self.welded.map.len() {
            return Err(RefineError::VertexCount {
                got: result.len(),
                expected: self.welded.map.len(),
            });
        }
        // Welded copies got the same network output; average them all the same.
        let mut target = vec![DVec3::ZERO; self.rest.len()];
        let mut count = vec![0u32; self.rest.len()];
        for (&w, p) in self.welded.map.iter().zip(result) {
            target[w as usize] += p.as_dvec3();
            count[w as usize] += 1;
        }
        for (t, &c) in target.iter_mut().zip(&count) {
            *t /= f64::from(c.max(1));
        }
        let mut x = target.clone();
        let mut turns = vec![DQuat::IDENTITY; self.rest.len()];
        for _ in 0..ITERATIONS {
            self.fit_rotations(&x, &mut turns);
            let b = self.right_hand_side(&turns, &target);
            self.solve(&b, &mut x);
        }
        let refined: Vec<Vec3> = x.iter().map(|p| p.as_vec3()).collect();
        Ok(self.welded.unweld(&refined))
    }

    /// Per vertex, the rotation that best turns its identity edges into its current ones (the
    /// rotation part of sum (x_i - x_j)(p_i - p_j)^T), warm-started from the last one.
    fn fit_rotations(&self, x: &[DVec3], turns: &mut [DQuat]) {
        let mut covariance = vec![DMat3::ZERO; self.rest.len()];
        for &[a, b] in &self.edges {
            let (a, b) = (a as usize, b as usize);
            let dx = x[a] - x[b];
            let dp = self.rest[a] - self.rest[b];
            let outer = DMat3::from_cols(dx * dp.x, dx * dp.y, dx * dp.z);
            covariance[a] += outer;
            covariance[b] += outer;
        }
        for (q, m) in turns.iter_mut().zip(&covariance) {
            *q = rotation_part(m, *q);
        }
    }

    /// sum over edges of the mean rotation times the identity edge, plus lambda x the target.
    fn right_hand_side(&self, turns: &[DQuat], target: &[DVec3]) -> Vec<DVec3> {
        let mut b: Vec<DVec3> = target.iter().map(|t| *t * self.lambda).collect();
        for &[i, j] in &self.edges {
            let (i, j) = (i as usize, j as usize);
            let dp = self.rest[i] - self.rest[j];
            let g = 0.5 * (turns[i] * dp + turns[j] * dp);
            b[i] += g;
            b[j] -= g;
        }
        b
    }

    /// (L + lambda I) v, L the mesh's graph Laplacian (degree on the diagonal, -1 per edge).
    fn apply(&self, v: &[DVec3], out: &mut [DVec3]) {
        for ((o, x), d) in out.iter_mut().zip(v).zip(&self.diagonal) {
            *o = *x * *d;
        }
        for &[i, j] in &self.edges {
            let (i, j) = (i as usize, j as usize);
            out[i] -= v[j];
            out[j] -= v[i];
        }
    }

    /// Jacobi-preconditioned conjugate gradients, the three coordinates at once (each its own
    /// step lengths), from `x`.
    fn solve(&self, b: &[DVec3], x: &mut [DVec3]) {
        let n = x.len();
        let mut ax = vec![DVec3::ZERO; n];
        self.apply(x, &mut ax);
        let mut r: Vec<DVec3> = b.iter().zip(&ax).map(|(b, a)| *b - *a).collect();
        let mut z: Vec<DVec3> = r.iter().zip(&self.diagonal).map(|(r, d)| *r / *d).collect();
        let mut p = z.clone();
        let mut rz = dot(&r, &z);
        let stop = dot(b, b) * CG_TOLERANCE * CG_TOLERANCE;
        let mut ap = vec![DVec3::ZERO; n];
        for _ in 0..CG_STEPS {
            if dot(&r, &r).cmple(stop).all() {
                break;
            }
            self.apply(&p, &mut ap);
            let alpha = safe_div(rz, dot(&p, &ap));
            for k in 0..n {
                x[k] += alpha * p[k];
                r[k] -= alpha * ap[k];
                z[k] = r[k] / self.diagonal[k];
            }
            let rz_next = dot(&r, &z);
            let beta = safe_div(rz_next, rz);
            rz = rz_next;
            for k in 0..n {
                p[k] = z[k] + beta * p[k];
            }
        }
    }
}

/// Per-coordinate dot products of two lists of vectors.
fn dot(a: &[DVec3], b: &[DVec3]) -> DVec3 {
    a.iter().zip(b).map(|(a, b)| *a * *b).sum()
}

/// a / b per coordinate, 0 where b is 0 (a coordinate that has converged exactly).
fn safe_div(a: DVec3, b: DVec3) -> DVec3 {
    DVec3::select(b.cmpeq(DVec3::ZERO), DVec3::ZERO, a / b)
}

/// The rotation closest to `m` (its polar rotation), by Mueller et al.'s iteration ("A Robust
/// Method to Extract the Rotational Part of Deformations", 2016) from `start`: it turns `start`
/// by the axis-angle that aligns its columns with `m`'s until nothing is left to turn. From the
/// identity a large turn takes tens of steps; stopping early leaves rotations that depend on
/// rounding (millimetres on a body), hence the generous cap.
fn rotation_part(m: &DMat3, start: DQuat) -> DQuat {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::edge_distortion;

    /// A closed, bumpy tube: rings around Z, with a lump so that rotations are visible.
    fn tube(rings: u32, around: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let mut points = Vec::new();
        for k in 0..rings {
            for j in 0..around {
                let t = j as f32 * std::f32::consts::TAU / around as f32;
                let r = 0.1 + 0.03 * (3.0 * t).sin() + 0.02 * (k as f32 * 0.7).cos();
                points.push(Vec3::new(r * t.cos(), r * t.sin(), k as f32 * 0.05));
            }
        }
        (points, crate::testing::tube_triangles(rings, around))
    }

    fn noisy(points: &[Vec3], amount: f32, seed: u64) -> Vec<Vec3> {
        let mut rng = crate::resample::SplitMix64::new(seed);
        let mut u = || rng.uniform() as f32 * 2.0 - 1.0;
        points
            .iter()
            .map(|p| *p + Vec3::new(u(), u(), u()) * amount)
            .collect()
    }

    fn max_distance(a: &[Vec3], b: &[Vec3]) -> f32 {
        a.iter()
            .zip(b)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0, f32::max)
    }

    #[test]
    fn the_identity_itself_comes_back_unchanged() {
        let (p, t) = tube(12, 10);
        let r = Refiner::new(&p, &t, DEFAULT_SMOOTHING).unwrap();
        assert!(max_distance(&r.refine(&p).unwrap(), &p) < 1e-5);
    }

    #[test]
    fn a_ragged_turned_copy_gets_the_identity_surface_back_where_the_noise_put_it() {
        let (p, t) = tube(16, 12);
        let turn = glam::Quat::from_rotation_x(1.1) * glam::Quat::from_rotation_z(0.4);
        let truth: Vec<Vec3> = p
            .iter()
            .map(|&v| turn * v + Vec3::new(0.3, -1.0, 2.0))
            .collect();
        let ragged = noisy(&truth, 0.02, 7);
        let refined = Refiner::new(&p, &t, DEFAULT_SMOOTHING)
            .unwrap()
            .refine(&ragged)
            .unwrap();
        let before = edge_distortion(&t, &ragged, &p).unwrap();
        let after = edge_distortion(&t, &refined, &p).unwrap();
        assert!(after < 0.25 * before, "edge distortion {before} -> {after}");
        let error = |x: &[Vec3]| {
            x.iter()
                .zip(&truth)
                .map(|(a, b)| a.distance_squared(*b))
                .sum::<f32>()
        };
        assert!(
            error(&refined) < 0.5 * error(&ragged),
            "{} -> {}",
            error(&ragged),
            error(&refined)
        );
    }

    #[test]
    fn seams_stay_closed_and_copies_move_together() {
        let (p, t) = tube(10, 8);
        // Split vertex 0 into a seam copy used by the triangles of one side.
        let mut split = p.clone();
        split.push(p[0]);
        let copy = (split.len() - 1) as u32;
        let t2: Vec<[u32; 3]> = t
            .iter()
            .enumerate()
            .map(|(k, tri)| {
                if k % 2 == 0 {
                    tri.map(|i| if i == 0 { copy } else { i })
                } else {
                    *tri
                }
            })
            .collect();
        let ragged = noisy(&split, 0.01, 3);
        let out = Refiner::new(&split, &t2, DEFAULT_SMOOTHING)
            .unwrap()
            .refine(&ragged)
            .unwrap();
        assert_eq!(out[0], out[copy as usize]);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let (p, t) = tube(4, 6);
        assert_eq!(
            Refiner::new(&p, &[], 0.1).err(),
            Some(RefineError::NoTriangles)
        );
        assert_eq!(
            Refiner::new(&p, &t, 0.0).err(),
            Some(RefineError::Smoothing(0.0))
        );
        let r = Refiner::new(&p, &t, 0.1).unwrap();
        assert_eq!(
            r.refine(&p[1..]).err(),
            Some(RefineError::VertexCount {
                got: p.len() - 1,
                expected: p.len()
            })
        );
    }

    /// A tube bent through 180 degrees (every vertex needs its own, large rotation) and a result
    /// that is the straight tube turned and jittered.
    fn bent_case() -> (Vec<Vec3>, Vec<[u32; 3]>, Vec<Vec3>) {
        let (rings, around) = (60u32, 24u32);
        let mut p = Vec::new();
        for k in 0..rings {
            let a = k as f32 / rings as f32 * std::f32::consts::PI;
            let (c, s) = (a.cos(), a.sin());
            for j in 0..around {
                let t = j as f32 * std::f32::consts::TAU / around as f32;
                let r = 0.1 + 0.03 * (3.0 * t).sin();
                let centre = Vec3::new(0.5 * c, 0.0, 0.5 * s);
                p.push(centre + Vec3::new(r * t.cos() * c, r * t.sin(), r * t.cos() * s));
            }
        }
        let (_, triangles) = tube(rings, around);
        let turn = glam::Quat::from_rotation_y(2.5);
        let result = noisy(&p.iter().map(|v| turn * *v).collect::<Vec<_>>(), 0.01, 1);
        (p, triangles, result)
    }

    #[test]
    fn vertex_order_and_a_shift_of_the_result_change_nothing_but_the_shift() {
        let (p, t, result) = bent_case();
        let refiner = Refiner::new(&p, &t, DEFAULT_SMOOTHING).unwrap();
        let out = refiner.refine(&result).unwrap();
        // The same meshes in another vertex order.
        let perm = crate::resample::SplitMix64::new(5).permutation(p.len());
        let mut inverse = vec![0u32; p.len()];
        for (j, &i) in perm.iter().enumerate() {
            inverse[i as usize] = j as u32;
        }
        let pick = |v: &[Vec3]| -> Vec<Vec3> { perm.iter().map(|&i| v[i as usize]).collect() };
        let t2: Vec<[u32; 3]> = t
            .iter()
            .map(|tri| tri.map(|i| inverse[i as usize]))
            .collect();
        let out2 = Refiner::new(&pick(&p), &t2, DEFAULT_SMOOTHING)
            .unwrap()
            .refine(&pick(&result))
            .unwrap();
        assert!(max_distance(&out2, &pick(&out)) < 1e-5);
        // A shift of the result shifts the refinement by as much (rotations are found to
        // convergence, so a tiny change of the input stays a tiny change of the output).
        let shift = Vec3::new(1e-4, -2e-4, 3e-4);
        let moved: Vec<Vec3> = result.iter().map(|v| *v + shift).collect();
        let out3 = refiner.refine(&moved).unwrap();
        let expected: Vec<Vec3> = out.iter().map(|v| *v + shift).collect();
        assert!(
            max_distance(&out3, &expected) < 1e-5,
            "{}",
            max_distance(&out3, &expected)
        );
    }
}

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
//! rotation per vertex (for fixed `x`, [`crate::polar`]) with the best `x`, the solution of
//! `(L + lambda I) x = b`. That matrix depends only on the identity, so [`Refiner::new`] factors
//! it once ([`SpdSystem`], sparse Cholesky) and every alternation of every frame is two
//! triangular solves (it used to be up to 2000 conjugate-gradient steps per alternation).
//! `lambda` sets the length below which the identity's shape wins: a result detail shorter than
//! `smoothing` x the body's size is the identity's, a longer one the network's, whatever the
//! mesh's density (see [`Refiner::new`]). It needs the identity's triangles and runs on the CPU
//! after any backend; [`Refiner::refine_many`] refines frames in parallel.

use glam::{DMat3, DQuat, DVec3, Vec3};
use rayon::prelude::*;

use crate::error::{DeformError, Input};
use crate::factor::SpdSystem;
use crate::polar::rotation_part;
use crate::surface::Surface;

/// The default `smoothing`, a fraction of the square root of the identity's surface area (a size
/// that does not change with its pose): 0.19 m on an average kit body (1.7 m^2). Chosen on kit
/// validation pairs with the shipped model (`docs/MODEL_CARD.md`, "Refinement"): of lengths from
/// 0.03 to 0.6 m it lowered PMD the most, with edge distortion near the ground truth's.
pub const DEFAULT_SMOOTHING: f64 = 0.15;

/// Alternations of rotations and positions: enough for the figures to settle (measured in the
/// model card's sweep: 4 and 8 agree to 1%).
const ITERATIONS: usize = 4;

/// The refinement's errors: the crate's one error type (the name it had in `npt_core::refine`).
pub type RefineError = DeformError;

/// The refinement of results onto one identity mesh (built and factored once, used for every
/// pose; `Sync`, so frames can share it across threads).
pub struct Refiner {
    /// The identity, welded, and its edges.
    surface: Surface,
    lambda: f64,
    /// `L + lambda I` on the welded identity, factored.
    system: SpdSystem,
}

impl Refiner {
    /// `smoothing` is a fraction of the square root of the identity's surface area. `lambda` is
    /// (mean edge length / that length)^2, about the system's eigenvalue for a shape detail of
    /// that length, so the same `smoothing` means the same length on any mesh density. Factors
    /// the system (about 25 ms for a 14k-vertex body; a frame then takes about 30 ms).
    pub fn new(
        identity: &[Vec3],
        triangles: &[[u32; 3]],
        smoothing: f64,
    ) -> Result<Self, RefineError> {
        if !(smoothing.is_finite() && smoothing > 0.0) {
            return Err(DeformError::Smoothing(smoothing));
        }
        let surface = Surface::new(identity, triangles)?;
        let lambda = surface.lambda(smoothing)?;
        let system = surface.system(lambda)?;
        Ok(Self {
            surface,
            lambda,
            system,
        })
    }

    /// The refined result, in the identity's vertex order. `result` is the network's, in the
    /// identity's vertex order and frame (any frame: the refinement commutes with rotations,
    /// translations and uniform scales of both meshes together).
    pub fn refine(&self, result: &[Vec3]) -> Result<Vec<Vec3>, RefineError> {
        // Welded copies got the same network output; average them all the same.
        let target = self.surface.weld_points(result, Input::Result)?;
        let mut x = target.clone();
        let mut turns = vec![DQuat::IDENTITY; self.surface.len()];
        for _ in 0..ITERATIONS {
            self.fit_rotations(&x, &mut turns);
            let mut b: Vec<DVec3> = target.iter().map(|t| *t * self.lambda).collect();
            self.surface.add_turned_edges(&turns, &mut b);
            x = self.system.solve3(&b)?;
        }
        Ok(self.surface.unweld(&x))
    }

    /// [`Self::refine`] for many frames of this identity, in parallel (rayon); the first error,
    /// if any, is returned.
    pub fn refine_many(&self, results: &[&[Vec3]]) -> Result<Vec<Vec<Vec3>>, RefineError> {
        results.par_iter().map(|r| self.refine(r)).collect()
    }

    /// Per vertex, the rotation that best turns its identity edges into its current ones (the
    /// rotation part of sum (x_i - x_j)(p_i - p_j)^T).
    fn fit_rotations(&self, x: &[DVec3], turns: &mut [DQuat]) {
        let rest = &self.surface.rest;
        let mut covariance = vec![DMat3::ZERO; rest.len()];
        for &[a, b] in &self.surface.edges {
            let (a, b) = (a as usize, b as usize);
            let dx = x[a] - x[b];
            let dp = rest[a] - rest[b];
            let outer = DMat3::from_cols(dx * dp.x, dx * dp.y, dx * dp.z);
            covariance[a] += outer;
            covariance[b] += outer;
        }
        // The closed-form fits are most of a frame's time; a lone frame uses every core.
        turns
            .par_iter_mut()
            .zip(&covariance)
            .with_min_len(1024)
            .for_each(|(q, m)| *q = rotation_part(m));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use npt_geom::metrics::edge_distortion;
    use npt_mesh::random::SplitMix64;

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
        (points, npt_core::testing::tube_triangles(rings, around))
    }

    fn noisy(points: &[Vec3], amount: f32, seed: u64) -> Vec<Vec3> {
        let mut rng = SplitMix64::new(seed);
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
        assert!(matches!(
            Refiner::new(&p, &[], 0.1),
            Err(RefineError::NoTriangles)
        ));
        for smoothing in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                Refiner::new(&p, &t, smoothing),
                Err(RefineError::Smoothing(_))
            ));
        }
        let mut bad = p.clone();
        bad[3].z = f32::NAN;
        assert!(matches!(
            Refiner::new(&bad, &t, 0.1),
            Err(RefineError::NonFinite {
                input: Input::Identity,
                vertex: 3
            })
        ));
        let r = Refiner::new(&p, &t, 0.1).unwrap();
        assert!(matches!(
            r.refine(&p[1..]),
            Err(RefineError::VertexCount { got, expected, .. })
                if got == p.len() - 1 && expected == p.len()
        ));
        assert!(matches!(
            r.refine(&bad),
            Err(RefineError::NonFinite {
                input: Input::Result,
                vertex: 3
            })
        ));
        let many = r.refine_many(&[&p, &bad]);
        assert!(matches!(many, Err(RefineError::NonFinite { .. })));
    }

    #[test]
    fn many_frames_in_parallel_are_the_frames_one_by_one() {
        let (p, t) = tube(12, 10);
        let r = Refiner::new(&p, &t, DEFAULT_SMOOTHING).unwrap();
        let frames: Vec<Vec<Vec3>> = (0..5).map(|k| noisy(&p, 0.01, k)).collect();
        let refs: Vec<&[Vec3]> = frames.iter().map(Vec::as_slice).collect();
        let many = r.refine_many(&refs).unwrap();
        for (f, m) in frames.iter().zip(&many) {
            assert_eq!(&r.refine(f).unwrap(), m);
        }
        fn is_sync<T: Sync + Send>(_: &T) {}
        is_sync(&r);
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
        let perm = SplitMix64::new(5).permutation(p.len());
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

//! Rotation transfer: the identity's surface, turned piece by piece as a corresponding pose mesh
//! turns, placed where that pose mesh is.
//!
//! Given the identity `q`, and for each of its vertices a corresponding point `p_i` on the pose
//! mesh (its own body shape, so its edges are not the identity's), each vertex gets the rotation
//! `R_i` that best turns its identity neighbourhood into the targets' (the rotation part of
//! `sum over neighbours j of w_j (p_i - p_j)(q_i - q_j)^T`, [`crate::polar`]), and the result is
//!
//! ```text
//! x = argmin  sum over edges ij of |(x_i - x_j) - (R_i + R_j)/2 (q_i - q_j)|^2
//!           + lambda * sum over vertices of c_i |x_i - p_i|^2
//! ```
//!
//! the as-rigid-as-possible edge energy of Sorkine and Alexa ("As-Rigid-As-Possible Surface
//! Modeling", SGP 2007) with the rotations fixed by the correspondence rather than alternated,
//! plus a data term that keeps the body where the pose mesh is. Short of `smoothing` x the body's
//! size the identity's shape wins, beyond it the pose's placement ([`crate::refine`] uses the same
//! `lambda`). One linear solve: the matrix `L + lambda C` depends only on the identity and the
//! data weights, so it is factored once in [`RotationTransfer::new`] for `C = I`.
//!
//! Neighbourhoods are the vertex's `rings`-ring (2 by default; the one-ring is a little more
//! accurate with an exact correspondence, wider rings average a noisy one).
//!
//! # Confidence
//!
//! With per-vertex confidences `c_i` in [0, 1], a vertex under
//! [`RotationOptions::confidence_threshold`] is doubtful: its target is left out of every
//! rotation fit, it takes its own rotation from confident neighbours (front by front over the
//! mesh, each new vertex the mean quaternion of its filled neighbours), and its data term weighs
//! `c_i`. Changing the data weights changes the matrix, so a transfer with confidences factors
//! `L + lambda diag(c)` numerically (the ordering is reused) and keeps the last such
//! factorization, reused while the same confidences come again (a cache of one, per
//! [`RotationTransfer`]). With fallback targets `f_i` (for instance the network's refined result,
//! [`RotationTransfer::transfer_with_fallback`]) the data term is `c_i |x_i - p_i|^2 +
//! (1 - c_i) |x_i - f_i|^2`, whose weights sum to one: the matrix stays the prefactored one.

use std::sync::{Arc, Mutex};

use glam::{DMat3, DQuat, DVec3, Vec3};
use rayon::prelude::*;

use crate::error::{DeformError, Input};
use crate::factor::SpdSystem;
use crate::polar::rotation_part;
use crate::surface::Surface;

/// The default neighbourhood, in rings: two. On kit validation pairs with the true
/// correspondence the one-ring scores 2% better PMD, but a correspondence off by up to 1 cm turns
/// its rotations (fitted over 1 cm edges) at random: PMD 35% worse and edge distortion 0.19,
/// against two rings' 0.11 (sweep in `docs/ROTATION_TRANSFER.md`).
pub const DEFAULT_RINGS: usize = 2;
/// The default smoothing length, a fraction of the square root of the identity's surface area:
/// 5, about 6.5 m on a kit body, so the data term hardly pulls at the shape and mostly places
/// the body (its translation and the slowest bends). In the sweep (`docs/ROTATION_TRANSFER.md`)
/// PMD falls as the smoothing grows and levels off from 5 on (within 1% of its floor); the
/// refiner's 0.15 would keep much of the pose mesh's own body.
pub const DEFAULT_SMOOTHING: f64 = 5.0;
/// The default confidence under which a target is doubtful.
pub const DEFAULT_CONFIDENCE_THRESHOLD: f32 = 0.5;
/// The largest neighbourhood, in rings (a 6-ring holds about 130 vertices on a kit body).
pub const MAX_RINGS: usize = 6;
/// The least data weight of a vertex without fallback: a part of the mesh whose targets all have
/// zero confidence is still placed (by them, barely) instead of making the system singular or
/// ill-conditioned.
const WEIGHT_FLOOR: f64 = 1e-3;

/// How a [`RotationTransfer`] fits rotations and weighs its data term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotationOptions {
    /// The rotation of a vertex is fitted over its `rings`-ring neighbourhood (1 to
    /// [`MAX_RINGS`]).
    pub rings: usize,
    /// The length below which the identity's shape wins over the targets, as a fraction of the
    /// square root of the identity's surface area (as [`crate::refine::Refiner::new`]'s).
    pub smoothing: f64,
    /// Vertices with a confidence under this take their rotation from their neighbours.
    pub confidence_threshold: f32,
}

impl Default for RotationOptions {
    fn default() -> Self {
        Self {
            rings: DEFAULT_RINGS,
            smoothing: DEFAULT_SMOOTHING,
            confidence_threshold: DEFAULT_CONFIDENCE_THRESHOLD,
        }
    }
}

/// Lists of neighbours per vertex (compressed rows).
struct Neighbours {
    start: Vec<usize>,
    items: Vec<u32>,
}

impl Neighbours {
    fn of(&self, i: usize) -> &[u32] {
        &self.items[self.start[i]..self.start[i + 1]]
    }

    /// The one-ring of every vertex.
    fn adjacency(n: usize, edges: &[[u32; 2]]) -> Self {
        let mut start = vec![0usize; n + 1];
        for &[a, b] in edges {
            start[a as usize + 1] += 1;
            start[b as usize + 1] += 1;
        }
        for i in 0..n {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut items = vec![0u32; start[n]];
        for &[a, b] in edges {
            items[fill[a as usize]] = b;
            fill[a as usize] += 1;
            items[fill[b as usize]] = a;
            fill[b as usize] += 1;
        }
        Self { start, items }
    }

    /// Every vertex within `k` edges of each vertex (itself excluded).
    fn rings(&self, k: usize) -> Self {
        let n = self.start.len() - 1;
        let mut mark = vec![usize::MAX; n];
        let (mut start, mut items) = (Vec::with_capacity(n + 1), Vec::new());
        start.push(0);
        let (mut frontier, mut next) = (Vec::new(), Vec::new());
        for i in 0..n {
            mark[i] = i;
            frontier.clear();
            frontier.push(i as u32);
            for _ in 0..k {
                next.clear();
                for &v in &frontier {
                    for &u in self.of(v as usize) {
                        if mark[u as usize] != i {
                            mark[u as usize] = i;
                            next.push(u);
                            items.push(u);
                        }
                    }
                }
                std::mem::swap(&mut frontier, &mut next);
            }
            start.push(items.len());
        }
        Self { start, items }
    }
}

/// The last confidence-weighted factorization (see the module docs, "Confidence").
struct Weighted {
    weights: Vec<u64>,
    system: Arc<SpdSystem>,
}

/// Rotation transfer onto one identity mesh: built and factored once, used for every frame
/// (`Sync`, so frames can share it across threads).
pub struct RotationTransfer {
    surface: Surface,
    options: RotationOptions,
    lambda: f64,
    degree: Vec<f64>,
    adjacency: Neighbours,
    neighbourhoods: Neighbours,
    /// `L + lambda I`, factored.
    system: SpdSystem,
    weighted: Mutex<Option<Weighted>>,
}

impl RotationTransfer {
    /// Welds the identity (seams closed, as the refiner does), finds its neighbourhoods and
    /// factors `L + lambda I`.
    pub fn new(
        identity: &[Vec3],
        triangles: &[[u32; 3]],
        options: RotationOptions,
    ) -> Result<Self, DeformError> {
        if !(1..=MAX_RINGS).contains(&options.rings) {
            return Err(DeformError::Rings {
                got: options.rings,
                max: MAX_RINGS,
            });
        }
        let t = options.confidence_threshold;
        if !(t.is_finite() && (0.0..=1.0).contains(&t)) {
            return Err(DeformError::ConfidenceThreshold(t));
        }
        if !(options.smoothing.is_finite() && options.smoothing > 0.0) {
            return Err(DeformError::Smoothing(options.smoothing));
        }
        let surface = Surface::new(identity, triangles)?;
        let lambda = surface.lambda(options.smoothing)?;
        let system = surface.system(lambda)?;
        let adjacency = Neighbours::adjacency(surface.len(), &surface.edges);
        let neighbourhoods = adjacency.rings(options.rings);
        Ok(Self {
            degree: surface.degrees(),
            surface,
            options,
            lambda,
            adjacency,
            neighbourhoods,
            system,
            weighted: Mutex::new(None),
        })
    }

    pub fn options(&self) -> RotationOptions {
        self.options
    }

    /// The data term's weight (see [`crate::refine::Refiner::new`] for its meaning).
    pub fn lambda(&self) -> f64 {
        self.lambda
    }

    /// The identity turned and placed after `targets` (one per identity vertex, in the
    /// identity's order and frame). `confidence`, if given, is one value in [0, 1] per vertex
    /// (see the module docs, "Confidence").
    pub fn transfer(
        &self,
        targets: &[Vec3],
        confidence: Option<&[f32]>,
    ) -> Result<Vec<Vec3>, DeformError> {
        self.run(targets, confidence, None)
    }

    /// Like [`Self::transfer`] with confidences, where a doubtful target's data term pulls
    /// towards `fallback` instead (weight `1 - c_i`; see the module docs).
    pub fn transfer_with_fallback(
        &self,
        targets: &[Vec3],
        confidence: &[f32],
        fallback: &[Vec3],
    ) -> Result<Vec<Vec3>, DeformError> {
        self.run(targets, Some(confidence), Some(fallback))
    }

    /// [`Self::transfer`] without confidences for many frames, in parallel (rayon); the first
    /// error, if any, is returned.
    pub fn transfer_many(&self, frames: &[&[Vec3]]) -> Result<Vec<Vec<Vec3>>, DeformError> {
        frames.par_iter().map(|f| self.transfer(f, None)).collect()
    }

    fn run(
        &self,
        targets: &[Vec3],
        confidence: Option<&[f32]>,
        fallback: Option<&[Vec3]>,
    ) -> Result<Vec<Vec3>, DeformError> {
        let p = self.surface.weld_points(targets, Input::Targets)?;
        let c = confidence.map(|c| self.weld_confidence(c)).transpose()?;
        let f = fallback
            .map(|f| self.surface.weld_points(f, Input::Fallback))
            .transpose()?;
        let turns = self.rotations(&p, c.as_deref());
        let lambda = self.lambda;
        let (mut b, weighted): (Vec<DVec3>, Option<Arc<SpdSystem>>) = match (&c, &f) {
            (None, _) => (p.iter().map(|p| *p * lambda).collect(), None),
            (Some(c), Some(f)) => (
                p.iter()
                    .zip(f)
                    .zip(c)
                    .map(|((p, f), &c)| (*p * c + *f * (1.0 - c)) * lambda)
                    .collect(),
                None,
            ),
            (Some(c), None) => {
                let w: Vec<f64> = c.iter().map(|&c| c.max(WEIGHT_FLOOR)).collect();
                let b = p.iter().zip(&w).map(|(p, &w)| *p * (w * lambda)).collect();
                (b, Some(self.weighted_system(&w)?))
            }
        };
        self.surface.add_turned_edges(&turns, &mut b);
        let x = weighted.as_deref().unwrap_or(&self.system).solve3(&b)?;
        Ok(self.surface.unweld(&x))
    }

    /// Confidences checked and welded: a welded vertex takes the least of its copies'.
    fn weld_confidence(&self, c: &[f32]) -> Result<Vec<f64>, DeformError> {
        self.surface.check_len(c.len(), Input::Confidence)?;
        let mut out = vec![1.0f64; self.surface.len()];
        for (vertex, (&w, &value)) in self.surface.welded.map.iter().zip(c).enumerate() {
            if !(value.is_finite() && (0.0..=1.0).contains(&value)) {
                return Err(DeformError::Confidence { vertex, value });
            }
            let o = &mut out[w as usize];
            *o = o.min(f64::from(value));
        }
        Ok(out)
    }

    /// `L + lambda diag(w)`, factored: the cached one when `w` is the last one asked for.
    fn weighted_system(&self, w: &[f64]) -> Result<Arc<SpdSystem>, DeformError> {
        let key: Vec<u64> = w.iter().map(|w| w.to_bits()).collect();
        let lock = || self.weighted.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(cached) = lock().as_ref().filter(|c| c.weights == key) {
            return Ok(Arc::clone(&cached.system));
        }
        let diagonal: Vec<f64> = self
            .degree
            .iter()
            .zip(w)
            .map(|(d, w)| d + self.lambda * w)
            .collect();
        let system = Arc::new(self.system.with_diagonal(&diagonal)?);
        *lock() = Some(Weighted {
            weights: key,
            system: Arc::clone(&system),
        });
        Ok(system)
    }

    /// One rotation per welded vertex: fitted over the confident neighbourhood where the vertex
    /// is confident, else filled in from its neighbours (see the module docs).
    fn rotations(&self, p: &[DVec3], c: Option<&[f64]>) -> Vec<DQuat> {
        let q = &self.surface.rest;
        let threshold = f64::from(self.options.confidence_threshold);
        let confident = |i: usize| c.is_none_or(|c| c[i] >= threshold);
        // Without confidences every vertex fits its own; with them, only confident ones, over
        // confident neighbours weighted by their confidence.
        let fit = |i: usize, weighted: bool| -> Option<DQuat> {
            let mut m = DMat3::ZERO;
            let mut used = 0;
            for &j in self.neighbourhoods.of(i) {
                let j = j as usize;
                let w = match c {
                    Some(c) if weighted => {
                        if c[j] < threshold {
                            continue;
                        }
                        c[j]
                    }
                    _ => 1.0,
                };
                let (dp, dq) = (p[i] - p[j], q[i] - q[j]);
                m += DMat3::from_cols(dp * dq.x, dp * dq.y, dp * dq.z) * w;
                used += 1;
            }
            // One neighbour leaves the turn about its edge open.
            (used >= 2).then(|| rotation_part(&m))
        };
        let mut turns: Vec<Option<DQuat>> = (0..q.len())
            .into_par_iter()
            .map(|i| if confident(i) { fit(i, true) } else { None })
            .collect();
        if c.is_none() {
            return turns
                .into_iter()
                .map(|t| t.unwrap_or(DQuat::IDENTITY))
                .collect();
        }
        // Fill front by front: each vertex next to filled ones takes their mean rotation.
        loop {
            let front: Vec<(usize, DQuat)> = (0..q.len())
                .filter(|&i| turns[i].is_none())
                .filter_map(|i| {
                    mean_rotation(
                        self.adjacency
                            .of(i)
                            .iter()
                            .filter_map(|&j| turns[j as usize]),
                    )
                    .map(|r| (i, r))
                })
                .collect();
            if front.is_empty() {
                break;
            }
            for (i, r) in front {
                turns[i] = Some(r);
            }
        }
        // A part of the mesh without one confident vertex: its own targets are all there is.
        (0..q.len())
            .map(|i| {
                turns[i]
                    .or_else(|| fit(i, false))
                    .unwrap_or(DQuat::IDENTITY)
            })
            .collect()
    }
}

/// The normalised sum of unit quaternions, each on the first one's side (q and -q are the same
/// rotation); `None` for none.
fn mean_rotation(quats: impl Iterator<Item = DQuat>) -> Option<DQuat> {
    let mut first = None;
    let mut sum = DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0);
    for r in quats {
        let f = *first.get_or_insert(r);
        sum += if f.dot(r) < 0.0 { -r } else { r };
    }
    let f = first?;
    let len = sum.length();
    Some(if len > 1e-12 { sum / len } else { f })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rings_grow_by_one_edge_at_a_time() {
        // A path 0-1-2-3-4.
        let adjacency = Neighbours::adjacency(5, &[[0, 1], [1, 2], [2, 3], [3, 4]]);
        let sorted = |n: &Neighbours, i: usize| {
            let mut v = n.of(i).to_vec();
            v.sort_unstable();
            v
        };
        assert_eq!(sorted(&adjacency, 2), vec![1, 3]);
        assert_eq!(sorted(&adjacency.rings(1), 0), vec![1]);
        assert_eq!(sorted(&adjacency.rings(2), 2), vec![0, 1, 3, 4]);
        assert_eq!(sorted(&adjacency.rings(3), 0), vec![1, 2, 3]);
    }

    #[test]
    fn the_mean_of_rotations_ignores_their_sign() {
        let a = DQuat::from_rotation_z(0.2);
        let b = DQuat::from_rotation_z(0.4);
        let m = mean_rotation([a, -b].into_iter()).unwrap();
        assert!((m.dot(DQuat::from_rotation_z(0.3)).abs() - 1.0).abs() < 1e-12);
        assert!(mean_rotation(std::iter::empty()).is_none());
    }
}

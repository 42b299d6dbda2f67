//! Scoring the benchmark: the meshes of a pair, and running means of PMD, mean vertex distance and
//! edge-length distortion per set. One accumulator for `npt eval` and npt-deform's `dt_kit` example.

use crate::benchmark::{BenchmarkPair, BenchmarkSet};
use crate::error::KitError;
use crate::kit::Kit;
use glam::Vec3;
use npt_geom::metrics::{edge_distortion, mean_vertex_distance, pmd};
use npt_mesh::Mesh;
use std::collections::BTreeMap;

/// The meshes of one benchmark pair, posed from the kit.
#[derive(Debug, Clone)]
pub struct PairMeshes {
    /// The identity mesh: `pair.identity` in `pair.identity_pose`.
    pub identity: Mesh,
    /// The pose mesh: `pair.pose_identity` in `pair.pose`.
    pub pose: Mesh,
    /// The identity in the pose: what a perfect transfer gives.
    pub ground_truth: Mesh,
}

impl Kit {
    pub fn pair_meshes(&self, pair: &BenchmarkPair) -> Result<PairMeshes, KitError> {
        let (gt_identity, gt_pose) = pair.ground_truth();
        Ok(PairMeshes {
            identity: self.posed(pair.identity, pair.identity_pose)?,
            pose: self.posed(pair.pose_identity, pair.pose)?,
            ground_truth: self.posed(gt_identity, gt_pose)?,
        })
    }
}

/// A prediction whose vertex count is not the ground truth's.
#[derive(Debug, thiserror::Error)]
#[error("the prediction has {prediction} vertices, the ground truth {truth}")]
pub struct SizeMismatch {
    pub prediction: usize,
    pub truth: usize,
}

/// Running means of one method on one set.
#[derive(Debug, Default, Clone)]
pub struct Score {
    pmd: f64,
    metres: f64,
    scored: usize,
    edge: f64,
    edge_count: usize,
    failed: usize,
}

impl Score {
    /// Scores a prediction against the ground truth (PMD and mean vertex distance).
    pub fn add(&mut self, prediction: &[Vec3], truth: &[Vec3]) -> Result<(), SizeMismatch> {
        let mismatch = || SizeMismatch {
            prediction: prediction.len(),
            truth: truth.len(),
        };
        self.pmd += pmd(prediction, truth).ok_or_else(mismatch)?;
        self.metres += mean_vertex_distance(prediction, truth).ok_or_else(mismatch)?;
        self.scored += 1;
        Ok(())
    }

    /// Adds the edge-length distortion of `result` against `identity` (needs no ground truth).
    pub fn add_edge(&mut self, triangles: &[[u32; 3]], result: &[Vec3], identity: &[Vec3]) {
        if let Some(d) = edge_distortion(triangles, result, identity) {
            self.edge += d;
            self.edge_count += 1;
        }
    }

    /// A pair the method could not transfer (counted, not averaged).
    pub fn add_failure(&mut self) {
        self.failed += 1;
    }

    pub fn scored(&self) -> usize {
        self.scored
    }

    pub fn failed(&self) -> usize {
        self.failed
    }

    /// Mean PMD x 1e-4, as the paper reports it.
    pub fn pmd_e4(&self) -> Option<f64> {
        (self.scored > 0).then(|| self.pmd / self.scored as f64 * 1e4)
    }

    /// Mean vertex distance in millimetres (kit meshes are in metres).
    pub fn mm(&self) -> Option<f64> {
        (self.scored > 0).then(|| self.metres / self.scored as f64 * 1e3)
    }

    pub fn edge_distortion(&self) -> Option<f64> {
        (self.edge_count > 0).then(|| self.edge / self.edge_count as f64)
    }
}

/// One method's scores in each benchmark set.
#[derive(Debug, Default, Clone)]
pub struct SetScores(BTreeMap<BenchmarkSet, Score>);

impl SetScores {
    /// The set's score, created empty on first use.
    pub fn at(&mut self, set: BenchmarkSet) -> &mut Score {
        self.0.entry(set).or_default()
    }

    pub fn get(&self, set: BenchmarkSet) -> Option<&Score> {
        self.0.get(&set)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn means_and_failures_are_kept_apart() {
        let gt = vec![Vec3::ZERO, Vec3::X];
        let off = vec![Vec3::ZERO, Vec3::new(1.0, 0.0, 0.3)];
        let mut s = SetScores::default();
        let seen = s.at(BenchmarkSet::Seen);
        seen.add(&gt, &gt).unwrap();
        seen.add(&off, &gt).unwrap();
        seen.add_failure();
        assert!(seen.add(&gt[..1], &gt).is_err());
        let seen = s.get(BenchmarkSet::Seen).unwrap();
        assert_eq!((seen.scored(), seen.failed()), (2, 1));
        // Centring moves each vertex by half the offset: 0.15 m each, squared over 3 axes.
        let want = (0.0 + 2.0 * 0.15f64.powi(2) / 6.0) / 2.0 * 1e4;
        assert!(
            (seen.pmd_e4().unwrap() - want).abs() < 1e-3,
            "{:?}",
            seen.pmd_e4()
        );
        assert!(s.get(BenchmarkSet::Unseen).is_none());
    }
}

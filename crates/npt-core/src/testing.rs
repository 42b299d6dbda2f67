//! Inputs and error measures shared by every backend's parity tests and benchmarks.

use crate::resample::SplitMix64;
use glam::Vec3;

/// A body-sized random point cloud (about 0.6 x 0.4 x 1.6 m), centred like the reference.
pub fn cloud(n: usize, seed: u64) -> Vec<Vec3> {
    let mut r = SplitMix64::new(seed);
    let pts: Vec<Vec3> = (0..n)
        .map(|_| {
            Vec3::new(
                (r.normal() * 0.3) as f32,
                (r.normal() * 0.2) as f32,
                (r.normal() * 0.8) as f32,
            )
        })
        .collect();
    crate::normalize::centered(&pts).0
}

/// Largest coordinate difference. Panics on different lengths: callers are tests.
pub fn max_abs_err(a: &[Vec3], b: &[Vec3]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x - *y).abs().max_element())
        .fold(0.0, f32::max)
}

/// Largest difference relative to the reference's largest magnitude (outputs live in [-2, 2]).
pub fn max_rel_err(a: &[Vec3], reference: &[Vec3]) -> f32 {
    let scale = reference
        .iter()
        .map(|p| p.abs().max_element())
        .fold(1e-6, f32::max);
    max_abs_err(a, reference) / scale
}

pub mod parity;

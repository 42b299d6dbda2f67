#![allow(dead_code)]
use glam::Vec3;
use npt_core::resample::SplitMix64;
use npt_core::Network;
use npt_cpu::{CpuEngine, CpuOptions};

pub fn engine(net: &Network, opts: CpuOptions) -> CpuEngine {
    match CpuEngine::new(net, opts) {
        Ok(e) => e,
        Err(e) => panic!("CPU engine: {e}"),
    }
}

/// A body-sized random point cloud, centred like the reference.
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
    npt_core::normalize::centered(&pts).0
}

/// Max error relative to the largest reference magnitude (outputs live in [-2, 2]).
pub fn max_rel_err(a: &[Vec3], b: &[Vec3]) -> f32 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().map(|p| p.abs().max_element()).fold(1e-6, f32::max);
    max_abs_err(a, b) / scale
}

pub fn max_abs_err(a: &[Vec3], b: &[Vec3]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x - *y).abs().max_element())
        .fold(0.0, f32::max)
}

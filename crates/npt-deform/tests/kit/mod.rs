//! The committed body kit, for the tests that need real bodies.

#![allow(dead_code)]

use std::path::PathBuf;

use glam::Vec3;
use npt_body::{BenchmarkSet, Kit, PoseRef, PoseSet};

pub fn load() -> Kit {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/kit/anny_kit.safetensors");
    Kit::load(&path).expect("the committed kit loads")
}

/// One transfer case: the identity mesh, the pose mesh (another body, same topology, vertex i
/// of one is vertex i of the other) and the identity in the pose.
pub struct Pair {
    pub identity: Vec<Vec3>,
    pub pose: Vec<Vec3>,
    pub truth: Vec<Vec3>,
}

/// The first `n` pairs of the benchmark's `seen` set.
pub fn benchmark_pairs(kit: &Kit, n: usize) -> Vec<Pair> {
    kit.benchmark()
        .iter()
        .filter(|p| p.set == BenchmarkSet::Seen)
        .take(n)
        .map(|p| {
            let m = kit.pair_meshes(p).expect("pair meshes");
            Pair {
                identity: m.identity.positions,
                pose: m.pose.positions,
                truth: m.ground_truth.positions,
            }
        })
        .collect()
}

/// `identity` in extra training pose `pose`.
pub fn posed(kit: &Kit, identity: usize, pose: usize) -> Vec<Vec3> {
    kit.posed(identity, PoseRef::new(PoseSet::TrainExt, pose))
        .expect("posed")
        .positions
}

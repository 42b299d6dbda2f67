//! Deterministic pairing of pose features with identity vertices when the vertex counts differ.
//!
//! The instance-norm network pairs pose vertex i with identity vertex i. Both meshes arrive in random
//! vertex order, so the pairing carries no correspondence, only a sample of pose features per
//! identity vertex. For `Vp != Vi` we keep that meaning: the encoder runs on the full pose mesh (its
//! statistics come from every pose vertex), then identity vertex i takes pose feature `idx[i]`, where
//! `idx[i] = perm[i % Vp]` for a seeded random permutation `perm` of the pose vertices. With `Vp >= Vi`
//! this is a uniform sample without replacement; with `Vp < Vi` every pose vertex is used
//! `floor(Vi/Vp)` or `ceil(Vi/Vp)` times. The permutation is a Fisher-Yates shuffle driven by
//! splitmix64; `training/npt_train/resample.py` implements the same map bit for bit.

use glam::Vec3;
use npt_mesh::random::SplitMix64;

/// Default seed of the resampling map ("NPT" in ASCII).
pub const DEFAULT_SEED: u64 = 0x4E5054;

/// For each of `identity_count` vertices, the pose vertex whose feature it takes. `None` when the
/// counts are equal: then vertex i pairs with vertex i, exactly as the reference.
pub fn resample_map(pose_count: usize, identity_count: usize, seed: u64) -> Option<Vec<u32>> {
    if pose_count == identity_count || pose_count == 0 {
        return None;
    }
    let perm = SplitMix64::new(seed).permutation(pose_count);
    Some((0..identity_count).map(|i| perm[i % pose_count]).collect())
}

/// A body-sized random point cloud (about 0.6 x 0.4 x 1.6 m), centred like the reference: the
/// input of `npt bench` and of the backends' parity tests.
pub fn body_cloud(n: usize, seed: u64) -> Vec<Vec3> {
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
    npt_mesh::bounds::centered(&pts).0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_matches_published_sequence() {
        // First outputs for seed 1234567 from the reference C implementation.
        let mut r = SplitMix64::new(1234567);
        assert_eq!(r.next_u64(), 6457827717110365317);
        assert_eq!(r.next_u64(), 3203168211198807973);
    }

    #[test]
    fn map_covers_every_pose_vertex_when_upsampling() {
        let m = resample_map(7, 30, 3).unwrap();
        assert_eq!(m.len(), 30);
        let mut counts = [0; 7];
        for &i in &m {
            counts[i as usize] += 1;
        }
        assert!(counts.iter().all(|&c| c == 4 || c == 5), "{counts:?}");
    }

    #[test]
    fn map_is_a_subset_when_downsampling() {
        let m = resample_map(50, 20, 9).unwrap();
        let mut s = m.clone();
        s.sort();
        s.dedup();
        assert_eq!(s.len(), 20);
        assert!(resample_map(20, 20, 9).is_none());
    }
}

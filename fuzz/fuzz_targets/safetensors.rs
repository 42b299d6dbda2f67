//! Any bytes given to the safetensors readers (the NPT weights, the correspondence weights, the
//! body kit) give a loaded file or an error; never a panic, never an allocation the file does not
//! pay for. What loads is used: the networks run on a few points, a kit body is posed.
#![no_main]

use glam::Vec3;
use libfuzzer_sys::fuzz_target;
use npt_body::{Kit, PoseRef, PoseSet};
use npt_core::corr::reference::canonical_one;
use npt_core::reference::forward_one;
use npt_core::{CorrWeights, Weights};

/// A few points of a mesh, enough for every layer (instance norms over vertices, max-pools).
fn points() -> Vec<Vec3> {
    (0..5)
        .map(|k| Vec3::new(k as f32 * 0.1, (k * k) as f32 * 0.05, 1.0 - k as f32 * 0.2))
        .collect()
}

fuzz_target!(|data: &[u8]| {
    if let Ok(w) = Weights::from_bytes(data, None) {
        // Small networks only: a file under the fuzzer's size limit holds few parameters anyway.
        let p = points();
        let _ = forward_one(&w.network, &p, &p, 0);
    }
    if let Ok(c) = CorrWeights::from_bytes(data) {
        let _ = canonical_one(&c.network, &points());
    }
    if let Ok(kit) = Kit::from_bytes(data) {
        if kit.identity_count() > 0 && kit.pose_set_len(PoseSet::Seen) > 0 {
            let _ = kit.posed(0, PoseRef::new(PoseSet::Seen, 0));
        }
    }
});

//! Checks every backend must pass, written once over `dyn Backend`: each backend's test file calls
//! them with a constructor for its own engine (and its own options where a test needs them).
//! Failures panic with the case named: callers are tests.

use super::{max_abs_err, max_rel_err};
use crate::reference::forward_one;
use crate::resample::body_cloud as cloud;
use crate::resample::DEFAULT_SEED;
use crate::{Backend, ModelConfig, Network, Variant};
use glam::Vec3;
use npt_mesh::random::SplitMix64;

/// Builds a backend for a network with a given resampling seed.
pub type Make<'a> = dyn FnMut(&Network, u64) -> Box<dyn Backend> + 'a;

/// Widths that are a multiple of no tile, SIMD vector or reduction depth.
pub fn awkward(variant: Variant) -> ModelConfig {
    ModelConfig {
        variant,
        encoder_widths: [17, 40, 67],
        decoder_widths: [70, 33, 3],
    }
}

/// The paper's widths, each off by a few channels from a power of two at the decoder.
pub fn paper_like() -> ModelConfig {
    ModelConfig {
        variant: Variant::InstanceNorm,
        encoder_widths: [64, 128, 1024],
        decoder_widths: [1027, 513, 3],
    }
}

/// A batch of `batch` random poses of `vp` vertices onto one identity of `vi` vertices, each result
/// within 1e-4 (relative) of the f64 reference.
pub fn matches_reference(
    backend: &mut dyn Backend,
    net: &Network,
    vp: usize,
    vi: usize,
    batch: usize,
) {
    let id = cloud(vi, 1);
    let poses: Vec<_> = (0..batch).map(|b| cloud(vp, 100 + b as u64)).collect();
    let refs: Vec<&[Vec3]> = poses.iter().map(|p| p.as_slice()).collect();
    let got = backend.forward(&id, &refs).expect("forward");
    assert_eq!(got.len(), batch, "one output per pose");
    for (b, pose) in poses.iter().enumerate() {
        let want = forward_one(net, &id, pose, DEFAULT_SEED);
        let err = max_rel_err(&got[b], &want);
        let v = net.config.variant;
        assert!(
            err <= 1e-4,
            "{v} vp={vp} vi={vi} batch item {b}: rel err {err} ({})",
            backend.describe()
        );
    }
}

/// Same vertex counts, different counts in both directions, both variants, default options.
pub fn awkward_sizes(make: &mut Make) {
    for v in [Variant::InstanceNorm, Variant::MaxPool] {
        let net = Network::random(awkward(v), 7);
        let mut backend = make(&net, DEFAULT_SEED);
        matches_reference(backend.as_mut(), &net, 301, 301, 2);
        matches_reference(backend.as_mut(), &net, 173, 259, 2);
        matches_reference(backend.as_mut(), &net, 259, 97, 1);
    }
}

/// Paper-size channel counts at a vertex count that is a multiple of no tile.
pub fn paper_widths(make: &mut Make) {
    let net = Network::random(paper_like(), 3);
    let id = cloud(203, 5);
    let pose = cloud(203, 6);
    let got = make(&net, DEFAULT_SEED)
        .forward(&id, &[&pose])
        .expect("forward");
    let want = forward_one(&net, &id, &pose, DEFAULT_SEED);
    let err = max_rel_err(&got[0], &want);
    assert!(err <= 1e-4, "rel err {err}");
}

/// Reordering the identity's vertices reorders the output the same way (the paper's Fig. 8).
pub fn identity_shuffle_permutes_output(make: &mut Make) {
    for v in [Variant::InstanceNorm, Variant::MaxPool] {
        let net = Network::random(awkward(v), 11);
        let id = cloud(257, 2);
        let pose = cloud(257, 3);
        let perm = SplitMix64::new(5).permutation(id.len());
        let id2: Vec<_> = perm.iter().map(|&i| id[i as usize]).collect();
        // The instance-norm network pairs pose vertex i with identity vertex i, so the pose is
        // permuted the same way to keep the pairing; the max-pool network ignores pose order.
        let pose2: Vec<_> = match v {
            Variant::InstanceNorm => perm.iter().map(|&i| pose[i as usize]).collect(),
            Variant::MaxPool => pose.clone(),
        };
        let mut backend = make(&net, DEFAULT_SEED);
        let a = backend.forward(&id, &[&pose]).expect("forward").remove(0);
        let b = backend.forward(&id2, &[&pose2]).expect("forward").remove(0);
        let a_perm: Vec<_> = perm.iter().map(|&i| a[i as usize]).collect();
        let err = max_abs_err(&b, &a_perm);
        assert!(err <= 1e-5, "{v}: {err}");
    }
}

/// The max-pool network's pose code is a max over vertices: pose order does not matter.
pub fn pose_shuffle_leaves_maxpool_output_unchanged(make: &mut Make) {
    let net = Network::random(awkward(Variant::MaxPool), 12);
    let id = cloud(180, 2);
    let pose = cloud(230, 3);
    let perm = SplitMix64::new(8).permutation(pose.len());
    let pose2: Vec<_> = perm.iter().map(|&i| pose[i as usize]).collect();
    let mut backend = make(&net, DEFAULT_SEED);
    let a = backend.forward(&id, &[&pose]).expect("forward").remove(0);
    let b = backend.forward(&id, &[&pose2]).expect("forward").remove(0);
    let err = max_abs_err(&a, &b);
    assert!(err <= 1e-5, "{err}");
}

/// Calls that reuse buffers or cached plans sized by earlier calls give the same answer again.
pub fn repeated_calls_are_deterministic(make: &mut Make) {
    let net = Network::random(awkward(Variant::InstanceNorm), 2);
    let mut backend = make(&net, DEFAULT_SEED);
    let id = cloud(400, 1);
    let (p1, p2) = (cloud(400, 2), cloud(400, 3));
    let a = backend.forward(&id, &[&p1, &p2]).expect("forward");
    let b = backend.forward(&id, &[&p2]).expect("forward");
    // A larger call in between grows the buffers; the smaller one must still read only its own.
    let _ = backend
        .forward(&cloud(900, 4), &[&cloud(900, 5)])
        .expect("forward");
    let a2 = backend.forward(&id, &[&p1, &p2]).expect("forward");
    assert_eq!(a, a2, "replaying a call is deterministic");
    // Only rounding may differ (statistics are merged over other chunk boundaries in a batch).
    let err = max_rel_err(&a[1], &b[0]);
    assert!(
        err <= 1e-4,
        "a batch item differs from the same pose run alone: {err}"
    );
    assert_ne!(a[0], a[1]);
}

/// Outputs of the PyTorch reference module (tests/data/golden), within 1e-4.
pub fn golden_parity_with_pytorch(make: &mut Make) {
    for name in crate::golden::CASES {
        let case = crate::golden::GoldenCase::load(name).expect("golden case");
        let mut backend = make(&case.weights.network, case.resample_seed);
        let refs: Vec<&[Vec3]> = case.poses.iter().map(|p| p.as_slice()).collect();
        let got = backend.forward(&case.identity, &refs).expect("forward");
        assert_eq!(got.len(), case.outputs.len());
        for (g, want) in got.iter().zip(&case.outputs) {
            let err = max_abs_err(g, want);
            assert!(err <= 1e-4, "{name}: max abs err {err}");
        }
    }
}

/// No poses, poses of different sizes, a NaN: errors, not panics or garbage.
pub fn bad_inputs_are_errors(make: &mut Make) {
    let net = Network::random(awkward(Variant::InstanceNorm), 1);
    let mut backend = make(&net, DEFAULT_SEED);
    let id = cloud(50, 1);
    assert!(backend.forward(&id, &[]).is_err(), "no poses");
    assert!(
        backend
            .forward(&id, &[&cloud(50, 2), &cloud(40, 3)])
            .is_err(),
        "mixed pose sizes"
    );
    let mut bad = cloud(50, 2);
    bad[3].x = f32::NAN;
    assert!(backend.forward(&id, &[&bad]).is_err(), "NaN pose");
    assert!(backend.forward(&bad, &[&id]).is_err(), "NaN identity");
    assert!(backend.forward(&[], &[&id]).is_err(), "empty identity");
}

/// Expands, in a backend's test file, to one `#[test]` per shared check above (named as the check),
/// each building its engine with `$make: fn(&Network, u64) -> Box<dyn Backend>`.
#[macro_export]
macro_rules! backend_parity_tests {
    ($make:path) => {
        $crate::backend_parity_tests!(@each $make;
            awkward_sizes, paper_widths, identity_shuffle_permutes_output,
            pose_shuffle_leaves_maxpool_output_unchanged, repeated_calls_are_deterministic,
            golden_parity_with_pytorch, bad_inputs_are_errors);
    };
    (@each $make:path; $($check:ident),*) => {
        $(
            #[test]
            fn $check() {
                $crate::testing::parity::$check(&mut $make);
            }
        )*
    };
}

//! The GPU forward pass against the CPU reference (lavapipe in CI).

mod common;
use common::*;
use npt_core::reference::forward_one;
use npt_core::resample::DEFAULT_SEED;
use npt_core::{Backend, ModelConfig, Network, Variant};
use npt_gpu::EngineOptions;

/// Awkward widths: nothing a multiple of the 64-wide tiles or the 16-deep reduction.
fn awkward(variant: Variant) -> ModelConfig {
    ModelConfig {
        variant,
        encoder_widths: [17, 40, 67],
        decoder_widths: [70, 33, 3],
    }
}

fn check(variant: Variant, vp: usize, vi: usize, batch: usize, opts: EngineOptions) {
    let net = Network::random(awkward(variant), 7);
    let id = cloud(vi, 1);
    let poses: Vec<_> = (0..batch).map(|b| cloud(vp, 100 + b as u64)).collect();
    let refs: Vec<&[glam::Vec3]> = poses.iter().map(|p| p.as_slice()).collect();
    let mut gpu = engine(&net, opts);
    let got = gpu.forward(&id, &refs).unwrap();
    for (b, pose) in poses.iter().enumerate() {
        let want = forward_one(&net, &id, pose, DEFAULT_SEED);
        let err = max_rel_err(&got[b], &want);
        assert!(
            err <= 1e-4,
            "{variant} vp={vp} vi={vi} batch item {b}: rel err {err}"
        );
    }
}

#[test]
fn instance_norm_matches_reference() {
    check(Variant::InstanceNorm, 301, 301, 2, EngineOptions::default());
}

#[test]
fn maxpool_matches_reference() {
    check(Variant::MaxPool, 301, 301, 2, EngineOptions::default());
}

#[test]
fn different_vertex_counts_both_variants() {
    for v in [Variant::InstanceNorm, Variant::MaxPool] {
        check(v, 173, 259, 2, EngineOptions::default());
        check(v, 259, 97, 1, EngineOptions::default());
    }
}

#[test]
fn vertex_chunks_match_unchunked() {
    // A binding cap of 70 channels x 128 columns forces several chunks, with meshes straddling them.
    let opts = EngineOptions {
        max_binding_bytes: Some(70 * 4 * 128),
        ..Default::default()
    };
    for v in [Variant::InstanceNorm, Variant::MaxPool] {
        check(v, 301, 301, 3, opts.clone());
        check(v, 211, 150, 2, opts.clone());
    }
}

#[test]
fn paper_widths_at_awkward_vertex_count() {
    // Widths 3, 513, 1027 and a vertex count that is not a multiple of any tile.
    let cfg = ModelConfig {
        variant: Variant::InstanceNorm,
        encoder_widths: [64, 128, 1024],
        decoder_widths: [1027, 513, 3],
    };
    let net = Network::random(cfg, 3);
    let id = cloud(203, 5);
    let pose = cloud(203, 6);
    let mut gpu = engine(&net, EngineOptions::default());
    let got = gpu.forward(&id, &[&pose]).unwrap();
    let want = forward_one(&net, &id, &pose, DEFAULT_SEED);
    let err = max_rel_err(&got[0], &want);
    assert!(err <= 1e-4, "rel err {err}");
}

#[test]
fn shuffling_identity_permutes_output() {
    for v in [Variant::InstanceNorm, Variant::MaxPool] {
        let net = Network::random(awkward(v), 11);
        let id = cloud(257, 2);
        let pose = cloud(257, 3);
        let perm = npt_core::resample::SplitMix64::new(5).permutation(id.len());
        let id2: Vec<_> = perm.iter().map(|&i| id[i as usize]).collect();
        // The instance-norm network pairs pose vertex i with identity vertex i, so the pose is
        // permuted the same way to keep the pairing; the max-pool network ignores pose order.
        let pose2: Vec<_> = match v {
            Variant::InstanceNorm => perm.iter().map(|&i| pose[i as usize]).collect(),
            Variant::MaxPool => pose.clone(),
        };
        let mut gpu = engine(&net, EngineOptions::default());
        let a = gpu.forward(&id, &[&pose]).unwrap().remove(0);
        let b = gpu.forward(&id2, &[&pose2]).unwrap().remove(0);
        let a_perm: Vec<_> = perm.iter().map(|&i| a[i as usize]).collect();
        let err = max_abs_err(&b, &a_perm);
        assert!(err <= 1e-5, "{v}: {err}");
    }
}

#[test]
fn buffers_are_reused_between_calls() {
    let net = Network::random(awkward(Variant::InstanceNorm), 2);
    let mut gpu = engine(&net, EngineOptions::default());
    let id = cloud(120, 1);
    let p1 = cloud(120, 2);
    let p2 = cloud(120, 3);
    let a = gpu.forward(&id, &[&p1]).unwrap();
    let b = gpu.forward(&id, &[&p2]).unwrap();
    let a2 = gpu.forward(&id, &[&p1]).unwrap();
    assert_eq!(a, a2, "replaying a cached plan is deterministic");
    assert_ne!(a, b);
}

#[test]
fn golden_parity_with_pytorch() {
    for name in npt_core::golden::CASES {
        let case = npt_core::golden::GoldenCase::load(name).unwrap();
        let opts = EngineOptions {
            resample_seed: case.resample_seed,
            ..Default::default()
        };
        let mut gpu = engine(&case.weights.network, opts);
        let refs: Vec<&[glam::Vec3]> = case.poses.iter().map(|p| p.as_slice()).collect();
        let got = gpu.forward(&case.identity, &refs).unwrap();
        for (g, want) in got.iter().zip(&case.outputs) {
            let err = max_abs_err(g, want);
            assert!(err <= 1e-4, "{name}: max abs err {err}");
        }
    }
}

#[test]
fn mesh_over_the_binding_limit_is_chunked() {
    // A 1024-wide encoder output at 33,000 vertices is 135 MB: more than lavapipe's 128 MiB storage
    // binding. Narrow layers elsewhere keep the test cheap.
    let cfg = ModelConfig {
        variant: Variant::InstanceNorm,
        encoder_widths: [8, 16, 1024],
        decoder_widths: [8, 8, 3],
    };
    let v = 33_000;
    let net = Network::random(cfg, 9);
    let id = cloud(v, 1);
    let pose = cloud(v, 2);
    let mut gpu = engine(&net, EngineOptions::default());
    let limit = gpu.context().max_binding_bytes();
    let bytes = (1027 * v * 4) as u64;
    let got = gpu.forward(&id, &[&pose]).unwrap();
    let (enc_chunks, dec_chunks) = gpu.last_chunks().unwrap();
    if bytes > limit {
        assert!(
            enc_chunks > 1 && dec_chunks > 1,
            "expected chunking: {enc_chunks} {dec_chunks}"
        );
    }
    let want = forward_one(&net, &id, &pose, DEFAULT_SEED);
    let err = max_rel_err(&got[0], &want);
    assert!(
        err <= 1e-4,
        "rel err {err} ({enc_chunks} / {dec_chunks} chunks, binding limit {limit})"
    );
}

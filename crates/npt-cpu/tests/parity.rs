//! The native CPU forward pass against the f64 reference and PyTorch's golden outputs.

mod common;
use common::*;
use glam::Vec3;
use npt_core::reference::forward_one;
use npt_core::resample::DEFAULT_SEED;
use npt_core::{Backend, ModelConfig, Network, Variant};
use npt_cpu::CpuOptions;

/// Awkward widths: nothing a multiple of a SIMD vector or GEMM tile.
fn awkward(variant: Variant) -> ModelConfig {
    ModelConfig {
        variant,
        encoder_widths: [17, 40, 67],
        decoder_widths: [70, 33, 3],
    }
}

fn check(variant: Variant, vp: usize, vi: usize, batch: usize, opts: CpuOptions) {
    let net = Network::random(awkward(variant), 7);
    let id = cloud(vi, 1);
    let poses: Vec<_> = (0..batch).map(|b| cloud(vp, 100 + b as u64)).collect();
    let refs: Vec<&[Vec3]> = poses.iter().map(|p| p.as_slice()).collect();
    let mut cpu = engine(&net, opts);
    let got = cpu.forward(&id, &refs).unwrap();
    assert_eq!(got.len(), batch);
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
    check(Variant::InstanceNorm, 301, 301, 2, CpuOptions::default());
}

#[test]
fn maxpool_matches_reference() {
    check(Variant::MaxPool, 301, 301, 2, CpuOptions::default());
}

#[test]
fn different_vertex_counts_both_variants() {
    for v in [Variant::InstanceNorm, Variant::MaxPool] {
        check(v, 173, 259, 2, CpuOptions::default());
        check(v, 259, 97, 1, CpuOptions::default());
    }
}

#[test]
fn tiny_chunks_match_reference() {
    // 7-row chunks: dozens of chunks per mesh, a ragged last one, statistics merged across all.
    for threads in [1, 3] {
        let opts = CpuOptions {
            chunk_rows: 7,
            threads: Some(threads),
            ..Default::default()
        };
        for v in [Variant::InstanceNorm, Variant::MaxPool] {
            check(v, 301, 301, 3, opts.clone());
            check(v, 211, 150, 3, opts.clone());
        }
    }
}

#[test]
fn one_long_chunk_matches_reference() {
    // A single 1500-row chunk: the statistics' f32 partial sums are flushed to f64 in blocks.
    let opts = CpuOptions {
        chunk_rows: 4096,
        threads: Some(1),
        ..Default::default()
    };
    for v in [Variant::InstanceNorm, Variant::MaxPool] {
        check(v, 1500, 1500, 1, opts.clone());
    }
}

#[test]
fn paper_widths_at_awkward_vertex_count() {
    let cfg = ModelConfig {
        variant: Variant::InstanceNorm,
        encoder_widths: [64, 128, 1024],
        decoder_widths: [1027, 513, 3],
    };
    let net = Network::random(cfg, 3);
    let id = cloud(203, 5);
    let pose = cloud(203, 6);
    let mut cpu = engine(&net, CpuOptions::default());
    let got = cpu.forward(&id, &[&pose]).unwrap();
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
        let mut cpu = engine(&net, CpuOptions::default());
        let a = cpu.forward(&id, &[&pose]).unwrap().remove(0);
        let b = cpu.forward(&id2, &[&pose2]).unwrap().remove(0);
        let a_perm: Vec<_> = perm.iter().map(|&i| a[i as usize]).collect();
        let err = max_abs_err(&b, &a_perm);
        assert!(err <= 1e-5, "{v}: {err}");
    }
}

#[test]
fn shuffling_pose_leaves_maxpool_output_unchanged() {
    let net = Network::random(awkward(Variant::MaxPool), 12);
    let id = cloud(180, 2);
    let pose = cloud(230, 3);
    let perm = npt_core::resample::SplitMix64::new(8).permutation(pose.len());
    let pose2: Vec<_> = perm.iter().map(|&i| pose[i as usize]).collect();
    let mut cpu = engine(&net, CpuOptions::default());
    let a = cpu.forward(&id, &[&pose]).unwrap().remove(0);
    let b = cpu.forward(&id, &[&pose2]).unwrap().remove(0);
    let err = max_abs_err(&a, &b);
    assert!(err <= 1e-5, "{err}");
}

#[test]
fn repeated_calls_are_deterministic_across_thread_counts() {
    let net = Network::random(awkward(Variant::InstanceNorm), 2);
    let id = cloud(400, 1);
    let (p1, p2) = (cloud(400, 2), cloud(400, 3));
    let mut one = engine(
        &net,
        CpuOptions {
            threads: Some(1),
            chunk_rows: 64,
            ..Default::default()
        },
    );
    let mut two = engine(
        &net,
        CpuOptions {
            threads: Some(2),
            chunk_rows: 64,
            ..Default::default()
        },
    );
    let a = one.forward(&id, &[&p1, &p2]).unwrap();
    // Buffers sized by a larger call are reused by a smaller one.
    let _ = one.forward(&cloud(900, 4), &[&cloud(900, 5)]).unwrap();
    let a2 = one.forward(&id, &[&p1, &p2]).unwrap();
    assert_eq!(a, a2);
    // Chunking follows the thread count, which changes rounding only (this random network amplifies
    // f32 rounding to a few 1e-5; each result is within 1e-4 of the reference).
    let b = two.forward(&id, &[&p1, &p2]).unwrap();
    let err = max_rel_err(&a[0], &b[0]).max(max_rel_err(&a[1], &b[1]));
    assert!(err <= 1e-4, "{err}");
    assert_ne!(a[0], a[1]);
}

#[test]
fn golden_parity_with_pytorch() {
    for name in npt_core::golden::CASES {
        let case = npt_core::golden::GoldenCase::load(name).unwrap();
        let opts = CpuOptions {
            resample_seed: case.resample_seed,
            ..Default::default()
        };
        let mut cpu = engine(&case.weights.network, opts);
        let refs: Vec<&[Vec3]> = case.poses.iter().map(|p| p.as_slice()).collect();
        let got = cpu.forward(&case.identity, &refs).unwrap();
        assert_eq!(got.len(), case.outputs.len());
        for (g, want) in got.iter().zip(&case.outputs) {
            let err = max_abs_err(g, want);
            assert!(err <= 1e-4, "{name}: max abs err {err}");
        }
    }
}

#[test]
fn bad_inputs_and_options_are_errors() {
    let net = Network::random(awkward(Variant::InstanceNorm), 1);
    let mut cpu = engine(&net, CpuOptions::default());
    let id = cloud(50, 1);
    assert!(cpu.forward(&id, &[]).is_err());
    assert!(cpu.forward(&id, &[&cloud(50, 2), &cloud(40, 3)]).is_err());
    let mut bad = cloud(50, 2);
    bad[3].x = f32::NAN;
    assert!(cpu.forward(&id, &[&bad]).is_err());
    for opts in [
        CpuOptions {
            threads: Some(0),
            ..Default::default()
        },
        CpuOptions {
            chunk_rows: 0,
            ..Default::default()
        },
    ] {
        assert!(npt_cpu::CpuEngine::new(&net, opts).is_err());
    }
    let mut broken = net.clone();
    broken.decoder[1].weight.pop();
    assert!(npt_cpu::CpuEngine::new(&broken, CpuOptions::default()).is_err());
}

#[test]
fn describe_names_the_engine() {
    let net = Network::random(awkward(Variant::MaxPool), 1);
    let cpu = engine(
        &net,
        CpuOptions {
            threads: Some(2),
            ..Default::default()
        },
    );
    let d = cpu.describe();
    assert!(
        d.starts_with("cpu: native f32 GEMM") && d.ends_with("2 threads"),
        "{d}"
    );
}

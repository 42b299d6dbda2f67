//! The parity checks with the element-wise kernels capped at avx2 (one process per level,
//! since the level is read once).

mod common;
use common::*;
use glam::Vec3;
use npt_core::reference::forward_one;
use npt_core::resample::DEFAULT_SEED;
use npt_core::{Backend, ModelConfig, Network, Variant};
use npt_cpu::CpuOptions;

#[test]
fn avx2_kernels_match_reference() {
    std::env::set_var(npt_cpu::MAX_ISA_ENV, "avx2");
    for variant in [Variant::InstanceNorm, Variant::MaxPool] {
        let cfg = ModelConfig {
            variant,
            encoder_widths: [17, 40, 67],
            decoder_widths: [70, 33, 3],
        };
        let net = Network::random(cfg, 7);
        for (vp, vi) in [(301, 301), (173, 259)] {
            let id = cloud(vi, 1);
            let poses: Vec<_> = (0..2).map(|b| cloud(vp, 100 + b as u64)).collect();
            let refs: Vec<&[Vec3]> = poses.iter().map(|p| p.as_slice()).collect();
            let opts = CpuOptions {
                chunk_rows: 37,
                ..Default::default()
            };
            let mut cpu = engine(&net, opts);
            let got = cpu.forward(&id, &refs).unwrap();
            for (b, pose) in poses.iter().enumerate() {
                let want = forward_one(&net, &id, pose, DEFAULT_SEED);
                let err = max_rel_err(&got[b], &want);
                assert!(err <= 1e-4, "{variant} {vp}/{vi} item {b}: rel err {err}");
            }
            // The cap is honoured (the level may be lower still on a CPU without it).
            assert!(!cpu.describe().contains("AVX-512"), "{}", cpu.describe());
        }
    }
}

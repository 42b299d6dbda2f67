//! The GPU forward pass against the CPU reference and PyTorch (lavapipe in CI). The checks shared
//! with every backend live in `npt_core::testing::parity`; the chunking cases are this engine's own.

mod common;
use common::*;
use npt_core::reference::forward_one;
use npt_core::resample::DEFAULT_SEED;
use npt_core::testing::parity::{self, awkward};
use npt_core::{Backend, ModelConfig, Network, Variant};
use npt_gpu::EngineOptions;

fn make(net: &Network, resample_seed: u64) -> Box<dyn Backend> {
    let opts = EngineOptions {
        resample_seed,
        ..Default::default()
    };
    Box::new(engine(net, opts))
}

npt_core::backend_parity_tests!(make);

#[test]
fn vertex_chunks_match_unchunked() {
    // A binding cap of 70 channels x 128 columns forces several chunks, with meshes straddling them.
    let opts = EngineOptions {
        max_binding_bytes: Some(70 * 4 * 128),
        ..Default::default()
    };
    for v in [Variant::InstanceNorm, Variant::MaxPool] {
        let net = Network::random(awkward(v), 7);
        let mut gpu = engine(&net, opts.clone());
        parity::matches_reference(&mut gpu, &net, 301, 301, 3);
        parity::matches_reference(&mut gpu, &net, 211, 150, 2);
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

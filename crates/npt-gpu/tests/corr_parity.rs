//! The correspondence network on the GPU against the f64 reference and PyTorch (lavapipe in CI; no
//! adapter is a failure, not a skip). The shared checks live in `npt_core::testing::corr_parity`;
//! chunking and batching are this engine's own.

mod common;
use common::*;
use npt_core::corr::{CorrArchitecture, CorrBackend, CorrNetwork};
use npt_core::testing::corr_parity::{awkward, awkward_of, awkward_v2, matches_reference};
use npt_gpu::{EngineOptions, GpuCorrEngine, GpuError};

fn corr_engine(net: &CorrNetwork, opts: EngineOptions) -> GpuCorrEngine {
    match GpuCorrEngine::new(context(), net, opts) {
        Ok(e) => e,
        Err(e) => panic!("GPU corr engine: {e}"),
    }
}

fn make(net: &CorrNetwork) -> Box<dyn CorrBackend> {
    Box::new(corr_engine(net, EngineOptions::default()))
}

npt_core::corr_backend_parity_tests!(make);

fn meshes() -> Vec<Vec<glam::Vec3>> {
    // Three of one count (one batch, meshes straddling chunks), then other counts.
    [301, 301, 301, 211, 4, 1001]
        .iter()
        .enumerate()
        .map(|(k, &v)| cloud(v, 20 + k as u64))
        .collect()
}

#[test]
fn vertex_chunks_match_reference() {
    // A binding cap of 70 channels x 128 columns forces several chunks per batch (corr-v2's
    // pooled codes then combine maxima across chunks and across the meshes a chunk straddles).
    for architecture in CorrArchitecture::ALL {
        let net = CorrNetwork::random(awkward_of(architecture), 7);
        let opts = EngineOptions {
            max_binding_bytes: Some(70 * 4 * 128),
            ..Default::default()
        };
        let mut gpu = corr_engine(&net, opts);
        matches_reference(&mut gpu, &net, &meshes(), 1e-4);
        assert!(gpu.last_chunks().unwrap() > 1, "expected chunking");
    }
}

#[test]
fn chunks_respect_the_workgroup_limit() {
    // Bindings are unbounded here; a cap of 3 workgroups per dimension (192 columns) must split
    // the columns on its own, and the result must not change.
    for architecture in CorrArchitecture::ALL {
        let net = CorrNetwork::random(awkward_of(architecture), 8);
        let opts = EngineOptions {
            max_workgroups_per_dimension: Some(3),
            ..Default::default()
        };
        let mut gpu = corr_engine(&net, opts);
        matches_reference(&mut gpu, &net, &meshes(), 1e-4);
        assert_eq!(gpu.last_chunks(), Some(1001usize.div_ceil(192)));
    }
}

#[test]
fn a_small_memory_budget_splits_batches() {
    // A budget below one mesh's activations: every mesh runs as a batch of its own.
    for architecture in CorrArchitecture::ALL {
        let net = CorrNetwork::random(awkward_of(architecture), 9);
        let opts = EngineOptions {
            memory_budget_bytes: 1,
            ..Default::default()
        };
        let mut gpu = corr_engine(&net, opts);
        assert_eq!(gpu.batch_capacity(301), 1);
        matches_reference(&mut gpu, &net, &meshes(), 1e-4);
    }
}

#[test]
fn batched_meshes_keep_their_own_pooled_codes() {
    // Three meshes of one count in one batch, each different: every one gets what it gets alone,
    // and replaying the plan (its pooled codes zeroed again) gives the same bits.
    let net = CorrNetwork::random(awkward_v2(), 12);
    let mut gpu = corr_engine(&net, EngineOptions::default());
    let m: Vec<Vec<glam::Vec3>> = (0..3).map(|k| cloud(301, 40 + k)).collect();
    let refs: Vec<&[glam::Vec3]> = m.iter().map(|v| v.as_slice()).collect();
    let batched = gpu.canonical(&refs).unwrap();
    assert_eq!(gpu.canonical(&refs).unwrap(), batched, "replay");
    for (k, mesh) in m.iter().enumerate() {
        let alone = gpu.canonical(&[mesh]).unwrap().remove(0);
        let err = max_rel_err(&batched[k], &alone);
        assert!(err <= 1e-4, "mesh {k}: {err}");
    }
    assert_ne!(batched[0], batched[1]);
}

#[test]
fn a_network_that_does_not_match_its_config_is_an_error() {
    let mut net = CorrNetwork::random(awkward(), 1);
    net.convs[3].bias.pop();
    match GpuCorrEngine::new(context(), &net, EngineOptions::default()) {
        Err(GpuError::Network(m)) => assert!(m.contains("conv4"), "{m}"),
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("a short bias must be an error"),
    }
    let mut net = CorrNetwork::random(awkward_v2(), 1);
    if let Some(g) = &mut net.globals {
        g[1].bias.pop();
    }
    match GpuCorrEngine::new(context(), &net, EngineOptions::default()) {
        Err(GpuError::Network(m)) => assert!(m.contains("global6"), "{m}"),
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("a short global bias must be an error"),
    }
}

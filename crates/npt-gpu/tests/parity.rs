//! The GPU forward pass against the CPU reference and PyTorch (lavapipe in CI). The checks shared
//! with every backend live in `npt_core::testing::parity`; the chunking cases are this engine's own.

mod common;
use common::*;
use npt_core::reference::forward_one;
use npt_core::resample::DEFAULT_SEED;
use npt_core::testing::parity::{self, awkward};
use npt_core::{Backend, ModelConfig, Network, Variant};
use npt_gpu::{EngineOptions, MatmulKernel};

fn make(net: &Network, resample_seed: u64) -> Box<dyn Backend> {
    let opts = EngineOptions {
        resample_seed,
        ..Default::default()
    };
    Box::new(engine(net, opts))
}

npt_core::backend_parity_tests!(make);

#[test]
fn software_adapters_run_the_rows_kernel() {
    let net = Network::random(awkward(Variant::InstanceNorm), 3);
    let opts = EngineOptions {
        matmul: MatmulKernel::Auto,
        ..Default::default()
    };
    let gpu = engine(&net, opts);
    let want = if gpu.context().is_software() {
        MatmulKernel::Rows
    } else {
        MatmulKernel::Tiled
    };
    assert_eq!(gpu.matmul_kernel(), want, "{}", gpu.context().describe());
}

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
    // A 1024-wide encoder output at 33,000 vertices is 135 MB. The binding budget is forced to
    // 64 MiB (below every adapter's real limit we know of, lavapipe's 128 MiB included), so the
    // big-mesh path is exercised whatever the adapter. Narrow layers elsewhere keep it cheap.
    let cfg = ModelConfig {
        variant: Variant::InstanceNorm,
        encoder_widths: [8, 16, 1024],
        decoder_widths: [8, 8, 3],
    };
    let v = 33_000;
    let net = Network::random(cfg, 9);
    let id = cloud(v, 1);
    let pose = cloud(v, 2);
    let limit = 64 << 20;
    let opts = EngineOptions {
        max_binding_bytes: Some(limit),
        ..Default::default()
    };
    let mut gpu = engine(&net, opts);
    assert!((1027 * v * 4) as u64 > limit);
    let got = gpu.forward(&id, &[&pose]).unwrap();
    let (enc_chunks, dec_chunks) = gpu.last_chunks().unwrap();
    assert!(
        enc_chunks > 1 && dec_chunks > 1,
        "expected chunking: {enc_chunks} {dec_chunks}"
    );
    let want = forward_one(&net, &id, &pose, DEFAULT_SEED);
    let err = max_rel_err(&got[0], &want);
    assert!(
        err <= 1e-4,
        "rel err {err} ({enc_chunks} / {dec_chunks} chunks, binding limit {limit})"
    );
}

#[test]
fn chunks_respect_the_workgroup_limit() {
    // Bindings are unbounded here; a cap of 3 workgroups per dimension (192 columns) must split
    // the columns on its own, and the result must not change.
    let opts = EngineOptions {
        max_workgroups_per_dimension: Some(3),
        ..Default::default()
    };
    for v in [Variant::InstanceNorm, Variant::MaxPool] {
        let net = Network::random(awkward(v), 5);
        let mut gpu = engine(&net, opts.clone());
        parity::matches_reference(&mut gpu, &net, 500, 433, 2);
        let (enc, dec) = gpu.last_chunks().unwrap();
        assert!(
            enc >= 5 && dec >= 5,
            "{enc} / {dec} chunks for 1000 / 866 columns"
        );
    }
}

#[test]
fn gpu_failures_are_errors_not_panics() {
    let ctx = context();
    // A buffer past the adapter's own limit: a validation error wgpu would otherwise panic on.
    let absurd = ctx.limits.max_buffer_size.saturating_add(1 << 20);
    let err = ctx
        .checked(|| {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("absurd"),
                size: absurd,
                usage: wgpu::BufferUsages::STORAGE,
                mapped_at_creation: false,
            })
        })
        .map(|_| ())
        .unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains(ctx.info.name.trim()),
        "names the adapter: {text}"
    );
    // The failure is consumed: the device still works for the next job.
    let net = Network::random(awkward(Variant::MaxPool), 2);
    let mut gpu = npt_gpu::GpuEngine::new(ctx, &net, EngineOptions::default());
    parity::matches_reference(&mut gpu, &net, 64, 64, 1);
}

//! The tiled convolution kernel (`shaders/matmul.wgsl`, the one real GPUs run) forced on whatever
//! adapter the tests find: on lavapipe, where `MatmulKernel::Auto` picks `matmul_rows.wgsl`, this
//! keeps both kernels checked against the reference.

mod common;
use common::*;
use npt_core::testing::parity::{self, awkward};
use npt_core::{Backend, Network, Variant};
use npt_gpu::{EngineOptions, MatmulKernel};

fn tiled(resample_seed: u64) -> EngineOptions {
    EngineOptions {
        resample_seed,
        matmul: MatmulKernel::Tiled,
        ..Default::default()
    }
}

fn make(net: &Network, resample_seed: u64) -> Box<dyn Backend> {
    Box::new(engine(net, tiled(resample_seed)))
}

npt_core::backend_parity_tests!(make);

#[test]
fn tiled_vertex_chunks_match_the_reference() {
    let opts = EngineOptions {
        max_binding_bytes: Some(70 * 4 * 128),
        ..tiled(npt_core::resample::DEFAULT_SEED)
    };
    for v in [Variant::InstanceNorm, Variant::MaxPool] {
        let net = Network::random(awkward(v), 7);
        let mut gpu = engine(&net, opts.clone());
        parity::matches_reference(&mut gpu, &net, 301, 301, 3);
    }
}

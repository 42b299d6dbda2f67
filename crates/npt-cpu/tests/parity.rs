//! The native CPU forward pass against the f64 reference and PyTorch's golden outputs. The checks
//! shared with every backend live in `npt_core::testing::parity`; chunking and threads are this
//! engine's own.

mod common;
use common::*;
use npt_core::testing::parity::{self, awkward};
use npt_core::{Backend, Network, Variant};
use npt_cpu::CpuOptions;

fn make(net: &Network, resample_seed: u64) -> Box<dyn Backend> {
    let opts = CpuOptions {
        resample_seed,
        ..Default::default()
    };
    Box::new(engine(net, opts))
}

npt_core::backend_parity_tests!(make);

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
            let net = Network::random(awkward(v), 7);
            let mut cpu = engine(&net, opts.clone());
            parity::matches_reference(&mut cpu, &net, 301, 301, 3);
            parity::matches_reference(&mut cpu, &net, 211, 150, 3);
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
        let net = Network::random(awkward(v), 7);
        parity::matches_reference(&mut engine(&net, opts.clone()), &net, 1500, 1500, 1);
    }
}

#[test]
fn thread_counts_change_rounding_only() {
    let net = Network::random(awkward(Variant::InstanceNorm), 2);
    let id = cloud(400, 1);
    let (p1, p2) = (cloud(400, 2), cloud(400, 3));
    let with_threads = |threads| {
        let opts = CpuOptions {
            threads: Some(threads),
            chunk_rows: 64,
            ..Default::default()
        };
        engine(&net, opts).forward(&id, &[&p1, &p2]).unwrap()
    };
    let (a, b) = (with_threads(1), with_threads(2));
    // Chunking follows the thread count, which changes rounding only (this random network amplifies
    // f32 rounding to a few 1e-5; each result is within 1e-4 of the reference).
    let err = max_rel_err(&a[0], &b[0]).max(max_rel_err(&a[1], &b[1]));
    assert!(err <= 1e-4, "{err}");
}

#[test]
fn bad_options_and_weights_are_errors() {
    let net = Network::random(awkward(Variant::InstanceNorm), 1);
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
    let opts = CpuOptions {
        threads: Some(2),
        ..Default::default()
    };
    let d = engine(&net, opts).describe();
    assert!(
        d.starts_with("cpu: native f32 GEMM") && d.ends_with("2 threads"),
        "{d}"
    );
}

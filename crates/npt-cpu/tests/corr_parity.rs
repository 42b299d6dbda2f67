//! The native CPU engine of the correspondence network against the f64 reference and PyTorch's golden
//! outputs. The shared checks live in `npt_core::testing::corr_parity`; chunking and threads are this
//! engine's own.

use npt_core::corr::{CorrArchitecture, CorrBackend, CorrNetwork};
use npt_core::resample::body_cloud as cloud;
use npt_core::testing::corr_parity::{awkward, awkward_of, awkward_v2, matches_reference};
use npt_cpu::{CpuCorrEngine, CpuOptions};

fn engine(net: &CorrNetwork, opts: CpuOptions) -> CpuCorrEngine {
    match CpuCorrEngine::new(net, opts) {
        Ok(e) => e,
        Err(e) => panic!("CPU corr engine: {e}"),
    }
}

fn make(net: &CorrNetwork) -> Box<dyn CorrBackend> {
    Box::new(engine(net, CpuOptions::default()))
}

npt_core::corr_backend_parity_tests!(make);

#[test]
fn tiny_and_long_chunks_match_reference() {
    // 7-row chunks: dozens per mesh, a ragged last one, statistics (and corr-v2's maxima) merged
    // across all; then one 1500-row chunk, whose f32 partial sums are flushed to f64 in blocks.
    for architecture in CorrArchitecture::ALL {
        let net = CorrNetwork::random(awkward_of(architecture), 7);
        let meshes = [cloud(4, 1), cloud(301, 2), cloud(1500, 3)];
        for (chunk_rows, threads) in [(7, 1), (7, 3), (4096, 1)] {
            let opts = CpuOptions {
                chunk_rows,
                threads: Some(threads),
                ..Default::default()
            };
            matches_reference(&mut engine(&net, opts), &net, &meshes, 1e-4);
        }
    }
}

#[test]
fn bad_options_and_weights_are_errors() {
    let net = CorrNetwork::random(awkward(), 1);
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
        assert!(CpuCorrEngine::new(&net, opts).is_err());
    }
    let mut broken = net.clone();
    broken.convs[5].weight.pop();
    let e = CpuCorrEngine::new(&broken, CpuOptions::default())
        .err()
        .expect("a short weight is an error")
        .to_string();
    assert!(e.contains("conv6"), "{e}");
    // corr-v2 without its global convolutions, or with a short one.
    let mut broken = CorrNetwork::random(awkward_v2(), 1);
    if let Some(g) = &mut broken.globals {
        g[0].weight.pop();
    }
    let e = CpuCorrEngine::new(&broken, CpuOptions::default())
        .err()
        .expect("a short global weight is an error")
        .to_string();
    assert!(e.contains("global4"), "{e}");
    broken.globals = None;
    assert!(CpuCorrEngine::new(&broken, CpuOptions::default()).is_err());
}

#[test]
fn describe_names_the_engine() {
    let net = CorrNetwork::random(awkward(), 1);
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

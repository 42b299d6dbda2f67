// Shared by several test binaries; each uses only part of it.
#![allow(dead_code, unused_imports)]
use npt_core::Network;
use npt_cpu::{CpuEngine, CpuOptions};

pub fn engine(net: &Network, opts: CpuOptions) -> CpuEngine {
    match CpuEngine::new(net, opts) {
        Ok(e) => e,
        Err(e) => panic!("CPU engine: {e}"),
    }
}

pub use npt_core::resample::body_cloud as cloud;
pub use npt_core::testing::{max_abs_err, max_rel_err};

/// The reference checks with the element-wise kernels capped at `level` (a [`npt_cpu::MAX_ISA_ENV`] value).
/// The level is read once per process, so each level runs in a test binary of its own.
pub fn capped_isa_matches_reference(level: &str) {
    use npt_core::testing::parity::{awkward, matches_reference};
    use npt_core::{Backend, Network, Variant};
    std::env::set_var(npt_cpu::MAX_ISA_ENV, level);
    for variant in [Variant::InstanceNorm, Variant::MaxPool] {
        let net = Network::random(awkward(variant), 7);
        let opts = CpuOptions {
            chunk_rows: 37,
            ..Default::default()
        };
        let mut cpu = engine(&net, opts);
        matches_reference(&mut cpu, &net, 301, 301, 2);
        matches_reference(&mut cpu, &net, 173, 259, 2);
        // The cap is honoured (the level may be lower still on a CPU without it).
        assert!(!cpu.describe().contains("AVX-512"), "{}", cpu.describe());
    }
}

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

pub use npt_core::testing::{cloud, max_abs_err, max_rel_err};

// Shared by several test binaries; each uses only part of it.
#![allow(dead_code, unused_imports)]
use npt_gpu::{EngineOptions, GpuContext, GpuEngine};

pub use npt_core::resample::body_cloud as cloud;
pub use npt_core::testing::{max_abs_err, max_rel_err};

/// A GPU is required: tests fail loudly instead of skipping when none is found.
pub fn context() -> GpuContext {
    match GpuContext::new(None) {
        Ok(c) => c,
        Err(e) => panic!("GPU tests need an adapter: {e}"),
    }
}

pub fn engine(net: &npt_core::Network, opts: EngineOptions) -> GpuEngine {
    GpuEngine::new(context(), net, opts)
}

//! npt-cpu: the Neural Pose Transfer forward pass on the CPU, in f32.
//!
//! [`CpuEngine`] implements [`npt_core::Backend`]. Every 1x1 convolution is a GEMM (the `gemm`
//! crate; AVX-512 kernels where the CPU has them) over a chunk of vertices, and the work between
//! convolutions (InstanceNorm statistics, SPAdaIN modulation with gamma/beta computed on the fly,
//! ReLU, residual adds) is fused into the passes that feed or follow each GEMM while the chunk is
//! in cache. Chunks run in parallel on the engine's rayon pool, one single-threaded GEMM each.
//! Activations are stored chunk by chunk, channel-major inside a chunk.
//!
//! Two pieces of algebra cut work without changing results beyond rounding: biases in front of an
//! InstanceNorm cancel and are skipped, and in the max-pool variant the pooled encoder features
//! (the same at every vertex) fold into decoder conv1's bias, removing that GEMM.
//!
//! [`CpuCorrEngine`] runs the correspondence network (`corr-v1` and `corr-v2`) with the same kernels,
//! implementing [`npt_core::CorrBackend`].
//!
//! Memory per call: two stored activations of the widest layer for one mesh (poses of a batch run
//! one after another), per-thread chunk scratch, and a copy of the weights. Buffers are kept for
//! the engine's lifetime, sized by the largest mesh seen.

mod corr;
mod engine;
mod kernels;
mod packed;
mod stats;

pub use corr::CpuCorrEngine;
pub use engine::{CpuEngine, CpuOptions, DEFAULT_CHUNK_ROWS};

#[derive(Debug, thiserror::Error)]
pub enum CpuError {
    #[error("invalid network config: {0}")]
    Config(String),
    #[error("network parameters do not match its config: {0}")]
    Shape(String),
    #[error("invalid CPU engine options: {0}")]
    Options(String),
    #[error("cannot start the CPU thread pool: {0}")]
    ThreadPool(#[from] rayon::ThreadPoolBuildError),
}

impl From<CpuError> for npt_core::BackendError {
    fn from(e: CpuError) -> Self {
        npt_core::BackendError::Device(e.to_string())
    }
}

pub use kernels::MAX_ISA_ENV;

/// The vector instruction set the element-wise kernels use on this CPU (the GEMM picks its own,
/// the widest available).
pub fn isa_name() -> &'static str {
    match kernels::isa() {
        kernels::Isa::Avx512 => "AVX-512",
        kernels::Isa::Avx2 => "AVX2",
        kernels::Isa::Baseline => "baseline SIMD",
    }
}

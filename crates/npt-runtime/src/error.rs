//! What can go wrong opening an engine or its weights.

#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    #[error("cannot open a GPU")]
    Gpu(#[source] npt_gpu::GpuError),
    #[error("cannot start the CPU backend")]
    Cpu(#[source] npt_cpu::CpuError),
    #[error("cannot load weights {path}")]
    Weights {
        path: std::path::PathBuf,
        #[source]
        source: npt_core::weights::WeightsError,
    },
}

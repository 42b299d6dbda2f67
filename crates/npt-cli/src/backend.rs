//! Backend choice shared by every command: `--backend auto|gpu|reference` and `--adapter`.

use anyhow::{Context, Result};
use clap::ValueEnum;
use npt_core::reference::CpuReference;
use npt_core::{Backend, Network};
use npt_gpu::{EngineOptions, GpuContext, GpuEngine};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BackendKind {
    /// A real GPU when wgpu finds one, else the fastest CPU path.
    Auto,
    /// WGSL kernels through wgpu (lavapipe counts: it is a Vulkan device).
    Gpu,
    /// The f64 reference loops: slow, the oracle for testing.
    Reference,
}

#[derive(clap::Args, Debug, Clone)]
pub struct BackendArgs {
    /// What runs the network.
    #[arg(long, value_enum, env = "NPT_BACKEND", default_value = "auto")]
    pub backend: BackendKind,
    /// Force a GPU adapter by a substring of its name, backend or type (e.g. "llvmpipe", "nvidia").
    #[arg(long, env = "NPT_ADAPTER")]
    pub adapter: Option<String>,
}

pub fn open(
    args: &BackendArgs,
    network: &Network,
    opts: EngineOptions,
) -> Result<Box<dyn Backend>> {
    match args.backend {
        BackendKind::Reference => Ok(Box::new(CpuReference::new(network.clone()))),
        BackendKind::Gpu | BackendKind::Auto => {
            let ctx = GpuContext::new(args.adapter.as_deref()).context("cannot open a GPU")?;
            Ok(Box::new(GpuEngine::new(ctx, network, opts)))
        }
    }
}

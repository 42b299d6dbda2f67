//! Backend choice shared by every command: `--backend auto|gpu|cpu|reference` and `--adapter`.

use anyhow::{Context, Result};
use clap::ValueEnum;
use npt_core::reference::CpuReference;
use npt_core::{Backend, Network};
use npt_cpu::{CpuEngine, CpuOptions};
use npt_gpu::{EngineOptions, GpuContext, GpuEngine};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BackendKind {
    /// A real GPU when wgpu finds one; the native CPU backend when the only adapter is a software
    /// rasterizer (llvmpipe) or there is none: on such machines it is many times faster.
    Auto,
    /// WGSL kernels through wgpu (lavapipe counts: it is a Vulkan device).
    Gpu,
    /// Native CPU backend: f32 GEMM with fused normalization, all cores.
    Cpu,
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

fn cpu(network: &Network) -> Result<Box<dyn Backend>> {
    Ok(Box::new(
        CpuEngine::new(network, CpuOptions::default()).context("cannot start the CPU backend")?,
    ))
}

pub fn open(
    args: &BackendArgs,
    network: &Network,
    opts: EngineOptions,
) -> Result<Box<dyn Backend>> {
    match args.backend {
        BackendKind::Reference => Ok(Box::new(CpuReference::new(network.clone()))),
        BackendKind::Cpu => cpu(network),
        BackendKind::Gpu => {
            let ctx = GpuContext::new(args.adapter.as_deref()).context("cannot open a GPU")?;
            Ok(Box::new(GpuEngine::new(ctx, network, opts)))
        }
        BackendKind::Auto => match GpuContext::new(args.adapter.as_deref()) {
            // A forced adapter is honoured even when it is a software one.
            Ok(ctx) if !ctx.is_software() || args.adapter.is_some() => {
                Ok(Box::new(GpuEngine::new(ctx, network, opts)))
            }
            _ => cpu(network),
        },
    }
}

//! Backend choice: `auto` prefers a real GPU and falls back to the native CPU backend.

use npt_core::reference::CpuReference;
use npt_core::{Backend, Network};
use npt_cpu::{CpuEngine, CpuOptions};
use npt_gpu::{EngineOptions, GpuContext, GpuEngine};

use crate::error::RuntimeError;
use crate::fallback::{FallbackToCpu, Notice};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum BackendKind {
    /// A real GPU when wgpu finds one; the native CPU backend when the only adapter is a software
    /// rasterizer (llvmpipe) or there is none: on such machines it is many times faster.
    #[default]
    Auto,
    /// WGSL kernels through wgpu (lavapipe counts: it is a Vulkan device).
    Gpu,
    /// Native CPU backend: f32 GEMM with fused normalization, all cores.
    Cpu,
    /// The f64 reference loops: slow, the oracle for testing.
    Reference,
}

/// One GPU adapter as the front ends list it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Adapter {
    /// "name (backend, type)", the text `--adapter` matches against.
    pub description: String,
    /// A software rasterizer (lavapipe, SwiftShader, WARP): `auto` prefers the CPU backend there.
    pub software: bool,
}

/// Every adapter wgpu can see, best first.
pub fn adapters() -> Vec<Adapter> {
    npt_gpu::list_adapters()
        .iter()
        .map(|a| {
            let info = a.get_info();
            Adapter {
                description: npt_gpu::describe(&info),
                software: npt_gpu::is_software(&info),
            }
        })
        .collect()
}

/// `gpu` with the native CPU engine of `network` behind it.
pub(crate) fn fallback(
    gpu: Box<dyn Backend + Send>,
    network: &Network,
    notice: Option<Notice>,
) -> FallbackToCpu {
    let network = network.clone();
    FallbackToCpu::with_cpu(gpu, Box::new(move || cpu(&network)), notice)
}

pub(crate) fn cpu(network: &Network) -> Result<Box<dyn Backend + Send>, RuntimeError> {
    Ok(Box::new(
        CpuEngine::new(network, CpuOptions::default()).map_err(RuntimeError::Cpu)?,
    ))
}

/// Opens the backend `kind` for `network`. `adapter` forces a GPU adapter by a substring of its
/// name; a forced adapter is honoured by `auto` even when it is a software one. With `auto`, a
/// GPU that fails during a job (out of memory, device lost) hands the job to the native CPU
/// backend, and `on_fallback` hears about it once; `gpu` reports the failure as an error.
pub fn open_backend(
    kind: BackendKind,
    adapter: Option<&str>,
    network: &Network,
    on_fallback: Option<Notice>,
) -> Result<Box<dyn Backend + Send>, RuntimeError> {
    let gpu = |ctx| GpuEngine::new(ctx, network, EngineOptions::default());
    match kind {
        BackendKind::Reference => Ok(Box::new(CpuReference::new(network.clone()))),
        BackendKind::Cpu => cpu(network),
        BackendKind::Gpu => {
            let ctx = GpuContext::new(adapter).map_err(RuntimeError::Gpu)?;
            Ok(Box::new(gpu(ctx)))
        }
        BackendKind::Auto => match GpuContext::new(adapter) {
            Ok(ctx) if !ctx.is_software() || adapter.is_some() => {
                Ok(Box::new(fallback(Box::new(gpu(ctx)), network, on_fallback)))
            }
            _ => cpu(network),
        },
    }
}

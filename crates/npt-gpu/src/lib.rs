//! npt-gpu: the Neural Pose Transfer forward pass as WGSL compute shaders on wgpu.
//!
//! [`GpuContext`] picks an adapter (the best one, or `NPT_ADAPTER`), [`GpuEngine`] uploads a network
//! once and runs batches of pose meshes against one identity, implementing
//! [`npt_core::Backend`]; [`GpuCorrEngine`] runs the correspondence network (`corr-v1`, `corr-v2`) with
//! the same kernels (and one of its own, `pooled_bias`), implementing [`npt_core::CorrBackend`]. The kernels live in the workspace's `shaders/` folder.

mod context;
mod corr;
mod engine;
mod error;
mod kernels;
mod params;
mod plan;
pub mod shaders;
mod upload;

pub use context::{describe, is_software, list_adapters, GpuContext, ADAPTER_ENV};
pub use corr::GpuCorrEngine;
pub use engine::{EngineOptions, GpuEngine};
pub use error::GpuError;
pub use kernels::{MatmulKernel, MATMUL_ENV};

//! Compute pipelines for every kernel, built once per device.

use crate::params::{
    ConcatParams, FinalizeParams, MatmulParams, MaxpoolParams, PooledBiasParams, StatsParams,
    PARAM_BYTES,
};
use crate::shaders;
use std::marker::PhantomData;

/// What the matmul kernel applies to its input while loading it (see `shaders/matmul.wgsl`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Prologue {
    Plain = 0,
    NormRelu = 1,
    SpadainRelu = 2,
    ModulateRelu = 3,
}

/// What the matmul kernel applies to its output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Epilogue {
    Plain = 0,
    Residual = 1,
    Tanh2 = 2,
}

/// A compute pipeline whose uniform holds a `P` (see `params.rs`): the plan cannot hand a kernel
/// another kernel's parameters.
pub struct Kernel<P> {
    pub pipeline: wgpu::ComputePipeline,
    pub layout: wgpu::BindGroupLayout,
    params: PhantomData<P>,
}

pub struct Kernels {
    device: wgpu::Device,
    /// Built on first use: a network needs 7 of the 12 combinations, and each costs a shader compile.
    matmul: [std::sync::OnceLock<Kernel<MatmulParams>>; 12],
    pub stats: Kernel<StatsParams>,
    pub finalize: Kernel<FinalizeParams>,
    pub maxpool: Kernel<MaxpoolParams>,
    pub concat_gather: Kernel<ConcatParams>,
    pub concat_pooled: Kernel<ConcatParams>,
    pub pooled_bias: Kernel<PooledBiasParams>,
}

/// Binding 0 is the per-dispatch uniform block (dynamic offset); then storage buffers, `true` = writable.
fn layout(device: &wgpu::Device, label: &str, storage: &[bool]) -> wgpu::BindGroupLayout {
    let mut entries = vec![wgpu::BindGroupLayoutEntry {
        binding: 0,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: true,
            min_binding_size: wgpu::BufferSize::new(PARAM_BYTES as u64),
        },
        count: None,
    }];
    for (k, &rw) in storage.iter().enumerate() {
        entries.push(wgpu::BindGroupLayoutEntry {
            binding: k as u32 + 1,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only: !rw },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        });
    }
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries: &entries,
    })
}

fn kernel<P>(
    device: &wgpu::Device,
    label: &str,
    source: &str,
    storage: &[bool],
    constants: &[(&str, f64)],
) -> Kernel<P> {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let layout = layout(device, label, storage);
    let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(label),
        layout: Some(&pl),
        module: &module,
        entry_point: Some("main"),
        compilation_options: wgpu::PipelineCompilationOptions {
            constants,
            // Every kernel writes its shared memory before reading it.
            zero_initialize_workgroup_memory: false,
        },
        cache: None,
    });
    Kernel {
        pipeline,
        layout,
        params: PhantomData,
    }
}

impl Kernels {
    pub fn new(device: &wgpu::Device) -> Self {
        let concat = |maxpool: bool| {
            kernel(
                device,
                "concat",
                shaders::CONCAT,
                &[false, false, false, false, false, true],
                &[("MAXPOOL", if maxpool { 1.0 } else { 0.0 })],
            )
        };
        Self {
            device: device.clone(),
            matmul: Default::default(),
            stats: kernel(device, "stats", shaders::STATS, &[false, true], &[]),
            finalize: kernel(device, "finalize", shaders::FINALIZE, &[false, true], &[]),
            maxpool: kernel(
                device,
                "maxpool",
                shaders::MAXPOOL,
                &[false, false, true],
                &[],
            ),
            concat_gather: concat(false),
            concat_pooled: concat(true),
            pooled_bias: kernel(
                device,
                "pooled_bias",
                shaders::POOLED_BIAS,
                &[false, false, true],
                &[],
            ),
        }
    }

    pub fn matmul(&self, pro: Prologue, epi: Epilogue) -> &Kernel<MatmulParams> {
        let slot = pro as usize * 3 + epi as usize;
        self.matmul[slot].get_or_init(|| {
            kernel(
                &self.device,
                &format!("matmul {pro:?} {epi:?}"),
                shaders::MATMUL,
                // wb, x, y, stats, modulation, ident, residual
                &[false, false, true, false, false, false, false],
                &[
                    ("PROLOGUE", pro as u32 as f64),
                    ("EPILOGUE", epi as u32 as f64),
                ],
            )
        })
    }
}

//! Compute pipelines for every kernel, built once per device.

use crate::params::{
    ConcatParams, FinalizeParams, MatmulParams, MaxpoolParams, PooledBiasParams, RowsParams,
    StatsParams,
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

/// Which 1x1-convolution kernel a plan records.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MatmulKernel {
    /// `Rows` on software adapters (llvmpipe), `Tiled` elsewhere.
    #[default]
    Auto,
    /// `shaders/matmul.wgsl`: shared-memory tiles, for real GPUs.
    Tiled,
    /// `shaders/matmul_rows.wgsl`: registers and uniform-buffer windows, for llvmpipe.
    Rows,
}

/// Environment variable that forces the convolution kernel: `tiled` or `rows` (anything else: auto).
pub const MATMUL_ENV: &str = "NPT_MATMUL";

impl MatmulKernel {
    /// The kernel `$NPT_MATMUL` names, else `Auto`.
    pub fn from_env() -> Self {
        match std::env::var(MATMUL_ENV).as_deref() {
            Ok("tiled") => Self::Tiled,
            Ok("rows") => Self::Rows,
            _ => Self::Auto,
        }
    }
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
    rows: [std::sync::OnceLock<Kernel<RowsParams>>; 12],
    /// True when plans record `matmul_rows` instead of `matmul` (see [`MatmulKernel`]).
    pub use_rows: bool,
    pub stats: Kernel<StatsParams>,
    pub finalize: Kernel<FinalizeParams>,
    pub maxpool: Kernel<MaxpoolParams>,
    pub concat_gather: Kernel<ConcatParams>,
    pub concat_pooled: Kernel<ConcatParams>,
    pub pooled_bias: Kernel<PooledBiasParams>,
}

/// Binding 0 is the per-dispatch uniform block of `P` (dynamic offset); then storage buffers, `true`
/// = writable; then `windows` uniform buffers bound at fixed offsets.
fn layout<P>(
    device: &wgpu::Device,
    label: &str,
    storage: &[bool],
    windows: usize,
) -> wgpu::BindGroupLayout {
    let mut entries = vec![wgpu::BindGroupLayoutEntry {
        binding: 0,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: true,
            min_binding_size: wgpu::BufferSize::new(std::mem::size_of::<P>() as u64),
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
    for k in 0..windows {
        entries.push(wgpu::BindGroupLayoutEntry {
            binding: (storage.len() + 1 + k) as u32,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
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
    windows: usize,
    constants: &[(&str, f64)],
) -> Kernel<P> {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let layout = layout::<P>(device, label, storage, windows);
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
    /// Pipelines for `device`; `use_rows` picks the convolution kernel plans record.
    pub fn new(device: &wgpu::Device, use_rows: bool) -> Self {
        let concat = |maxpool: bool| {
            kernel(
                device,
                "concat",
                shaders::CONCAT,
                &[false, false, false, false, false, true],
                0,
                &[("MAXPOOL", if maxpool { 1.0 } else { 0.0 })],
            )
        };
        Self {
            device: device.clone(),
            matmul: Default::default(),
            rows: Default::default(),
            use_rows,
            stats: kernel(device, "stats", shaders::STATS, &[false, true], 0, &[]),
            finalize: kernel(
                device,
                "finalize",
                shaders::FINALIZE,
                &[false, true],
                0,
                &[],
            ),
            maxpool: kernel(
                device,
                "maxpool",
                shaders::MAXPOOL,
                &[false, false, true],
                0,
                &[],
            ),
            concat_gather: concat(false),
            concat_pooled: concat(true),
            pooled_bias: kernel(
                device,
                "pooled_bias",
                shaders::POOLED_BIAS,
                &[false, false, true],
                0,
                &[],
            ),
        }
    }

    pub fn matmul(&self, pro: Prologue, epi: Epilogue) -> &Kernel<MatmulParams> {
        // wb, x, y, stats, modulation, ident, residual
        let storage = [false, false, true, false, false, false, false];
        self.variant(
            &self.matmul,
            "matmul",
            shaders::MATMUL,
            &storage,
            0,
            pro,
            epi,
        )
    }

    pub fn matmul_rows(&self, pro: Prologue, epi: Epilogue) -> &Kernel<RowsParams> {
        // wb, x, y, ident, residual; then the weight, statistics and modulation windows
        let storage = [false, false, true, false, false];
        self.variant(
            &self.rows,
            "matmul_rows",
            shaders::MATMUL_ROWS,
            &storage,
            3,
            pro,
            epi,
        )
    }

    /// One (prologue, epilogue) pipeline of a convolution kernel, compiled on first use.
    #[allow(clippy::too_many_arguments)]
    fn variant<'k, P>(
        &self,
        cells: &'k [std::sync::OnceLock<Kernel<P>>; 12],
        name: &str,
        source: &str,
        storage: &[bool],
        windows: usize,
        pro: Prologue,
        epi: Epilogue,
    ) -> &'k Kernel<P> {
        cells[pro as usize * 3 + epi as usize].get_or_init(|| {
            kernel(
                &self.device,
                &format!("{name} {pro:?} {epi:?}"),
                source,
                storage,
                windows,
                &[
                    ("PROLOGUE", pro as u32 as f64),
                    ("EPILOGUE", epi as u32 as f64),
                ],
            )
        })
    }
}

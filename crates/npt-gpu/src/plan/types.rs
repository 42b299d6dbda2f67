//! The plan's vocabulary, shared by its stages: the input shape, one recorded dispatch, the
//! per-chunk buffers of an activation, and shader-sized integers.

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shape {
    pub batch: usize,
    pub pose_verts: usize,
    pub identity_verts: usize,
}

pub struct Dispatch {
    pub pipeline: wgpu::ComputePipeline,
    pub bind_group: wgpu::BindGroup,
    pub offset: u32,
    pub groups: [u32; 3],
    /// Kernel family, for the per-kernel timing breakdown.
    pub label: &'static str,
}

/// Per-chunk activation buffers of one "slot".
pub(super) type Slot = Vec<wgpu::Buffer>;

/// Sizes and offsets as shader `u32`s; `GpuEngine` rejects shapes whose columns do not fit.
pub(super) fn u(x: usize) -> u32 {
    x as u32
}

pub(super) const COPY_DST: wgpu::BufferUsages = wgpu::BufferUsages::COPY_DST;

//! Collects a plan's buffers and dispatches, then packs every dispatch's parameters into one uniform
//! buffer and makes its bind group.

use super::chunking::Chunking;
use super::types::{Dispatch, Slot};
use crate::kernels::{Kernel, Kernels};
use crate::params::PARAM_BYTES;

/// A dispatch before the uniform buffer exists.
struct Pending {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    /// Storage bindings 1.., in order.
    buffers: Vec<wgpu::Buffer>,
    /// Uniform windows bound after the storage buffers: (buffer, byte offset, byte size).
    windows: Vec<Window>,
    params: [u8; PARAM_BYTES],
    /// Bytes of `params` the kernel's block uses.
    param_bytes: usize,
    groups: [u32; 3],
    label: &'static str,
}

pub struct Builder<'a> {
    device: &'a wgpu::Device,
    pub kernels: &'a Kernels,
    /// Meshes per batch.
    pub batch: usize,
    /// Welford partials of one statistics pass, `[chunk, mesh, channel]`; every pass reuses it.
    pub partial: wgpu::Buffer,
    /// Bound where a kernel variant declares a binding it never reads.
    pub placeholder: wgpu::Buffer,
    /// The same for uniform windows: as large as any window a kernel declares.
    pub placeholder_window: wgpu::Buffer,
    pending: Vec<Pending>,
}

impl<'a> Builder<'a> {
    pub fn new(
        device: &'a wgpu::Device,
        kernels: &'a Kernels,
        batch: usize,
        enc: &Chunking,
        dec: &Chunking,
    ) -> Self {
        // Sized for the widest statistics pass of either space.
        let partial_floats = enc.count.max(dec.count) * batch * enc.width.max(dec.width) * 4;
        let copy_dst = wgpu::BufferUsages::COPY_DST;
        Self {
            device,
            kernels,
            batch,
            partial: storage_buffer(device, "partial stats", partial_floats, copy_dst),
            placeholder: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("unused binding"),
                size: 16,
                usage: wgpu::BufferUsages::STORAGE,
                mapped_at_creation: false,
            }),
            placeholder_window: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("unused window"),
                size: MAX_WINDOW_BYTES,
                usage: wgpu::BufferUsages::UNIFORM,
                mapped_at_creation: false,
            }),
            pending: Vec::new(),
        }
    }

    pub fn buffer(&self, label: &str, floats: usize, extra: wgpu::BufferUsages) -> wgpu::Buffer {
        storage_buffer(self.device, label, floats, extra)
    }

    /// One `[width, cols]` buffer per chunk of `space`.
    pub fn slot(
        &self,
        label: &str,
        space: &Chunking,
        width: usize,
        extra: wgpu::BufferUsages,
    ) -> Slot {
        (0..space.count)
            .map(|c| self.buffer(label, width * space.range(c).1, extra))
            .collect()
    }

    /// Records one dispatch of `kernel`; `buffers` fill its storage bindings 1.. in order.
    pub fn push<P: bytemuck::Pod>(
        &mut self,
        kernel: &Kernel<P>,
        label: &'static str,
        params: P,
        buffers: &[&wgpu::Buffer],
        groups: [u32; 3],
    ) {
        self.push_windowed(kernel, label, params, buffers, &[], groups);
    }

    /// [`Builder::push`] with uniform `windows` bound after the storage buffers.
    pub fn push_windowed<P: bytemuck::Pod>(
        &mut self,
        kernel: &Kernel<P>,
        label: &'static str,
        params: P,
        buffers: &[&wgpu::Buffer],
        windows: &[Window],
        groups: [u32; 3],
    ) {
        // Every block fits one slot of the uniform buffer.
        const { assert!(std::mem::size_of::<P>() <= PARAM_BYTES) };
        let mut block = [0u8; PARAM_BYTES];
        let bytes = bytemuck::bytes_of(&params);
        block[..bytes.len()].copy_from_slice(bytes);
        self.pending.push(Pending {
            pipeline: kernel.pipeline.clone(),
            layout: kernel.layout.clone(),
            buffers: buffers.iter().map(|b| (*b).clone()).collect(),
            windows: windows.to_vec(),
            params: block,
            param_bytes: bytes.len(),
            groups,
            label,
        });
    }

    /// The recorded dispatches, bound to one uniform buffer that holds every dispatch's parameters
    /// at offsets aligned for dynamic binding.
    pub fn finish(self, uniform_align: u32) -> Vec<Dispatch> {
        let stride = PARAM_BYTES.max(uniform_align as usize);
        let mut bytes = vec![0u8; stride * self.pending.len().max(1)];
        for (i, d) in self.pending.iter().enumerate() {
            bytes[i * stride..i * stride + PARAM_BYTES].copy_from_slice(&d.params);
        }
        let uniforms = wgpu::util::DeviceExt::create_buffer_init(
            self.device,
            &wgpu::util::BufferInitDescriptor {
                label: Some("dispatch parameters"),
                contents: &bytes,
                usage: wgpu::BufferUsages::UNIFORM,
            },
        );
        self.pending
            .iter()
            .enumerate()
            .map(|(i, d)| d.bind(self.device, &uniforms, (i * stride) as u32))
            .collect()
    }
}

/// Largest uniform window a kernel declares (`shaders/matmul_rows.wgsl`'s weights, 64 KiB: the
/// smallest `maxUniformBufferRange` Vulkan allows is 16 KiB, lavapipe's is 64 KiB).
pub const MAX_WINDOW_BYTES: u64 = 65536;

/// A uniform binding of `size` bytes of `buffer` from byte `offset`.
#[derive(Clone)]
pub struct Window {
    pub buffer: wgpu::Buffer,
    pub offset: u64,
    pub size: u64,
}

/// A storage buffer of `floats` f32 (at least 4: no binding is empty).
fn storage_buffer(
    device: &wgpu::Device,
    label: &str,
    floats: usize,
    extra: wgpu::BufferUsages,
) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: (floats.max(4) * 4) as u64,
        usage: wgpu::BufferUsages::STORAGE | extra,
        mapped_at_creation: false,
    })
}

impl Pending {
    fn bind(&self, device: &wgpu::Device, uniforms: &wgpu::Buffer, offset: u32) -> Dispatch {
        let params = wgpu::BindGroupEntry {
            binding: 0,
            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                buffer: uniforms,
                offset: 0,
                size: wgpu::BufferSize::new(self.param_bytes as u64),
            }),
        };
        let storage = self
            .buffers
            .iter()
            .enumerate()
            .map(|(k, buf)| wgpu::BindGroupEntry {
                binding: k as u32 + 1,
                resource: buf.as_entire_binding(),
            });
        let first_window = self.buffers.len() as u32 + 1;
        let windows = self
            .windows
            .iter()
            .enumerate()
            .map(|(k, w)| wgpu::BindGroupEntry {
                binding: first_window + k as u32,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &w.buffer,
                    offset: w.offset,
                    size: wgpu::BufferSize::new(w.size),
                }),
            });
        let entries: Vec<_> = std::iter::once(params)
            .chain(storage)
            .chain(windows)
            .collect();
        Dispatch {
            pipeline: self.pipeline.clone(),
            bind_group: device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(self.label),
                layout: &self.layout,
                entries: &entries,
            }),
            offset,
            groups: self.groups,
            label: self.label,
        }
    }
}

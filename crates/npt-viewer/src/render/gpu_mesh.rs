//! A [`DrawMesh`] uploaded to the GPU: vertex and index buffers, wireframe and grid lines.

use super::draw_mesh::{DrawMesh, LineVertex};
use bytemuck::Zeroable;
use wgpu::util::DeviceExt;

/// Uploaded copy of one [`DrawMesh`].
pub(super) struct GpuMesh {
    pub version: u64,
    pub vertices: wgpu::Buffer,
    pub indices: wgpu::Buffer,
    pub index_count: u32,
    pub wire: Option<(wgpu::Buffer, u32)>,
    pub grid: wgpu::Buffer,
    pub grid_count: u32,
}

pub(super) fn upload(device: &wgpu::Device, m: &DrawMesh) -> GpuMesh {
    let buffer = |label, contents: &[u8], usage| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents,
            usage,
        })
    };
    let vertex = wgpu::BufferUsages::VERTEX;
    // An empty buffer is not allowed: a degenerate line stands in for an empty wireframe or grid.
    let lines = |v: &[LineVertex]| -> Vec<LineVertex> {
        if v.is_empty() {
            vec![LineVertex::zeroed(); 2]
        } else {
            v.to_vec()
        }
    };
    let grid = lines(&m.grid);
    GpuMesh {
        version: m.version,
        vertices: buffer(
            "npt-viewer vertices",
            bytemuck::cast_slice(&m.vertices),
            vertex,
        ),
        indices: buffer(
            "npt-viewer indices",
            bytemuck::cast_slice(&m.indices),
            wgpu::BufferUsages::INDEX,
        ),
        index_count: m.indices.len() as u32,
        wire: (!m.wire.is_empty()).then(|| {
            (
                buffer("npt-viewer wire", bytemuck::cast_slice(&m.wire), vertex),
                m.wire.len() as u32,
            )
        }),
        grid: buffer("npt-viewer grid", bytemuck::cast_slice(&grid), vertex),
        grid_count: if m.grid.is_empty() {
            0
        } else {
            grid.len() as u32
        },
    }
}

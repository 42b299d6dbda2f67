//! One viewport's offscreen target: multisampled colour and depth, the resolved image the blit
//! reads, the camera uniform, and the mesh uploaded for it.

use super::gpu_mesh::GpuMesh;
use super::layouts::{Bindings, CameraUniform, DEPTH_FORMAT, SCENE_FORMAT};

pub(super) struct ViewTarget {
    pub size: [u32; 2],
    /// Multisampled colour (absent when MSAA is off: then we render into `resolved` directly).
    pub msaa: Option<wgpu::TextureView>,
    pub depth: wgpu::TextureView,
    pub resolved: wgpu::TextureView,
    pub blit_group: wgpu::BindGroup,
    pub camera: wgpu::Buffer,
    pub camera_group: wgpu::BindGroup,
    pub mesh: Option<GpuMesh>,
}

impl ViewTarget {
    /// A target of `size` pixels rendered with `samples` per pixel; `mesh` carries over the upload
    /// of the target it replaces (a resize does not change the mesh).
    pub fn new(
        device: &wgpu::Device,
        bindings: &Bindings,
        samples: u32,
        size: [u32; 2],
        mesh: Option<GpuMesh>,
    ) -> Self {
        let texture =
            |label, format, count, usage| target_texture(device, size, label, format, count, usage);
        let attach = wgpu::TextureUsages::RENDER_ATTACHMENT;
        let resolved = texture(
            "npt-viewer scene",
            SCENE_FORMAT,
            1,
            attach | wgpu::TextureUsages::TEXTURE_BINDING,
        );
        let msaa = (samples > 1).then(|| texture("npt-viewer msaa", SCENE_FORMAT, samples, attach));
        let depth = texture("npt-viewer depth", DEPTH_FORMAT, samples, attach);
        let blit_group = bindings.blit_group(device, &resolved);
        let camera = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("npt-viewer camera"),
            size: std::mem::size_of::<CameraUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let camera_group = bindings.camera_group(device, &camera);
        Self {
            size,
            msaa,
            depth,
            resolved,
            blit_group,
            camera,
            camera_group,
            mesh,
        }
    }
}

/// A 2D texture of the target's size, viewed whole.
fn target_texture(
    device: &wgpu::Device,
    size: [u32; 2],
    label: &str,
    format: wgpu::TextureFormat,
    samples: u32,
    usage: wgpu::TextureUsages,
) -> wgpu::TextureView {
    device
        .create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d {
                width: size[0],
                height: size[1],
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: samples,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        })
        .create_view(&wgpu::TextureViewDescriptor::default())
}

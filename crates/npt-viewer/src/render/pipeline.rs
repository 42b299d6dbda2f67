//! GPU side of the viewports: pipelines, one offscreen target per viewport, uploaded meshes.
//!
//! egui's render pass has no depth buffer (and kittest's none either), so each viewport renders its
//! scene into its own multisampled colour + depth target during `prepare`, and `paint` copies the
//! resolved image into egui's pass with a one-triangle blit.

use super::draw_mesh::{DrawMesh, LineVertex, MeshVertex};
use bytemuck::{Pod, Zeroable};
use std::collections::HashMap;
use wgpu::util::DeviceExt;

const SHADER: &str = include_str!("viewer.wgsl");
/// Offscreen colour: sRGB, so blending, MSAA resolve and shading all happen on linear values.
const SCENE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable, PartialEq)]
pub struct CameraUniform {
    pub view_proj: [[f32; 4]; 4],
    pub eye: [f32; 4],
    pub light: [f32; 4],
    pub base: [f32; 4],
    pub params: [f32; 4],
}

/// Uploaded copy of one [`DrawMesh`].
struct GpuMesh {
    version: u64,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
    wire: Option<(wgpu::Buffer, u32)>,
    grid: wgpu::Buffer,
    grid_count: u32,
}

struct ViewTarget {
    size: [u32; 2],
    /// Multisampled colour (absent when MSAA is off: then we render into `resolved` directly).
    msaa: Option<wgpu::TextureView>,
    depth: wgpu::TextureView,
    resolved: wgpu::TextureView,
    blit_group: wgpu::BindGroup,
    camera: wgpu::Buffer,
    camera_group: wgpu::BindGroup,
    mesh: Option<GpuMesh>,
}

/// Lives in egui-wgpu's `callback_resources`; one per render state.
pub struct ViewerRenderer {
    mesh_pipeline: wgpu::RenderPipeline,
    line_pipeline: wgpu::RenderPipeline,
    blit_pipeline: wgpu::RenderPipeline,
    camera_layout: wgpu::BindGroupLayout,
    blit_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    samples: u32,
    views: HashMap<usize, ViewTarget>,
}

/// What one viewport renders this frame.
pub struct ViewFrame<'a> {
    pub mesh: Option<&'a DrawMesh>,
    pub camera: CameraUniform,
    pub wireframe: bool,
    pub grid: bool,
    pub background: [f64; 3],
}

impl ViewerRenderer {
    /// `target_format` is egui's output format (the blit writes into it).
    pub fn new(
        device: &wgpu::Device,
        adapter: &wgpu::Adapter,
        target_format: wgpu::TextureFormat,
    ) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("npt-viewer"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        // 4x MSAA where both formats allow it (lavapipe does); plain rendering otherwise.
        let samples = if [SCENE_FORMAT, DEPTH_FORMAT].iter().all(|f| {
            adapter
                .get_texture_format_features(*f)
                .flags
                .sample_count_supported(4)
        }) {
            4
        } else {
            1
        };
        let camera_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("npt-viewer camera"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let blit_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("npt-viewer blit"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let scene_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("npt-viewer scene"),
            bind_group_layouts: &[Some(&camera_layout)],
            immediate_size: 0,
        });
        let blit_pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("npt-viewer blit"),
            bind_group_layouts: &[Some(&blit_layout)],
            immediate_size: 0,
        });

        let depth = Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::LessEqual),
            stencil: wgpu::StencilState::default(),
            bias: wgpu::DepthBiasState::default(),
        });
        let multisample = wgpu::MultisampleState {
            count: samples,
            ..Default::default()
        };
        let scene_target = [Some(wgpu::ColorTargetState {
            format: SCENE_FORMAT,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })];

        let mesh_attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x3];
        let mesh_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("npt-viewer mesh"),
            layout: Some(&scene_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_mesh"),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<MeshVertex>() as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &mesh_attrs,
                })],
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleList,
                cull_mode: None,
                ..Default::default()
            },
            depth_stencil: depth.clone(),
            multisample,
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_mesh"),
                compilation_options: Default::default(),
                targets: &scene_target,
            }),
            multiview_mask: None,
            cache: None,
        });

        let line_attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x4, 2 => Float32];
        let line_target = [Some(wgpu::ColorTargetState {
            format: SCENE_FORMAT,
            blend: Some(wgpu::BlendState::ALPHA_BLENDING),
            write_mask: wgpu::ColorWrites::ALL,
        })];
        let line_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("npt-viewer lines"),
            layout: Some(&scene_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_line"),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<LineVertex>() as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &line_attrs,
                })],
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::LineList,
                ..Default::default()
            },
            depth_stencil: depth,
            multisample,
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_line"),
                compilation_options: Default::default(),
                targets: &line_target,
            }),
            multiview_mask: None,
            cache: None,
        });

        let blit_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("npt-viewer blit"),
            layout: Some(&blit_pipeline_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_blit"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            // egui's pass: no depth attachment, one sample (eframe's default; kittest's too).
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some(if target_format.is_srgb() {
                    "fs_blit_linear"
                } else {
                    "fs_blit_encode"
                }),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: target_format,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });

        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("npt-viewer blit"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });

        Self {
            mesh_pipeline,
            line_pipeline,
            blit_pipeline,
            camera_layout,
            blit_layout,
            sampler,
            samples,
            views: HashMap::new(),
        }
    }

    fn create_target(
        &self,
        device: &wgpu::Device,
        size: [u32; 2],
        mesh: Option<GpuMesh>,
    ) -> ViewTarget {
        let extent = wgpu::Extent3d {
            width: size[0],
            height: size[1],
            depth_or_array_layers: 1,
        };
        let texture = |label, format, samples, usage| {
            device
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size: extent,
                    mip_level_count: 1,
                    sample_count: samples,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage,
                    view_formats: &[],
                })
                .create_view(&wgpu::TextureViewDescriptor::default())
        };
        let attach = wgpu::TextureUsages::RENDER_ATTACHMENT;
        let resolved = texture(
            "npt-viewer scene",
            SCENE_FORMAT,
            1,
            attach | wgpu::TextureUsages::TEXTURE_BINDING,
        );
        let msaa = (self.samples > 1)
            .then(|| texture("npt-viewer msaa", SCENE_FORMAT, self.samples, attach));
        let depth = texture("npt-viewer depth", DEPTH_FORMAT, self.samples, attach);
        let blit_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("npt-viewer blit"),
            layout: &self.blit_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&resolved),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(&self.sampler),
                },
            ],
        });
        let camera = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("npt-viewer camera"),
            size: std::mem::size_of::<CameraUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let camera_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("npt-viewer camera"),
            layout: &self.camera_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: camera.as_entire_binding(),
            }],
        });
        ViewTarget {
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

    /// Renders viewport `slot` into its offscreen target (size in physical pixels).
    pub fn render(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        slot: usize,
        size: [u32; 2],
        frame: &ViewFrame<'_>,
    ) {
        let (mesh_pipeline, line_pipeline) = (&self.mesh_pipeline, &self.line_pipeline);
        let stale = self
            .views
            .get(&slot)
            .is_none_or(|v| v.size != size.map(|s| s.max(1)));
        if stale {
            let mesh = self.views.remove(&slot).and_then(|v| v.mesh);
            let view = self.create_target(device, size.map(|s| s.max(1)), mesh);
            self.views.insert(slot, view);
        }
        let Some(target) = self.views.get_mut(&slot) else {
            return;
        };
        match frame.mesh {
            None => target.mesh = None,
            Some(m) if target.mesh.as_ref().map(|g| g.version) != Some(m.version) => {
                target.mesh = Some(upload(device, m));
            }
            Some(_) => {}
        }
        queue.write_buffer(&target.camera, 0, bytemuck::bytes_of(&frame.camera));

        let [r, g, b] = frame.background;
        let (view, resolve_target) = match &target.msaa {
            Some(msaa) => (msaa, Some(&target.resolved)),
            None => (&target.resolved, None),
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("npt-viewer scene"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                resolve_target,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a: 1.0 }),
                    // The multisampled image is only needed until it is resolved.
                    store: if target.msaa.is_some() {
                        wgpu::StoreOp::Discard
                    } else {
                        wgpu::StoreOp::Store
                    },
                },
                depth_slice: None,
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &target.depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            ..Default::default()
        });
        let Some(mesh) = &target.mesh else {
            return;
        };
        pass.set_bind_group(0, &target.camera_group, &[]);
        pass.set_pipeline(mesh_pipeline);
        pass.set_vertex_buffer(0, mesh.vertices.slice(..));
        pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..mesh.index_count, 0, 0..1);
        pass.set_pipeline(line_pipeline);
        if frame.grid {
            pass.set_vertex_buffer(0, mesh.grid.slice(..));
            pass.draw(0..mesh.grid_count, 0..1);
        }
        if let (true, Some((wire, count))) = (frame.wireframe, &mesh.wire) {
            pass.set_vertex_buffer(0, wire.slice(..));
            pass.draw(0..*count, 0..1);
        }
    }

    /// Copies viewport `slot`'s image into egui's pass (whose viewport egui set to the callback rect).
    pub fn blit(&self, pass: &mut wgpu::RenderPass<'static>, slot: usize) {
        if let Some(target) = self.views.get(&slot) {
            pass.set_pipeline(&self.blit_pipeline);
            pass.set_bind_group(0, &target.blit_group, &[]);
            pass.draw(0..3, 0..1);
        }
    }
}

fn upload(device: &wgpu::Device, m: &DrawMesh) -> GpuMesh {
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

//! GPU side of the viewports: pipelines, one offscreen target per viewport, uploaded meshes.
//!
//! egui's render pass has no depth buffer (and kittest's none either), so each viewport renders its
//! scene into its own multisampled colour + depth target during `prepare`, and `paint` copies the
//! resolved image into egui's pass with a one-triangle blit.

use super::draw_mesh::{DrawMesh, LineVertex, MeshVertex};
use super::gpu_mesh::upload;
use super::layouts::{Bindings, CameraUniform, DEPTH_FORMAT, SCENE_FORMAT};
use super::target::ViewTarget;
use std::collections::HashMap;

const SHADER: &str = include_str!("viewer.wgsl");
/// Lives in egui-wgpu's `callback_resources`; one per render state.
pub struct ViewerRenderer {
    mesh_pipeline: wgpu::RenderPipeline,
    line_pipeline: wgpu::RenderPipeline,
    blit_pipeline: wgpu::RenderPipeline,
    bindings: Bindings,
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
        let samples = msaa_samples(adapter);
        let bindings = Bindings::new(device);
        let scene = ScenePipeline {
            module: &module,
            layout: &device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("npt-viewer scene"),
                bind_group_layouts: &[Some(&bindings.camera)],
                immediate_size: 0,
            }),
            samples,
        };
        Self {
            mesh_pipeline: scene.mesh(device),
            line_pipeline: scene.lines(device),
            blit_pipeline: blit_pipeline(device, &module, &bindings.blit, target_format),
            bindings,
            samples,
            views: HashMap::new(),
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
        // A zero-sized texture is invalid: a collapsed viewport renders one pixel.
        let size = size.map(|s| s.max(1));
        if self.views.get(&slot).is_none_or(|v| v.size != size) {
            let mesh = self.views.remove(&slot).and_then(|v| v.mesh);
            let view = ViewTarget::new(device, &self.bindings, self.samples, size, mesh);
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

/// 4x MSAA where both offscreen formats allow it (lavapipe does); plain rendering otherwise.
fn msaa_samples(adapter: &wgpu::Adapter) -> u32 {
    let supported = [SCENE_FORMAT, DEPTH_FORMAT].iter().all(|f| {
        adapter
            .get_texture_format_features(*f)
            .flags
            .sample_count_supported(4)
    });
    if supported {
        4
    } else {
        1
    }
}

/// What the mesh and line pipelines share: the shader, the camera's pipeline layout, the
/// offscreen formats with depth testing, and the sample count.
struct ScenePipeline<'a> {
    module: &'a wgpu::ShaderModule,
    layout: &'a wgpu::PipelineLayout,
    samples: u32,
}

impl ScenePipeline<'_> {
    /// Shaded, opaque triangles; no culling, as the shader lights both sides (meshes do not always
    /// wind their faces consistently).
    fn mesh(&self, device: &wgpu::Device) -> wgpu::RenderPipeline {
        let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x3];
        self.build(
            device,
            "npt-viewer mesh",
            ("vs_mesh", "fs_mesh"),
            wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<MeshVertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &attributes,
            },
            wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleList,
                cull_mode: None,
                ..Default::default()
            },
            None,
        )
    }

    /// Wireframe and grid lines, alpha-blended over the mesh.
    fn lines(&self, device: &wgpu::Device) -> wgpu::RenderPipeline {
        let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x4, 2 => Float32];
        self.build(
            device,
            "npt-viewer lines",
            ("vs_line", "fs_line"),
            wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<LineVertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &attributes,
            },
            wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::LineList,
                ..Default::default()
            },
            Some(wgpu::BlendState::ALPHA_BLENDING),
        )
    }

    fn build(
        &self,
        device: &wgpu::Device,
        label: &str,
        (vs, fs): (&str, &str),
        vertex: wgpu::VertexBufferLayout<'_>,
        primitive: wgpu::PrimitiveState,
        blend: Option<wgpu::BlendState>,
    ) -> wgpu::RenderPipeline {
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(label),
            layout: Some(self.layout),
            vertex: wgpu::VertexState {
                module: self.module,
                entry_point: Some(vs),
                compilation_options: Default::default(),
                buffers: &[Some(vertex)],
            },
            primitive,
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::LessEqual),
                stencil: wgpu::StencilState::default(),
                bias: wgpu::DepthBiasState::default(),
            }),
            multisample: wgpu::MultisampleState {
                count: self.samples,
                ..Default::default()
            },
            fragment: Some(wgpu::FragmentState {
                module: self.module,
                entry_point: Some(fs),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: SCENE_FORMAT,
                    blend,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        })
    }
}

/// Copies a resolved offscreen image into egui's pass, in egui's `target_format`.
fn blit_pipeline(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    blit_layout: &wgpu::BindGroupLayout,
    target_format: wgpu::TextureFormat,
) -> wgpu::RenderPipeline {
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("npt-viewer blit"),
        bind_group_layouts: &[Some(blit_layout)],
        immediate_size: 0,
    });
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("npt-viewer blit"),
        layout: Some(&layout),
        vertex: wgpu::VertexState {
            module,
            entry_point: Some("vs_blit"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        primitive: wgpu::PrimitiveState::default(),
        // egui's pass: no depth attachment, one sample (eframe's default; kittest's too).
        depth_stencil: None,
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module,
            // An sRGB target encodes on write; otherwise the shader encodes.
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
    })
}

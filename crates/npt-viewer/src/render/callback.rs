//! The egui-wgpu paint callback of one viewport: render offscreen in `prepare`, blit in `paint`.

use super::draw_mesh::DrawMesh;
use super::layouts::CameraUniform;
use super::pipeline::{ViewFrame, ViewerRenderer};
use std::sync::Arc;

pub struct ViewportCallback {
    pub slot: usize,
    pub mesh: Option<Arc<DrawMesh>>,
    pub camera: CameraUniform,
    pub wireframe: bool,
    pub grid: bool,
    pub background: [f64; 3],
    /// The callback rect in points; the offscreen target is this times pixels-per-point.
    pub size_points: [f32; 2],
}

impl egui_wgpu::CallbackTrait for ViewportCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        screen: &egui_wgpu::ScreenDescriptor,
        encoder: &mut wgpu::CommandEncoder,
        resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        let Some(renderer) = resources.get_mut::<ViewerRenderer>() else {
            return Vec::new();
        };
        let size = self
            .size_points
            .map(|s| (s * screen.pixels_per_point).round().max(1.0) as u32);
        let frame = ViewFrame {
            mesh: self.mesh.as_deref(),
            camera: self.camera,
            wireframe: self.wireframe,
            grid: self.grid,
            background: self.background,
        };
        renderer.render(device, queue, encoder, self.slot, size, &frame);
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &egui_wgpu::CallbackResources,
    ) {
        if let Some(renderer) = resources.get::<ViewerRenderer>() {
            renderer.blit(pass, self.slot);
        }
    }
}

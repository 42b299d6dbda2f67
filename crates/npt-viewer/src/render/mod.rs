//! The viewer's own wgpu rendering, drawn inside egui through paint callbacks.

mod callback;
mod draw_mesh;
mod gpu_mesh;
mod layouts;
mod pipeline;
mod target;

pub use callback::ViewportCallback;
pub use draw_mesh::{DrawMesh, LineVertex, MeshVertex};
pub use layouts::CameraUniform;
pub use pipeline::{ViewFrame, ViewerRenderer};

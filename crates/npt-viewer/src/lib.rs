//! npt-viewer: pose, identity and result side by side, with the transfer running live.
//!
//! The app state ([`ViewerApp`]) is built from an eframe creation context that carries a wgpu
//! render state, so the same code runs in a native window and headless under `egui_kittest`.

pub mod animation;
pub mod app;
pub mod camera;
pub mod inputs;
pub mod insight;
pub mod panels;
pub mod render;
pub mod samples;
pub mod screenshot;
pub mod worker;

pub use app::{SampleChoice, Settings, ViewerApp, ViewerError, ViewerOptions};
pub use worker::WorkerConfig;

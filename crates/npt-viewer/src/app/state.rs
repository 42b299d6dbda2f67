//! What the app reports to panels and tests: backend status, message levels, the last result
//! and the last frame's layout.

use npt_mesh::Mesh;
use npt_runtime::Route;
use std::time::Duration;

#[derive(Debug, Clone)]
pub enum BackendStatus {
    Starting,
    Ready {
        backend: String,
        weights: String,
        note: Option<String>,
    },
    Unavailable(String),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info,
    Error,
}

/// The last transfer shown in the result viewport.
#[derive(Debug, Clone)]
pub struct TransferResult {
    pub mesh: Mesh,
    pub elapsed: Duration,
    /// Against the ground truth, when the pair has one.
    pub errors: Option<Vec<f32>>,
    pub pmd: Option<f64>,
    pub mean_distance: Option<f64>,
    /// Colour scale of the heat map (world units).
    pub error_scale: f32,
    /// Edge-length distortion of the result against the identity mesh, on the network route
    /// before any refinement (needs no ground truth; above `npt_runtime::DISTORTION_WARNING` the
    /// viewer warns).
    pub edge_distortion: Option<f64>,
    /// The same figure for the mesh shown (the refined one when refinement is on).
    pub shown_edge_distortion: Option<f64>,
    /// How the result was made (`None`: not known, e.g. before the worker answered).
    pub route: Option<Route>,
}

/// Screen rects of the last frame, for tests and the drop target.
#[derive(Debug, Clone, Copy)]
pub struct Layout {
    pub viewports: [egui::Rect; 3],
    /// The status bar, its whole width (its text changes from run to run).
    pub status: egui::Rect,
    /// The control panel's lines naming the backend and model (they differ between machines).
    pub backend: egui::Rect,
}

impl Default for Layout {
    fn default() -> Self {
        Self {
            viewports: [egui::Rect::NOTHING; 3],
            status: egui::Rect::NOTHING,
            backend: egui::Rect::NOTHING,
        }
    }
}

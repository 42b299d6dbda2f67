//! What the viewer is started with: command-line options, the start sample, and the UI's
//! switches ([`Settings`]).

use crate::camera::UpAxis;
use crate::worker::WorkerConfig;
use npt_core::correspondence::Correspondence;
use npt_geom::facing::FacingChoice;
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    #[error("the viewer needs eframe's wgpu renderer (no wgpu render state was given)")]
    NoWgpu,
}

/// Which kit sample to show at start.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleChoice {
    /// A benchmark pair drawn from the options' seed.
    Random,
    /// Benchmark pair N.
    Benchmark(usize),
}

impl std::str::FromStr for SampleChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "random" => Ok(Self::Random),
            n => n
                .parse()
                .map(Self::Benchmark)
                .map_err(|_| format!("{s:?}: expected `random` or a benchmark pair number")),
        }
    }
}

#[derive(Debug, Clone, Default)]
pub struct ViewerOptions {
    pub pose: Option<PathBuf>,
    pub identity: Option<PathBuf>,
    pub animation: Option<PathBuf>,
    pub sample: Option<SampleChoice>,
    pub kit: Option<PathBuf>,
    pub worker: WorkerConfig,
    /// Save a PNG of the window once the first transfer is shown, then close.
    pub screenshot: Option<PathBuf>,
    /// Seeds "random pair" (and `SampleChoice::Random`).
    pub seed: u64,
    /// Initial switches (colouring, wireframe, …).
    pub settings: Settings,
}

/// Up axis of one input as chosen in the UI.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum UpChoice {
    /// By file type, as `npt transfer --up auto`: Y for glTF, Z for OBJ and kit bodies.
    #[default]
    Auto,
    Y,
    Z,
}

impl UpChoice {
    pub fn resolve(self, natural: UpAxis) -> UpAxis {
        match self {
            UpChoice::Auto => natural,
            UpChoice::Y => UpAxis::Y,
            UpChoice::Z => UpAxis::Z,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    pub auto_transfer: bool,
    /// Refine results onto the identity's surface (`npt_deform::refine`, as `npt transfer` does).
    pub refine: bool,
    pub color_by_index: bool,
    pub shuffle_identity: bool,
    pub shuffle_pose: bool,
    /// Gaussian pose noise, standard deviation in % of the pose's bounding-box diagonal.
    pub noise_percent: f32,
    pub heat_map: bool,
    pub wireframe: bool,
    pub grid: bool,
    pub linked: bool,
    pub pose_up: UpChoice,
    pub identity_up: UpChoice,
    /// Which way each body faces; `auto` finds it as `npt transfer --facing auto` does.
    pub pose_facing: FacingChoice,
    pub identity_facing: FacingChoice,
    /// Where the identity's vertices are on the pose mesh (`npt transfer --correspondence`): it
    /// picks the route of each transfer.
    pub correspondence: Correspondence,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            auto_transfer: true,
            refine: true,
            color_by_index: false,
            shuffle_identity: false,
            shuffle_pose: false,
            noise_percent: 0.0,
            heat_map: false,
            wireframe: false,
            grid: true,
            linked: true,
            pose_up: UpChoice::Auto,
            identity_up: UpChoice::Auto,
            pose_facing: FacingChoice::Auto,
            identity_facing: FacingChoice::Auto,
            correspondence: Correspondence::Auto,
        }
    }
}

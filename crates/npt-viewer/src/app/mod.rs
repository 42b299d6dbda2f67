//! The viewer's state. Everything a panel shows is derived here from the two inputs and the
//! settings; panels only read it and call the `set_*` / `refresh_*` methods.
//!
//! The `impl ViewerApp` is split by concern: `sources` picks the inputs, `derive` turns them
//! into what the network sees, `transfer` runs jobs on the worker and shows their results,
//! `view` frames and colours the viewports, and `frame` is the frame loop (the only part of the
//! app that calls into the panels).

mod derive;
mod frame;
mod options;
mod parts;
mod sources;
mod state;
mod transfer;
mod view;

pub use options::{SampleChoice, Settings, UpChoice, ViewerError, ViewerOptions};
pub use state::{BackendStatus, Layout, Level, TransferResult};

use crate::animation::Animation;
use crate::camera::OrbitCamera;
use crate::inputs::{Input, Loader, Slot};
use crate::render::ViewerRenderer;
use crate::samples::Samples;
use crate::screenshot::Screenshots;
use crate::worker::{Placement, Worker};
use npt_geom::facing::Facing;
use npt_mesh::random::SplitMix64;
use npt_mesh::Mesh;
use parts::{Derived, View};
use std::time::{Duration, Instant};

/// Viewport order, left to right.
pub const POSE: usize = 0;
pub const IDENTITY: usize = 1;
pub const RESULT: usize = 2;
pub const VIEW_NAMES: [&str; 3] = ["Pose", "Identity", "Result"];

pub struct ViewerApp {
    pub(crate) ctx: egui::Context,
    worker: Worker,
    pub(crate) backend: BackendStatus,
    pub(crate) loader: Loader,
    pub(crate) samples: Result<Samples, String>,
    pub(crate) benchmark_index: usize,
    rng: SplitMix64,
    pub(crate) pose: Option<Input>,
    pub(crate) identity: Option<Input>,
    animation: Option<Animation>,
    settings: Settings,
    pub(crate) derived: Derived,
    pub(crate) result: Option<TransferResult>,
    next_job: u64,
    pub(crate) pending: Option<u64>,
    shown_job: u64,
    pub(crate) views: [View; 3],
    cameras: [OrbitCamera; 3],
    fitted: Option<f32>,
    /// Set when the cameras should be refitted; done by the viewports once they know their aspect.
    fit_pending: bool,
    aspect: f32,
    pub(crate) messages: Vec<(Level, String)>,
    path_input: String,
    pub(crate) screenshots: Screenshots,
    layout: Layout,
    frames_since_result: u32,
    /// Facings the worker used for the current inputs, and on which route: `auto` runs detection
    /// once per input pair (and route), later jobs reuse its answer. Cleared when an input, a
    /// facing or the correspondence changes.
    pub(crate) placed: Option<Placement>,
}

impl ViewerApp {
    /// Builds the app on eframe's wgpu render state (the native window's, or kittest's headless one).
    pub fn new(
        cc: &eframe::CreationContext<'_>,
        options: ViewerOptions,
    ) -> Result<Self, ViewerError> {
        let rs = cc.wgpu_render_state.as_ref().ok_or(ViewerError::NoWgpu)?;
        let renderer = ViewerRenderer::new(&rs.device, &rs.adapter, rs.target_format);
        rs.renderer.write().callback_resources.insert(renderer);

        let ctx = cc.egui_ctx.clone();
        let wake = {
            let ctx = ctx.clone();
            move || ctx.request_repaint()
        };
        let worker = Worker::spawn(options.worker.clone(), wake.clone());
        let mut app = Self {
            ctx: ctx.clone(),
            worker,
            backend: BackendStatus::Starting,
            loader: Loader::new(wake),
            samples: Samples::load(options.kit.as_deref()),
            benchmark_index: 0,
            rng: SplitMix64::new(options.seed),
            pose: None,
            identity: None,
            animation: None,
            settings: options.settings.clone(),
            derived: Derived::default(),
            result: None,
            next_job: 1,
            pending: None,
            shown_job: 0,
            views: Default::default(),
            cameras: [OrbitCamera::default(); 3],
            fitted: None,
            fit_pending: false,
            aspect: 0.75,
            messages: Vec::new(),
            path_input: String::new(),
            screenshots: Screenshots::new(options.screenshot.clone()),
            layout: Layout::default(),
            frames_since_result: 0,
            placed: None,
        };
        if let Some(e) = app.samples.as_ref().err().cloned() {
            app.message(Level::Error, e);
        }
        match options.sample {
            Some(SampleChoice::Random) => app.random_pair(),
            Some(SampleChoice::Benchmark(i)) => app.benchmark_pair(i),
            None => {}
        }
        for (slot, path) in [
            (Slot::Pose, &options.pose),
            (Slot::Identity, &options.identity),
        ] {
            if let Some(p) = path {
                match crate::inputs::load_input(p) {
                    Ok(input) => app.set_input(slot, input),
                    Err(e) => app.message(Level::Error, crate::worker::chain(&e)),
                }
            }
        }
        if let Some(p) = &options.animation {
            match crate::animation::load_sequence(p) {
                Ok(seq) => app.set_animation(seq),
                Err(e) => app.message(Level::Error, e),
            }
        }
        Ok(app)
    }

    // ---- read-only views for panels and tests ----

    pub fn layout(&self) -> Layout {
        self.layout
    }

    pub fn backend(&self) -> &BackendStatus {
        &self.backend
    }

    pub fn result(&self) -> Option<&TransferResult> {
        self.result.as_ref()
    }

    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    pub fn messages(&self) -> &[(Level, String)] {
        &self.messages
    }

    /// Facings (identity, pose) the current result was made with, once the worker answered.
    pub fn placed(&self) -> Option<(Facing, Facing)> {
        self.placed.map(|p| (p.identity, p.pose))
    }

    /// How many transfer pipelines the worker has built (one per identity and settings).
    pub fn pipelines_built(&self) -> usize {
        self.worker.pipelines_built()
    }

    /// The identity as the network sees it (after the optional shuffle).
    pub fn network_identity(&self) -> Option<&Mesh> {
        self.derived.identity.as_ref()
    }

    /// While "shuffle identity vertex order" is on: shuffled vertex `j` is input vertex `perm[j]`.
    pub fn identity_permutation(&self) -> Option<&[u32]> {
        self.derived.identity_perm.as_deref()
    }

    pub fn animation(&self) -> Option<&Animation> {
        self.animation.as_ref()
    }

    /// True while a transfer, a batch frame or a file load is outstanding.
    pub fn busy(&self) -> bool {
        matches!(self.backend, BackendStatus::Starting)
            || self.pending.is_some()
            || self.loader.busy()
            || self
                .animation
                .as_ref()
                .is_some_and(|a| a.batch.is_some() && a.done() < a.len())
    }

    /// Blocks until the worker and loaders are idle (tests and `--screenshot` use this; the UI
    /// itself only polls).
    pub fn wait_idle(&mut self, timeout: Duration) -> Result<(), String> {
        let deadline = Instant::now() + timeout;
        while self.busy() {
            let now = Instant::now();
            if now >= deadline {
                return Err(format!(
                    "still busy after {timeout:?} (backend {:?}, pending {:?})",
                    self.backend, self.pending
                ));
            }
            let slice = (deadline - now).min(Duration::from_millis(50));
            if self.loader.busy() {
                if let Some(l) = self.loader.recv_timeout(slice) {
                    self.on_loaded(l);
                }
            } else if let Some(r) = self.worker.recv_timeout(slice) {
                self.on_reply(r);
            }
        }
        if let BackendStatus::Unavailable(e) = &self.backend {
            return Err(e.clone());
        }
        Ok(())
    }

    pub(crate) fn message(&mut self, level: Level, text: impl Into<String>) {
        let text = text.into();
        match level {
            Level::Error => log_line("error", &text),
            Level::Info => log_line("info", &text),
        }
        self.messages.push((level, text));
        // A long session should not grow without bound; the status bar shows the newest.
        if self.messages.len() > 50 {
            self.messages.remove(0);
        }
    }
}

fn log_line(level: &str, text: &str) {
    eprintln!("npt-viewer {level}: {text}");
}

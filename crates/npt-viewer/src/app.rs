//! The viewer's state and its frame loop. Everything a panel shows is derived here from the two
//! inputs and the settings; panels only read it and call the `set_*` / `refresh_*` methods.

use crate::animation::{Animation, Sequence};
use crate::camera::{OrbitCamera, UpAxis, UpAxisExt};
use crate::inputs::{Input, Loaded, Loader, Slot};
use crate::insight;
use crate::render::{DrawMesh, ViewerRenderer};
use crate::samples::{KitSelection, Samples};
use crate::screenshot::Screenshots;
use crate::worker::{Job, Reply, Worker, WorkerConfig};
use glam::Vec3;
use npt_core::resample::SplitMix64;
use npt_core::transfer::TransferOptions;
use npt_core::Mesh;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Viewport order, left to right.
pub const POSE: usize = 0;
pub const IDENTITY: usize = 1;
pub const RESULT: usize = 2;
pub const VIEW_NAMES: [&str; 3] = ["Pose", "Identity", "Result"];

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
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            auto_transfer: true,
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
        }
    }
}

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
}

/// The inputs as the network sees them: after shuffles and noise.
#[derive(Default)]
pub(crate) struct Derived {
    pub identity: Option<Mesh>,
    pub identity_perm: Option<Vec<u32>>,
    pub pose: Option<Mesh>,
    pub ground_truth: Option<Vec<Vec3>>,
    noise: Vec<Vec3>,
}

#[derive(Default)]
pub(crate) struct View {
    pub draw: Option<Arc<DrawMesh>>,
    pub dirty: bool,
}

/// Screen rects of the last frame, for tests and the drop target.
#[derive(Debug, Clone, Copy)]
pub struct Layout {
    pub viewports: [egui::Rect; 3],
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

const SHUFFLE_IDENTITY_SEED: u64 = 0x1D;
const SHUFFLE_POSE_SEED: u64 = 0x905E;
const NOISE_SEED: u64 = 0x0015E;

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
    pub(crate) animation: Option<Animation>,
    pub(crate) settings: Settings,
    pub(crate) derived: Derived,
    pub(crate) result: Option<TransferResult>,
    next_job: u64,
    pub(crate) pending: Option<u64>,
    shown_job: u64,
    pub(crate) views: [View; 3],
    pub(crate) cameras: [OrbitCamera; 3],
    fitted: Option<f32>,
    /// Set when the cameras should be refitted; done by the viewports once they know their aspect.
    pub(crate) fit_pending: bool,
    pub(crate) aspect: f32,
    pub(crate) messages: Vec<(Level, String)>,
    pub(crate) path_input: String,
    pub(crate) screenshots: Screenshots,
    pub(crate) layout: Layout,
    frames_since_result: u32,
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

    pub fn settings_mut(&mut self) -> &mut Settings {
        &mut self.settings
    }

    pub fn messages(&self) -> &[(Level, String)] {
        &self.messages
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

    // ---- inputs ----

    pub fn set_input(&mut self, slot: Slot, input: Input) {
        match slot {
            Slot::Pose => {
                self.animation = None;
                self.worker.send(Job::CancelBatch);
                self.pose = Some(input);
            }
            Slot::Identity => {
                if self
                    .identity
                    .as_ref()
                    .is_none_or(|i| i.mesh.vertex_count() != input.mesh.vertex_count())
                {
                    self.result = None;
                }
                self.identity = Some(input);
            }
        }
        self.refresh_inputs(true);
    }

    /// Shows kit bodies (both inputs at once, one transfer).
    pub fn set_selection(&mut self, selection: KitSelection) {
        let Ok(samples) = &self.samples else {
            return;
        };
        match samples.pair(selection) {
            Ok(pair) => {
                self.animation = None;
                self.worker.send(Job::CancelBatch);
                if self
                    .identity
                    .as_ref()
                    .is_none_or(|i| i.mesh.vertex_count() != pair.identity.mesh.vertex_count())
                {
                    self.result = None;
                }
                self.pose = Some(pair.pose);
                self.identity = Some(pair.identity);
                self.refresh_inputs(true);
            }
            Err(e) => self.message(Level::Error, crate::worker::chain(&e)),
        }
    }

    /// Shows one kit body as the pose or the identity; the other input stays.
    pub fn set_kit_body(&mut self, slot: Slot, body: crate::inputs::KitBody) {
        let Ok(samples) = &self.samples else {
            return;
        };
        match samples.body(body) {
            Ok(input) => self.set_input(slot, input),
            Err(e) => self.message(Level::Error, crate::worker::chain(&e)),
        }
    }

    pub fn benchmark_pair(&mut self, index: usize) {
        let sel = self
            .samples
            .as_ref()
            .ok()
            .and_then(|s| s.benchmark_selection(index));
        if let Some(sel) = sel {
            self.benchmark_index = index;
            self.set_selection(sel);
        }
    }

    pub fn random_pair(&mut self) {
        let n = self
            .samples
            .as_ref()
            .map(|s| s.kit.benchmark().len())
            .unwrap_or(0);
        if n > 0 {
            let i = self.rng.below(n as u64) as usize;
            self.benchmark_pair(i);
        }
    }

    pub fn set_animation(&mut self, sequence: Sequence) {
        if sequence.frames.is_empty() {
            self.message(Level::Error, format!("{}: no frames", sequence.name));
            return;
        }
        let first = Mesh {
            positions: sequence.frames[0].clone(),
            triangles: sequence.triangles.clone(),
            ..Mesh::default()
        };
        if let Err(e) = first.check() {
            self.message(Level::Error, format!("{}: {e}", sequence.name));
            return;
        }
        self.message(
            Level::Info,
            format!(
                "animation {}: {} frames at {} fps",
                sequence.name,
                sequence.frames.len(),
                sequence.fps
            ),
        );
        self.pose = Some(Input {
            mesh: first,
            label: format!("animation {}", sequence.name),
            kit: None,
            up: sequence.up,
        });
        self.animation = Some(Animation::new(sequence));
        self.refresh_inputs(true);
    }

    /// A built-in animation from the kit: the current pose body walking through a few poses
    /// (posed on a loader thread: 48 skinned meshes take a moment).
    pub fn kit_animation(&mut self) {
        let Ok(samples) = &self.samples else {
            return;
        };
        let kit_pose = self.pose.as_ref().and_then(|p| p.kit);
        let body = kit_pose.map_or(0, |b| b.identity);
        let start = kit_pose
            .and_then(|b| b.pose)
            .unwrap_or(npt_body::PoseRef::new(npt_body::PoseSet::Unseen, 0));
        let n = samples.kit.pose_set_len(start.set).max(1);
        let poses: Vec<_> = (0..4)
            .map(|k| npt_body::PoseRef::new(start.set, (start.index + 7 * k) % n))
            .collect();
        let kit = samples.kit.clone();
        self.loader
            .make_sequence(move || crate::animation::kit_pose_walk(&kit, body, &poses, 12, 24.0));
    }

    pub fn close_animation(&mut self) {
        if let Some(a) = self.animation.take() {
            self.worker.send(Job::CancelBatch);
            let positions = a.sequence.frames[a.frame].clone();
            if let Some(p) = self.pose.as_mut() {
                p.mesh.positions = positions;
                p.label = format!("frame {} of {}", a.frame, a.sequence.name);
            }
        }
    }

    pub fn set_frame(&mut self, frame: usize) {
        let Some(a) = self.animation.as_mut() else {
            return;
        };
        a.set_frame(frame);
        self.frame_changed();
    }

    fn frame_changed(&mut self) {
        let Some(a) = self.animation.as_ref() else {
            return;
        };
        let f = a.frame;
        let cached = a.results.get(f).cloned().flatten();
        if let Some(p) = self.pose.as_mut() {
            p.mesh.positions = a.sequence.frames[f].clone();
        }
        self.refresh_pose_only();
        match cached {
            Some(positions) => {
                let elapsed = self.result.as_ref().map_or(Duration::ZERO, |r| r.elapsed);
                self.show_result(positions, elapsed);
            }
            None => self.submit_single(),
        }
    }

    // ---- derived state ----

    /// Up axis of a viewport's mesh (the result keeps the identity's).
    pub(crate) fn up_of(&self, slot: usize) -> UpAxis {
        if slot == POSE {
            let natural = self.pose.as_ref().map_or(UpAxis::Z, |p| p.up);
            self.settings.pose_up.resolve(natural)
        } else {
            let natural = self.identity.as_ref().map_or(UpAxis::Z, |p| p.up);
            self.settings.identity_up.resolve(natural)
        }
    }

    /// How both meshes go into the network's frame: their up axes, npt's default scale and
    /// welding (the same as `npt transfer`).
    fn transfer_options(&self) -> TransferOptions {
        TransferOptions {
            identity_up: self.up_of(IDENTITY),
            pose_up: self.up_of(POSE),
            ..TransferOptions::default()
        }
    }

    fn effective_pose_points(&self, points: &[Vec3]) -> Vec<Vec3> {
        let mut p = if self.settings.noise_percent > 0.0 {
            insight::add_noise(points, &self.derived.noise, self.settings.noise_percent)
        } else {
            points.to_vec()
        };
        if self.settings.shuffle_pose {
            p = insight::permute_points(&p, &insight::permutation(p.len(), SHUFFLE_POSE_SEED));
        }
        p
    }

    /// The pose as the network gets it: noise first, then the shuffle (the batch of animation
    /// frames goes through the same [`Self::effective_pose_points`]).
    fn derive_pose(&mut self) {
        let Some(input) = self.pose.as_ref() else {
            self.derived.pose = None;
            return;
        };
        let n = input.mesh.vertex_count();
        if self.derived.noise.len() != n {
            self.derived.noise = insight::noise_field(n, NOISE_SEED);
        }
        let noisy = if self.settings.noise_percent > 0.0 {
            let p = insight::add_noise(
                &input.mesh.positions,
                &self.derived.noise,
                self.settings.noise_percent,
            );
            input.mesh.with_positions(p)
        } else {
            input.mesh.clone()
        };
        self.derived.pose = Some(if self.settings.shuffle_pose {
            insight::permute_mesh(&noisy, &insight::permutation(n, SHUFFLE_POSE_SEED))
        } else {
            noisy
        });
    }

    fn derive_identity(&mut self) {
        let Some(input) = self.identity.as_ref() else {
            self.derived.identity = None;
            self.derived.identity_perm = None;
            self.derived.ground_truth = None;
            return;
        };
        let n = input.mesh.vertex_count();
        let perm = self
            .settings
            .shuffle_identity
            .then(|| insight::permutation(n, SHUFFLE_IDENTITY_SEED));
        self.derived.identity = Some(match &perm {
            Some(p) => insight::permute_mesh(&input.mesh, p),
            None => input.mesh.clone(),
        });
        self.derived.ground_truth = self.ground_truth().map(|gt| match &perm {
            Some(p) => insight::permute_points(&gt, p),
            None => gt,
        });
        self.derived.identity_perm = perm;
    }

    /// The identity's body in the pose, when both inputs are kit bodies (not for animations).
    fn ground_truth(&self) -> Option<Vec<Vec3>> {
        if self.animation.is_some() {
            return None;
        }
        let identity = self.identity.as_ref()?.kit?;
        let pose = self.pose.as_ref()?.kit?;
        let samples = self.samples.as_ref().ok()?;
        samples.ground_truth(KitSelection { identity, pose })?.ok()
    }

    /// Both inputs (or a setting that affects both) changed.
    pub(crate) fn refresh_inputs(&mut self, refit: bool) {
        let old_perm = self.derived.identity_perm.take();
        self.derive_identity();
        self.derive_pose();
        for v in &mut self.views {
            v.dirty = true;
        }
        if let Some(r) = self.result.take() {
            // Keep showing the old result (same vertex count) until the new one arrives, moved
            // into the new vertex order and measured against the new ground truth.
            let n = r.mesh.vertex_count();
            let same_count = self
                .derived
                .identity
                .as_ref()
                .is_some_and(|i| i.vertex_count() == n);
            if same_count {
                let mut original = r.mesh.positions.clone();
                if let Some(p) = &old_perm {
                    for (i, &o) in p.iter().enumerate() {
                        original[o as usize] = r.mesh.positions[i];
                    }
                }
                let positions = match &self.derived.identity_perm {
                    Some(p) => insight::permute_points(&original, p),
                    None => original,
                };
                self.show_result(positions, r.elapsed);
            }
        }
        if refit {
            self.maybe_refit();
        }
        if let Some(a) = self.animation.as_mut() {
            a.clear_results();
        }
        if self.settings.auto_transfer {
            self.transfer_now();
        }
    }

    /// Only the pose changed (noise, pose shuffle, animation frame).
    pub(crate) fn refresh_pose_only(&mut self) {
        self.derive_pose();
        self.views[POSE].dirty = true;
    }

    /// A pose setting changed: the pose and, for animations, every frame must be redone.
    pub(crate) fn refresh_pose_settings(&mut self) {
        self.refresh_pose_only();
        if let Some(a) = self.animation.as_mut() {
            a.clear_results();
        }
        if self.settings.auto_transfer {
            self.transfer_now();
        }
    }

    /// The pose-noise slider: Gaussian noise of `percent`% of the pose's bounding-box diagonal.
    pub fn set_noise_percent(&mut self, percent: f32) {
        let p = if percent.is_finite() {
            percent.max(0.0)
        } else {
            0.0
        };
        if p != self.settings.noise_percent {
            self.settings.noise_percent = p;
            self.refresh_pose_settings();
        }
    }

    /// The pose as the network sees it (after noise and the optional shuffle).
    pub fn network_pose(&self) -> Option<&Mesh> {
        self.derived.pose.as_ref()
    }

    /// Only colours or drawing options changed.
    pub(crate) fn refresh_display(&mut self) {
        for v in &mut self.views {
            v.dirty = true;
        }
    }

    /// Runs the current pair now, and (re)starts the animation batch when frames are missing.
    pub fn transfer_now(&mut self) {
        self.submit_single();
        let needs_batch = self
            .animation
            .as_ref()
            .is_some_and(|a| a.batch.is_none() && a.done() < a.len());
        if needs_batch {
            self.submit_batch();
        }
    }

    fn submit_single(&mut self) {
        let (Some(identity), Some(pose)) = (&self.derived.identity, &self.derived.pose) else {
            return;
        };
        let id = self.next_job;
        self.next_job += 1;
        let sent = self.worker.send(Job::Single {
            id,
            identity: Arc::new(identity.positions.clone()),
            pose: Arc::new(pose.positions.clone()),
            options: self.transfer_options(),
        });
        if sent {
            self.pending = Some(id);
        }
    }

    fn submit_batch(&mut self) {
        let Some(identity) = &self.derived.identity else {
            return;
        };
        let Some(a) = self.animation.as_ref() else {
            return;
        };
        let frames: Vec<Vec<Vec3>> = a
            .sequence
            .frames
            .iter()
            .map(|f| self.effective_pose_points(f))
            .collect();
        let id = self.next_job;
        self.next_job += 1;
        let job = Job::Batch {
            id,
            identity: Arc::new(identity.positions.clone()),
            frames: Arc::new(frames),
            options: self.transfer_options(),
        };
        if self.worker.send(job) {
            if let Some(a) = self.animation.as_mut() {
                a.batch = Some(id);
            }
        }
    }

    fn show_result(&mut self, positions: Vec<Vec3>, elapsed: Duration) {
        let Some(identity) = &self.derived.identity else {
            return;
        };
        if positions.len() != identity.vertex_count() {
            return;
        }
        let mesh = identity.with_positions(positions);
        let gt = self.derived.ground_truth.as_deref();
        let errors = gt.and_then(|g| insight::vertex_errors(&mesh.positions, g));
        let pmd = gt.and_then(|g| npt_core::metrics::pmd(&mesh.positions, g));
        let mean_distance =
            gt.and_then(|g| npt_core::metrics::mean_vertex_distance(&mesh.positions, g));
        let error_scale = errors.as_deref().map_or(0.0, insight::error_scale);
        self.result = Some(TransferResult {
            mesh,
            elapsed,
            errors,
            pmd,
            mean_distance,
            error_scale,
        });
        self.views[RESULT].dirty = true;
        self.frames_since_result = 0;
    }

    fn on_reply(&mut self, reply: Reply) {
        match reply {
            Reply::Ready {
                backend,
                weights,
                note,
            } => {
                self.message(Level::Info, format!("network: {weights} on {backend}"));
                if let Some(n) = &note {
                    self.message(Level::Info, n.clone());
                }
                self.backend = BackendStatus::Ready {
                    backend,
                    weights,
                    note,
                };
            }
            Reply::Unavailable(e) => {
                self.message(Level::Error, format!("no network backend: {e}"));
                self.backend = BackendStatus::Unavailable(e);
                self.pending = None;
                if let Some(a) = self.animation.as_mut() {
                    a.batch = None;
                }
            }
            Reply::Single {
                id,
                positions,
                elapsed,
            } => {
                if self.pending == Some(id) {
                    self.pending = None;
                }
                // An older job may finish after a newer one was sent: show it only if nothing
                // newer is on screen (it is still closer to the inputs than what is).
                if id > self.shown_job {
                    self.shown_job = id;
                    self.show_result(positions, elapsed);
                }
            }
            Reply::Frames {
                id,
                first,
                positions,
                elapsed,
            } => {
                let per_frame = elapsed / positions.len().max(1) as u32;
                let Some(a) = self.animation.as_mut() else {
                    return;
                };
                if a.batch != Some(id) {
                    return;
                }
                let current = a.frame;
                let mut show = None;
                for (k, p) in positions.into_iter().enumerate() {
                    if let Some(slot) = a.results.get_mut(first + k) {
                        if first + k == current {
                            show = Some(p.clone());
                        }
                        *slot = Some(p);
                    }
                }
                if a.done() >= a.len() {
                    a.batch = None;
                }
                if let (Some(p), None) = (show, self.pending) {
                    self.show_result(p, per_frame);
                }
            }
            Reply::Failed { id, message } => {
                if self.pending == Some(id) {
                    self.pending = None;
                }
                if let Some(a) = self.animation.as_mut() {
                    if a.batch == Some(id) {
                        a.batch = None;
                    }
                }
                self.message(Level::Error, format!("transfer failed: {message}"));
            }
        }
    }

    pub(crate) fn on_loaded(&mut self, loaded: Loaded) {
        match loaded {
            Loaded::Mesh { slot, path, result } => match result {
                Ok(input) => {
                    self.message(
                        Level::Info,
                        format!(
                            "{} {}: {} vertices, {} triangles",
                            slot.name(),
                            path.display(),
                            input.mesh.vertex_count(),
                            input.mesh.triangles.len()
                        ),
                    );
                    self.set_input(slot, input);
                }
                Err(e) => self.message(
                    Level::Error,
                    format!("cannot load the {}: {e}", slot.name()),
                ),
            },
            Loaded::Sequence { result, path } => match result {
                Ok(seq) => self.set_animation(seq),
                Err(e) => {
                    self.message(Level::Error, format!("cannot load {}: {e}", path.display()))
                }
            },
            Loaded::Exported { path, result } => match result {
                Ok(()) => self.message(Level::Info, format!("exported {}", path.display())),
                Err(e) => self.message(Level::Error, format!("export failed: {e}")),
            },
            Loaded::Cancelled => {}
        }
    }

    /// Refits the cameras when the scene's size changed a lot (first load, other units).
    fn maybe_refit(&mut self) {
        let size = self.scene_size();
        let far_off = self
            .fitted
            .is_none_or(|f| !(0.5..=2.0).contains(&(size / f.max(1e-9))));
        if size > 0.0 && far_off {
            self.fit_pending = true;
        }
    }

    /// Size of the larger input (half its bounding-box diagonal).
    fn scene_size(&self) -> f32 {
        [self.derived.pose.as_ref(), self.derived.identity.as_ref()]
            .into_iter()
            .flatten()
            .map(|m| {
                let (lo, hi) = m.bounds();
                (hi - lo).length() * 0.5
            })
            .fold(0.0, f32::max)
    }

    /// Frames every viewport on both inputs (each around its own centre, in its own up axis),
    /// from the default angles.
    pub fn reset_view(&mut self) {
        let mut points = Vec::new();
        for (mesh, up) in [
            (self.derived.pose.as_ref(), self.up_of(POSE)),
            (self.derived.identity.as_ref(), self.up_of(IDENTITY)),
        ] {
            if let Some(m) = mesh {
                let (lo, hi) = m.bounds();
                let c = (lo + hi) * 0.5;
                points.extend(m.positions.iter().map(|&p| up.canonical(p - c)));
            }
        }
        let cam = OrbitCamera::framing(points, self.aspect);
        self.cameras = [cam; 3];
        self.fitted = Some(self.scene_size());
        self.fit_pending = false;
    }

    pub(crate) fn draw_mesh(&mut self, slot: usize) -> Option<Arc<DrawMesh>> {
        if self.views[slot].dirty {
            self.views[slot].dirty = false;
            let up = self.up_of(slot);
            let wire = self.settings.wireframe;
            let mesh = match slot {
                POSE => self.derived.pose.as_ref(),
                IDENTITY => self.derived.identity.as_ref(),
                _ => self.result.as_ref().map(|r| &r.mesh),
            };
            self.views[slot].draw = mesh.map(|m| {
                let colors = self.colors(slot, m);
                Arc::new(DrawMesh::new(m, colors.as_deref(), wire, up))
            });
        }
        self.views[slot].draw.clone()
    }

    fn colors(&self, slot: usize, mesh: &Mesh) -> Option<Vec<[f32; 3]>> {
        if slot == RESULT && self.settings.heat_map {
            if let Some(r) = &self.result {
                if let Some(e) = &r.errors {
                    return Some(insight::heat_colors(e, r.error_scale));
                }
            }
        }
        self.settings
            .color_by_index
            .then(|| insight::index_colors(mesh.vertex_count()))
    }

    /// Whether the result viewport shows the error heat map now.
    pub fn showing_heat_map(&self) -> bool {
        self.settings.heat_map && self.result.as_ref().is_some_and(|r| r.errors.is_some())
    }

    /// The result as it should be saved: the identity's own vertex order (undoing the shuffle),
    /// faces, UVs and materials.
    pub fn export_mesh(&self) -> Option<Mesh> {
        let r = self.result.as_ref()?;
        let identity = self.identity.as_ref()?;
        let mut positions = r.mesh.positions.clone();
        if let Some(p) = &self.derived.identity_perm {
            for (j, &o) in p.iter().enumerate() {
                positions[o as usize] = r.mesh.positions[j];
            }
        }
        (positions.len() == identity.mesh.vertex_count())
            .then(|| identity.mesh.with_positions(positions))
    }

    pub fn has_ground_truth(&self) -> bool {
        self.derived.ground_truth.is_some()
    }

    fn poll(&mut self) {
        while let Some(r) = self.worker.try_recv() {
            self.on_reply(r);
        }
        while let Some(l) = self.loader.try_recv() {
            self.on_loaded(l);
        }
    }

    fn tick_animation(&mut self, dt: f32) {
        let changed = self
            .animation
            .as_mut()
            .is_some_and(|a| a.tick(Duration::from_secs_f32(dt.clamp(0.0, 0.25))));
        if changed {
            self.frame_changed();
        }
        if self.animation.as_ref().is_some_and(|a| a.playing) {
            self.ctx.request_repaint();
        }
    }
}

fn log_line(level: &str, text: &str) {
    eprintln!("npt-viewer {level}: {text}");
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.poll();
        let dt = ui.input(|i| i.stable_dt);
        self.tick_animation(dt);
        crate::panels::drop::handle_dropped_files(self, ui.ctx());

        egui::Panel::left("controls")
            .default_size(290.0)
            .resizable(true)
            .show(ui, |ui| crate::panels::controls::show(self, ui));
        egui::Panel::bottom("status").show(ui, |ui| {
            let r = crate::panels::status::show(self, ui);
            self.layout.status = r;
        });
        egui::CentralPanel::default().show(ui, |ui| crate::panels::viewports::show(self, ui));

        if self.result.is_some() {
            self.frames_since_result = self.frames_since_result.saturating_add(1);
        }
        let ready = !self.busy() && self.result.is_some() && self.frames_since_result >= 3;
        let ctx = ui.ctx().clone();
        let msgs = self.screenshots.poll(&ctx, ready);
        for (level, text) in msgs {
            self.message(level, text);
        }
    }
}

//! One identity, many pose sources: the whole transfer as the apps run it (CLI and viewer alike),
//! from the route choice to the result in the identity's frame.
//!
//! Routes ([`Route`]), chosen per pose source by `--correspondence` ([`Correspondence`]):
//! - **vertex order** when both meshes share a topology (same vertex count and triangles): the pose
//!   facing from its shape, else the quarter turn of a robust (torso-led) fit through the vertex
//!   order ([`crate::facing::order_facings`]), then rotation transfer of the identity's surface
//!   onto the pose mesh's points;
//! - **learned**: the correspondence network's canonical coordinates matched by nearest
//!   neighbours, then rotation transfer ([`npt_deform::learned`]);
//! - **network**: the pose-transfer network, refined onto the identity's surface unless refinement
//!   is off ([`npt_deform::refine`]).
//! - **best fit** (`best`): the network's result and two learned ones on a source's first frame,
//!   the network kept unless a learned one lies clearly closer to the pose mesh's surface
//!   ([`choose_by_fit`]); the source's other frames go the chosen way.
//!
//! Everything that depends only on the identity (its refinement and rotation-transfer systems,
//! its canonical coordinates, its facing once found) is built on first use and kept for every
//! later source, so an animation or a batch pays for it once.

use crate::backend::BackendKind;
use crate::corr::{load_corr_weights, open_corr_backend};
use crate::error::RuntimeError;
use crate::facing::{by_shape, network_facings, order_facings};
use crate::fallback::Notice;
use crate::fit_route::{is_template, FitStart, FitTransfer, TRUSTED_RESIDUAL};
use crate::weights::resolve_corr_weights;
use glam::Vec3;
use npt_body::{BodyFit, BodyModel};
use npt_core::corr::CorrBackend;
use npt_core::correspondence::{pose_in_identity_frame, topology_mismatch, Correspondence};
use npt_core::transfer::{transfer_with, Placement, ScaleMode, TransferOptions};
use npt_core::{Backend, BackendError};
use npt_deform::learned::{LearnedError, LearnedTransfer, PoseMatch, DEFAULT_JOINT_WEIGHT};
use npt_deform::refine::Refiner;
use npt_deform::rotation::{RotationOptions, RotationTransfer};
use npt_deform::DeformError;
use npt_geom::facing::{Facing, FacingChoice};
use npt_geom::metrics::{edge_distortion, surface_fit};
use npt_mesh::UpAxis;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("--correspondence index needs meshes that share a topology, but {0} (use --correspondence auto or none)")]
    NoSharedTopology(String),
    #[error(transparent)]
    Network(#[from] BackendError),
    #[error("refinement failed")]
    Refine(#[source] DeformError),
    #[error("rotation transfer failed")]
    Rotation(#[source] DeformError),
    #[error("learned correspondence failed")]
    Learned(#[from] LearnedError),
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    #[error("--correspondence fit needs bodies of the body model's template, but {0} (use --correspondence auto)")]
    NotTemplate(String),
    #[error("fitting the body model failed")]
    Fit(#[from] npt_body::FitError),
}

/// Which way a transfer went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route {
    /// The network, refined onto the identity's surface unless refinement is off.
    Network,
    /// Rotation transfer with vertex order as the correspondence (shared topology).
    VertexOrder,
    /// Rotation transfer with the correspondence network's matches.
    Learned,
    /// Rotation transfer with the correspondence network's matches, re-matched in position and
    /// canonical space from the network's refined result ([`LearnedTransfer::sharpen_from`]).
    LearnedFromNetwork,
    /// [`Route::Network`], unless on a source's first frame its result lies clearly further from
    /// the pose mesh's surface than [`Route::Learned`]'s or [`Route::LearnedFromNetwork`]'s
    /// ([`choose_by_fit`]); [`Transferred::route`] names the one taken.
    BestFit,
    /// The body model fitted to both meshes (by the template's vertex order, or from the
    /// correspondence network's coordinates), the identity re-skinned
    /// ([`crate::fit_route`]).
    Fit,
}

impl Route {
    pub fn describe(self) -> &'static str {
        match self {
            Route::Network => "network (no correspondence)",
            Route::VertexOrder => "vertex order (shared topology), rotation transfer",
            Route::Learned => "learned (correspondence network), rotation transfer",
            Route::LearnedFromNetwork => {
                "learned (correspondence network, re-matched from the network's result), rotation transfer"
            }
            Route::BestFit => "network, or learned where its surface fit is clearly better",
            Route::Fit => "body model fitted to both meshes, identity re-skinned",
        }
    }

    /// A stable machine name (`npt transfer --report`, the batch summary's reports):
    /// lowercase, words joined by `_`; names are only ever added.
    pub fn name(self) -> &'static str {
        match self {
            Route::Network => "network",
            Route::VertexOrder => "vertex_order",
            Route::Learned => "learned",
            Route::LearnedFromNetwork => "learned_from_network",
            Route::BestFit => "best_fit",
            Route::Fit => "fit",
        }
    }

    /// A short name for status bars.
    pub fn short(self) -> &'static str {
        match self {
            Route::Network => "network",
            Route::VertexOrder => "vertex order",
            Route::Learned => "learned",
            Route::LearnedFromNetwork => "learned from network",
            Route::BestFit => "best fit",
            Route::Fit => "fit",
        }
    }
}

/// The results of one pose source and how its meshes were placed.
#[derive(Debug, Clone)]
pub struct Transferred {
    pub frames: Vec<Vec<Vec3>>,
    /// How the frames were made.
    pub route: Route,
    /// On the best-fit route, each candidate's surface fit on the first frame (metres, lower is
    /// closer to the pose mesh); empty on the others.
    pub candidates: Vec<(Route, f64)>,
    pub identity_facing: Facing,
    pub pose_facing: Facing,
    /// Why an `auto` facing stayed doubtful, when it did (the report line carries it).
    pub facing_doubt: Option<String>,
    /// What the route measured or fell back from (the fit's residuals), for the report line.
    pub note: Option<String>,
    /// Edge-length distortion of each result against the identity mesh (a plausibility figure
    /// that needs no ground truth; see [`crate::DISTORTION_WARNING`]), one per frame; on the
    /// network route taken before the refinement, which would hide a wrong facing or a mesh that
    /// is not a body.
    pub edge_distortions: Vec<Option<f64>>,
    /// Edge-length distortion of each result in [`Transferred::frames`] (what is written: after
    /// the refinement), one per frame.
    pub result_edge_distortions: Vec<Option<f64>>,
    /// Whether [`Transferred::edge_distortions`] are the network's raw results' and the frames
    /// their refinement (so the two figures differ); false where they are the frames' own.
    pub refined_from_raw: bool,
    /// The fit route's residuals, where it ran (also when it fell back to vertex order).
    pub fit: Option<FitFigures>,
    /// Where the time went.
    pub times: StageTimes,
    /// On the fit route, each frame's pose fit (network frame; rigged output is made of them
    /// and [`Pipeline::fit_transfer`]'s identity fit); empty on the others.
    pub fits: Vec<BodyFit>,
}

/// How closely the body model fitted the meshes on the fit route ([`crate::fit_route`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitFigures {
    /// RMS distance (metres) of the identity's fit from the identity mesh.
    pub identity_residual_m: f64,
    /// The largest RMS distance (metres) of a frame's fit from its pose mesh (the first frame's
    /// when the fit fell back).
    pub pose_residual_m: f64,
    /// False when a residual was over [`TRUSTED_RESIDUAL`] and the frames went the vertex-order
    /// way instead.
    pub used: bool,
}

/// Seconds spent in each stage of one [`Pipeline::transfer`] (what `npt transfer --timings`
/// prints beside reading and writing).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    /// Finding `auto` facings (shape, then the network's plausibility where undecided).
    pub facing_s: f64,
    /// The pose-transfer network.
    pub network_s: f64,
    /// The correspondence network and matching (learned route).
    pub correspondence_s: f64,
    /// The deformation solves: refinement or rotation transfer (factorization included).
    pub solve_s: f64,
}

impl Transferred {
    /// The first result's plausibility figure (what warnings judge): on the network route the raw
    /// result's, which the refinement would hide.
    pub fn edge_distortion(&self) -> Option<f64> {
        self.edge_distortions.first().copied().flatten()
    }

    /// The first result's figure as it is written (after any refinement).
    pub fn result_edge_distortion(&self) -> Option<f64> {
        self.result_edge_distortions.first().copied().flatten()
    }

    /// The network's raw first result's figure, where the written result is its refinement.
    pub fn raw_edge_distortion(&self) -> Option<f64> {
        self.refined_from_raw
            .then(|| self.edge_distortion())
            .flatten()
    }

    /// One line for reports: the route, facings and the written result's edge distortion (and
    /// the raw network result's, labelled as such, where the result is its refinement).
    pub fn describe(&self) -> String {
        let chosen = if self.candidates.is_empty() {
            String::new()
        } else {
            let fits: Vec<String> = self
                .candidates
                .iter()
                .map(|(r, f)| format!("{} {:.1} mm", r.short(), f * 1e3))
                .collect();
            format!(" (distance to the pose mesh: {})", fits.join(", "))
        };
        let doubt = self
            .facing_doubt
            .as_ref()
            .map_or_else(String::new, |d| format!(" ({d})"));
        let note = self
            .note
            .as_ref()
            .map_or_else(String::new, |n| format!(" ({n})"));
        let raw = self
            .raw_edge_distortion()
            .map_or_else(String::new, |d| format!(" (raw network {d:.3})"));
        format!(
            "correspondence: {}{note}{chosen}; facing identity {} pose {}{doubt}, edge distortion {}{raw}",
            self.route.describe(),
            self.identity_facing,
            self.pose_facing,
            self.result_edge_distortion()
                .map_or_else(|| "-".into(), |d| format!("{d:.3}"))
        )
    }

    /// The apps' warning when the result looks implausible.
    pub fn warning(&self) -> Option<String> {
        self.edge_distortion().and_then(crate::distortion_warning)
    }
}

/// How a job places and transfers its meshes (the CLI's flags, the viewer's controls).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    pub identity_up: UpAxis,
    /// The poses' up axis when forced; else each source's own convention.
    pub pose_up: Option<UpAxis>,
    pub identity_facing: FacingChoice,
    pub pose_facing: FacingChoice,
    pub scale: ScaleMode,
    pub weld: bool,
    /// The refinement's smoothing length (a fraction, see [`Refiner::new`]); `None`: the
    /// network's raw result.
    pub refine: Option<f64>,
    pub correspondence: Correspondence,
    /// Poses per network call.
    pub batch: usize,
}

impl Settings {
    /// Where the meshes go for a source whose own up axis is `pose_natural`, `auto` facings
    /// taken as the convention (+z) until found.
    pub fn options(&self, pose_natural: UpAxis) -> TransferOptions {
        TransferOptions {
            identity_up: self.identity_up,
            pose_up: self.pose_up.unwrap_or(pose_natural),
            identity_facing: self.identity_facing.or_convention(),
            pose_facing: self.pose_facing.or_convention(),
            scale: self.scale,
            weld: self.weld,
        }
    }
}

/// What runs the networks: the pose-transfer backend (opened by the app) and the correspondence
/// network, opened on the same choice of engine the first time the learned route runs.
pub struct Engines {
    pub backend: Box<dyn Backend + Send>,
    kind: BackendKind,
    adapter: Option<String>,
    corr_weights: Option<PathBuf>,
    corr: Option<Box<dyn CorrBackend + Send>>,
    /// Told when the correspondence network's GPU fails and it moves to the CPU.
    corr_notice: Option<fn(&str)>,
}

impl Engines {
    /// `kind`, `adapter` and `corr_weights` (`None`: the shipped file, [`resolve_corr_weights`])
    /// say how to open the correspondence network when it is needed.
    pub fn new(
        backend: Box<dyn Backend + Send>,
        kind: BackendKind,
        adapter: Option<String>,
        corr_weights: Option<PathBuf>,
    ) -> Self {
        Self {
            backend,
            kind,
            adapter,
            corr_weights,
            corr: None,
            corr_notice: None,
        }
    }

    /// Announces a GPU failure of the correspondence network through `notice`.
    pub fn with_corr_notice(mut self, notice: fn(&str)) -> Self {
        self.corr_notice = Some(notice);
        self
    }

    fn corr(&mut self) -> Result<&mut (dyn CorrBackend + Send), RuntimeError> {
        let path = self.corr_path();
        let opened = match &mut self.corr {
            Some(c) => c,
            slot @ None => {
                let weights = load_corr_weights(&path)?;
                let notice: Option<Notice> = self
                    .corr_notice
                    .map(|f| Box::new(move |m: &str| f(m)) as Notice);
                slot.insert(open_corr_backend(
                    self.kind,
                    self.adapter.as_deref(),
                    &weights.network,
                    notice,
                )?)
            }
        };
        Ok(opened.as_mut())
    }

    /// The correspondence network's file.
    pub fn corr_path(&self) -> PathBuf {
        resolve_corr_weights(self.corr_weights.as_deref())
    }

    /// The correspondence network's file and engine, once a learned transfer has opened it.
    pub fn corr_description(&self) -> Option<String> {
        let corr = self.corr.as_ref()?;
        Some(format!(
            "{}, backend {}",
            crate::describe_weights(&self.corr_path()),
            corr.describe()
        ))
    }
}

/// How much further from the pose mesh's surface ([`surface_fit`]) the network's result must lie
/// than the closer learned one before the best-fit route leaves the network: 1.3. The figure
/// is dominated by the two bodies' shapes (about 70 mm on kit pairs), so only a clear gap
/// means a misplaced part. On the whole kit benchmark (216 pairs, corr-r2;
/// `npt eval --no-density --per-pair FILE`, rules compared on its lines), PMD x1e-4 seen /
/// unseen / wide: network 13.16 / 12.78 / 46.72, margin 1.0 (the closest always) 15.29 / 15.17 /
/// 39.22, 1.2 13.06 / 14.06 / 39.30, **1.3 12.78 / 13.05 / 40.78**, 1.5 13.25 / 12.63 / 41.47,
/// 2.0 13.16 / 12.78 / 42.76; the best of the three per pair by ground truth 11.57 / 11.03 / 34.56.
pub const BEST_FIT_MARGIN: f64 = 1.3;

/// Which of three candidate results the best-fit route takes, from their surface fits (network,
/// learned, learned from the network's result): the network unless it lies more than
/// [`BEST_FIT_MARGIN`] times further from the pose mesh than the closer learned one. A fit that
/// is not a number counts as infinitely far.
pub fn choose_by_fit(fits: [f64; 3]) -> usize {
    let f = fits.map(|f| if f.is_nan() { f64::INFINITY } else { f });
    let learned = if f[2] < f[1] { 2 } else { 1 };
    if f[0] > BEST_FIT_MARGIN * f[learned] {
        learned
    } else {
        0
    }
}

/// The transfer pipeline for one identity mesh.
pub struct Pipeline {
    identity: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
    pub settings: Settings,
    /// The identity's facing once known (given, or found with the first pose source).
    identity_facing: Option<Facing>,
    refiner: Option<Refiner>,
    rotation: Option<RotationTransfer>,
    learned: Option<LearnedTransfer>,
    /// The stages' times of the transfer in progress.
    times: StageTimes,
    /// Why the transfer in progress left a facing doubtful, if it did.
    facing_doubt: Option<String>,
    /// The route's note for the transfer in progress.
    note: Option<String>,
    /// The fit route's figures for the transfer in progress.
    fit: Option<FitFigures>,
    /// The body model, when the app has one (the fit route needs it).
    body: Option<Arc<BodyModel>>,
    /// The identity's fit (built on first use).
    fitted: Option<FitTransfer>,
    /// The fit route's pose fits of the transfer in progress.
    fits: Vec<BodyFit>,
}

impl Pipeline {
    /// The pipeline for `identity` (positions and triangles); the refinement's system is factored
    /// here when the settings refine.
    pub fn new(
        identity: Vec<Vec3>,
        triangles: Vec<[u32; 3]>,
        settings: Settings,
    ) -> Result<Self, PipelineError> {
        let refiner = settings
            .refine
            .map(|s| Refiner::new(&identity, &triangles, s))
            .transpose()
            .map_err(PipelineError::Refine)?;
        Ok(Self {
            identity_facing: settings.identity_facing.known(),
            identity,
            triangles,
            settings,
            refiner,
            rotation: None,
            learned: None,
            times: StageTimes::default(),
            facing_doubt: None,
            note: None,
            fit: None,
            body: None,
            fitted: None,
            fits: Vec::new(),
        })
    }

    pub fn identity(&self) -> &[Vec3] {
        &self.identity
    }

    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// Edge-length distortion of a result against the identity mesh.
    pub fn edge_distortion(&self, result: &[Vec3]) -> Option<f64> {
        edge_distortion(&self.triangles, result, &self.identity)
    }

    /// Whether single-frame pose sources may share one network call: only when every source is
    /// placed the same way (no `auto` pose facing) and the route is not decided or matched per
    /// source (learned and best-fit routes match, and choose, on each source's first frame).
    pub fn sources_share_calls(&self) -> bool {
        // With the body model loaded, `auto` and `fit` fit each source: its frames after the
        // first start from the frame before, which sources of their own must not.
        let fits = self.body.is_some()
            && matches!(
                self.settings.correspondence,
                Correspondence::Auto | Correspondence::Fit
            );
        self.settings.pose_facing.known().is_some()
            && !fits
            && !matches!(
                self.settings.correspondence,
                Correspondence::Learned | Correspondence::Best
            )
    }

    /// The route for frames of `vertices` vertices and `pose_triangles` (all frames of a source
    /// share its triangles): vertex order where `correspondence` allows it and the topologies
    /// match, the correspondence network when asked for.
    pub fn route(
        &self,
        vertices: usize,
        pose_triangles: &[[u32; 3]],
    ) -> Result<Route, PipelineError> {
        let mismatch = || {
            topology_mismatch(
                self.identity.len(),
                &self.triangles,
                vertices,
                pose_triangles,
            )
        };
        Ok(match self.settings.correspondence {
            Correspondence::None => Route::Network,
            Correspondence::Learned => Route::Learned,
            Correspondence::Best => match mismatch() {
                None => Route::VertexOrder,
                Some(_) => Route::BestFit,
            },
            // Bodies of the model's template: the fit (PMD x1e-4 0.07 / 0.09 / 0.12 on the
            // benchmark in template order against 6.2 / 5.8 / 7.8 by vertex order, docs/FIT.md).
            // Meshes that share nothing: the fit too (PMD x1e-4 0.14 / 0.17 / 6.3 on the
            // benchmark with shuffled orders against 13.2 / 12.8 / 46.7 for the refined network,
            // docs/FIT.md); where its fit stays far (a stylized body) the network takes over.
            Correspondence::Auto => match mismatch() {
                None if self.is_template() => Route::Fit,
                None => Route::VertexOrder,
                Some(_) if self.body.is_some() => Route::Fit,
                Some(_) => Route::Network,
            },
            // Any body: the template's vertex order where a side is a body of the template,
            // else the correspondence network's coordinates (docs/FIT.md).
            Correspondence::Fit => match &self.body {
                Some(_) => Route::Fit,
                None => {
                    return Err(PipelineError::NotTemplate(
                        "no body model is loaded (it is built from the body kit: see README, \"Install\")"
                            .into(),
                    ))
                }
            },
            Correspondence::Index => match mismatch() {
                None => Route::VertexOrder,
                Some(why) => return Err(PipelineError::NoSharedTopology(why)),
            },
        })
    }

    /// Transfers every frame onto the identity, `batch` at a time; `done(n)` after each batch.
    /// `pose_up` is the frames' own file convention (overridden by `settings.pose_up`);
    /// `pose_triangles` decide the route ([`Pipeline::route`]).
    pub fn transfer(
        &mut self,
        engines: &mut Engines,
        pose_up: UpAxis,
        frames: &[Vec<Vec3>],
        pose_triangles: &[[u32; 3]],
        done: impl FnMut(usize),
    ) -> Result<Transferred, PipelineError> {
        self.times = StageTimes::default();
        self.facing_doubt = None;
        self.note = None;
        self.fit = None;
        self.fits.clear();
        let route = match frames.first() {
            Some(first) => self.route(first.len(), pose_triangles)?,
            None => Route::Network,
        };
        if route == Route::VertexOrder {
            return self.by_order(pose_up, frames, done);
        }
        let shared = frames
            .first()
            .is_some_and(|f| self.shares_template(f.len(), pose_triangles));
        if route == Route::Fit && shared {
            return self.by_fit(engines, pose_up, frames, pose_triangles, None, done);
        }
        let mut opts = self.settings.options(pose_up);
        let Some(first) = frames.first() else {
            return Ok(self.finished(Vec::new(), None, route, &opts));
        };
        self.resolve_facing(engines.backend.as_mut(), &mut opts, first, pose_triangles)?;
        if route == Route::Fit {
            return self.by_fit(engines, pose_up, frames, pose_triangles, Some(opts), done);
        }
        match route {
            Route::Network => self.by_network(engines.backend.as_mut(), &opts, frames, done),
            Route::Learned | Route::LearnedFromNetwork => {
                self.by_learned(engines, &opts, frames, route, done)
            }
            Route::BestFit | Route::VertexOrder | Route::Fit => {
                self.by_best_fit(engines, &opts, frames, done)
            }
        }
    }

    /// Resolves `auto` facings on a source's first frame: first from the meshes' own shape (a
    /// standing body faces where its feet point, [`npt_geom::facing::facing_from_shape`]), then, for a side the
    /// shape leaves undecided, by the network's plausibility ([`npt_core::facing::detect_facing`]). The identity's is
    /// found once per pipeline. `pose_triangles` are the frame's (empty: no shape judgement).
    fn resolve_facing(
        &mut self,
        backend: &mut dyn Backend,
        opts: &mut TransferOptions,
        first: &[Vec3],
        pose_triangles: &[[u32; 3]],
    ) -> Result<(), PipelineError> {
        let t = Instant::now();
        let identity = self
            .identity_facing
            .map_or(self.settings.identity_facing, FacingChoice::Fixed);
        let found = network_facings(
            backend,
            &self.identity,
            &self.triangles,
            identity,
            first,
            pose_triangles,
            self.settings.pose_facing,
            opts,
        )?;
        *opts = found.apply(opts);
        self.identity_facing = Some(found.identity);
        self.facing_doubt = found.doubt;
        self.times.facing_s += t.elapsed().as_secs_f64();
        Ok(())
    }

    /// The body model the fit route uses (the apps build it from the body kit).
    pub fn with_body_model(mut self, model: Arc<BodyModel>) -> Self {
        self.body = Some(model);
        self.fitted = None;
        self
    }

    /// Whether the identity is a body of the model's template (and a model is loaded).
    fn is_template(&self) -> bool {
        self.body
            .as_ref()
            .is_some_and(|m| is_template(m, self.identity.len(), &self.triangles))
    }

    /// Whether the identity and a pose source of `vertices` vertices and `pose_triangles` are
    /// both bodies of the model's template (the fit then runs through their vertex order).
    fn shares_template(&self, vertices: usize, pose_triangles: &[[u32; 3]]) -> bool {
        self.is_template()
            && self
                .body
                .as_ref()
                .is_some_and(|m| is_template(m, vertices, pose_triangles))
    }

    /// The fit route: the identity fitted once, each frame fitted (a source's first from its
    /// start, the others from the frame before) and the identity re-skinned into it. A side that
    /// is a body of the model's template starts from its vertex order, any other from the
    /// correspondence network's canonical coordinates. Facings: `placed` when the network's
    /// search found them (meshes that share nothing), else as on the vertex-order route. A fit
    /// that stays far from its mesh ([`TRUSTED_RESIDUAL`]; the identity's, or a source's first
    /// frame's) sends the source the vertex-order way (shared topology) or the network's, and
    /// the report says so.
    fn by_fit(
        &mut self,
        engines: &mut Engines,
        pose_up: UpAxis,
        frames: &[Vec<Vec3>],
        pose_triangles: &[[u32; 3]],
        placed: Option<TransferOptions>,
        mut done: impl FnMut(usize),
    ) -> Result<Transferred, PipelineError> {
        let Some(model) = self.body.clone() else {
            return self.by_order(pose_up, frames, done);
        };
        let Some(first) = frames.first() else {
            return Ok(self.finished(
                Vec::new(),
                None,
                Route::Fit,
                &self.settings.options(pose_up),
            ));
        };
        let shared = placed.is_none();
        let opts = match placed {
            Some(o) => o,
            None => self.order_facings(pose_up, frames.first()),
        };
        let identity_template = self.is_template();
        let pose_template = is_template(&model, first.len(), pose_triangles);
        let t = Instant::now();
        let refit = !matches!(&self.fitted, Some(f) if f.placed_as(&self.identity, &opts));
        if refit {
            let canonical = if identity_template {
                None
            } else {
                let place = Placement::new(&self.identity, opts.identity_up, opts.scale)
                    .facing(opts.identity_facing);
                Some(self.canonical(engines, &place.to_network(&self.identity))?)
            };
            let start = canonical
                .as_deref()
                .map_or(FitStart::TemplateOrder, FitStart::Canonical);
            self.fitted = Some(FitTransfer::new(
                model,
                &self.identity,
                &self.triangles,
                start,
                &opts,
            )?);
        }
        let pose_canonical = if pose_template {
            None
        } else {
            let place = Placement::new(first, opts.pose_up, opts.scale).facing(opts.pose_facing);
            Some(self.canonical(engines, &place.to_network(first))?)
        };
        let Some(fitted) = self.fitted.as_ref() else {
            return Err(PipelineError::NotTemplate(
                "the identity's fit is missing".into(),
            ));
        };
        let start = pose_canonical
            .as_deref()
            .map_or(FitStart::TemplateOrder, FitStart::Canonical);
        let identity_rms = fitted.identity_residual();
        let mut out = Vec::with_capacity(frames.len());
        let mut worst = 0.0f64;
        let mut previous = None;
        for (k, frame) in frames.iter().enumerate() {
            let (result, fit) =
                fitted.transfer(frame, pose_triangles, start, previous.as_ref(), &opts)?;
            let rms = fit.fit.rms;
            self.fits.push(fit.fit.clone());
            if k == 0 && identity_rms.max(rms) > TRUSTED_RESIDUAL {
                self.times.solve_s += t.elapsed().as_secs_f64();
                let side = if identity_rms >= rms {
                    "identity"
                } else {
                    "pose"
                };
                self.fits.clear();
                let (instead, mut result) = if shared {
                    ("vertex order", self.by_order(pose_up, frames, done)?)
                } else {
                    (
                        "the network",
                        self.by_network(engines.backend.as_mut(), &opts, frames, done)?,
                    )
                };
                result.note = Some(format!(
                    "the body model's fit stayed {:.1} mm from the {side} (over {:.0} mm): \
                     {instead} used instead",
                    identity_rms.max(rms) * 1e3,
                    TRUSTED_RESIDUAL * 1e3
                ));
                result.fit = Some(FitFigures {
                    identity_residual_m: identity_rms,
                    pose_residual_m: rms,
                    used: false,
                });
                return Ok(result);
            }
            worst = worst.max(rms);
            out.push(result);
            previous = Some(fit);
            done(1);
        }
        self.times.solve_s += t.elapsed().as_secs_f64();
        let started = match (identity_template, pose_template) {
            (true, true) => "template order",
            (false, false) => "canonical coordinates",
            _ => "template order and canonical coordinates",
        };
        self.note = Some(format!(
            "fit from {started}, residual {:.1} mm identity, {:.1} mm pose",
            identity_rms * 1e3,
            worst * 1e3
        ));
        self.fit = Some(FitFigures {
            identity_residual_m: identity_rms,
            pose_residual_m: worst,
            used: true,
        });
        Ok(self.finished(out, None, Route::Fit, &opts))
    }

    /// The correspondence network's canonical coordinates of points already in the network's
    /// frame.
    fn canonical(
        &mut self,
        engines: &mut Engines,
        placed: &[Vec3],
    ) -> Result<Vec<Vec3>, PipelineError> {
        let t = Instant::now();
        let corr = engines.corr()?;
        let out = corr
            .canonical(&[placed])?
            .into_iter()
            .next()
            .unwrap_or_default();
        self.times.correspondence_s += t.elapsed().as_secs_f64();
        if out.len() != placed.len() {
            return Err(PipelineError::Learned(LearnedError::Output {
                got: out.len(),
                expected: placed.len(),
            }));
        }
        Ok(out)
    }

    /// The facings of the routes through a shared vertex order (vertex order, fit), settled on a
    /// source's first frame; the identity's is kept for later sources only when its shape (or
    /// the user) decided it, so one left to the convention stays open for the network routes.
    fn order_facings(&mut self, pose_up: UpAxis, first: Option<&Vec<Vec3>>) -> TransferOptions {
        let mut opts = self.settings.options(pose_up);
        let Some(first) = first else {
            return opts;
        };
        let t = Instant::now();
        let identity = by_shape(
            self.identity_facing
                .map_or(self.settings.identity_facing, FacingChoice::Fixed),
            &self.identity,
            &self.triangles,
            opts.identity_up,
        );
        let found = order_facings(
            &self.identity,
            &self.triangles,
            identity,
            first,
            self.settings.pose_facing,
            &opts,
        );
        opts = found.apply(&opts);
        self.identity_facing = identity.known();
        self.facing_doubt = found.doubt;
        self.times.facing_s += t.elapsed().as_secs_f64();
        opts
    }

    /// The vertex-order route: each frame's points, placed in the identity's frame, are the
    /// targets of a rotation transfer of the identity's surface. `auto` facings are found as on
    /// the other routes where the bodies' shape says (a standing body's feet), else the pose's is
    /// the quarter turn of a robust fit through the shared vertex order ([`npt_core::correspondence::pose_facing_by_order`]:
    /// torso-led, so two different poses are not turned by their limbs, and a pose whose body is
    /// itself yawed keeps its yaw); where that fit names no quarter turn the pose keeps the
    /// identity's facing and the report says the facing is doubtful.
    fn by_order(
        &mut self,
        pose_up: UpAxis,
        frames: &[Vec<Vec3>],
        mut done: impl FnMut(usize),
    ) -> Result<Transferred, PipelineError> {
        let opts = self.order_facings(pose_up, frames.first());
        let t = Instant::now();
        let rt = match &mut self.rotation {
            Some(rt) => rt,
            slot @ None => slot.insert(
                RotationTransfer::new(&self.identity, &self.triangles, RotationOptions::default())
                    .map_err(PipelineError::Rotation)?,
            ),
        };
        let mut out = Vec::with_capacity(frames.len());
        for chunk in frames.chunks(self.settings.batch.max(1)) {
            let targets: Vec<Vec<Vec3>> = chunk
                .iter()
                .map(|f| pose_in_identity_frame(&self.identity, f, &opts))
                .collect::<Result<_, _>>()?;
            let refs: Vec<&[Vec3]> = targets.iter().map(Vec::as_slice).collect();
            out.extend(rt.transfer_many(&refs).map_err(PipelineError::Rotation)?);
            done(chunk.len());
        }
        self.times.solve_s += t.elapsed().as_secs_f64();
        Ok(self.finished(out, None, Route::VertexOrder, &opts))
    }

    /// The network route on frames placed as `opts` says (facings resolved).
    fn by_network(
        &mut self,
        backend: &mut dyn Backend,
        opts: &TransferOptions,
        frames: &[Vec<Vec3>],
        mut done: impl FnMut(usize),
    ) -> Result<Transferred, PipelineError> {
        let mut out = Vec::with_capacity(frames.len());
        let mut distortions = Vec::with_capacity(frames.len());
        for chunk in frames.chunks(self.settings.batch.max(1)) {
            let refs: Vec<&[Vec3]> = chunk.iter().map(Vec::as_slice).collect();
            let t = Instant::now();
            let raw = transfer_with(backend, &self.identity, &refs, opts)?;
            self.times.network_s += t.elapsed().as_secs_f64();
            distortions.extend(raw.iter().map(|r| self.edge_distortion(r)));
            let t = Instant::now();
            match &self.refiner {
                // The chunk's frames in parallel, on the one factored system.
                Some(refiner) => {
                    let raw: Vec<&[Vec3]> = raw.iter().map(Vec::as_slice).collect();
                    out.extend(refiner.refine_many(&raw).map_err(PipelineError::Refine)?);
                }
                None => out.extend(raw),
            }
            self.times.solve_s += t.elapsed().as_secs_f64();
            done(chunk.len());
        }
        Ok(self.finished(out, Some(distortions), Route::Network, opts))
    }

    /// The identity's learned transfer (built on first use) and the match of a source's first
    /// frame.
    fn learned_match(
        &mut self,
        engines: &mut Engines,
        opts: &TransferOptions,
        first: &[Vec3],
    ) -> Result<PoseMatch, PipelineError> {
        let t = Instant::now();
        let corr = engines.corr()?;
        let lt = match &mut self.learned {
            Some(lt) => lt,
            slot @ None => slot.insert(LearnedTransfer::new(
                corr,
                &self.identity,
                &self.triangles,
                opts,
                npt_deform::learned::rotation_options(),
            )?),
        };
        let matched = lt.match_pose(corr, first, opts)?;
        self.times.correspondence_s += t.elapsed().as_secs_f64();
        Ok(matched)
    }

    /// `matched` re-matched once from `guess` (the network's result on `first`), in position
    /// and canonical space ([`LearnedTransfer::sharpen_from`]); the correspondence network does
    /// not run again.
    fn rematch_from(
        &mut self,
        matched: PoseMatch,
        opts: &TransferOptions,
        first: &[Vec3],
        guess: &[Vec3],
    ) -> Result<PoseMatch, PipelineError> {
        let t = Instant::now();
        let Some(lt) = &self.learned else {
            return Ok(matched);
        };
        let m = lt.sharpen_from(matched, Some(guess), first, opts, 1, DEFAULT_JOINT_WEIGHT)?;
        self.times.correspondence_s += t.elapsed().as_secs_f64();
        Ok(m)
    }

    /// Rotation transfer of every frame through `matched`.
    fn learned_frames(
        &mut self,
        matched: &PoseMatch,
        opts: &TransferOptions,
        frames: &[Vec<Vec3>],
        mut done: impl FnMut(usize),
    ) -> Result<Vec<Vec<Vec3>>, PipelineError> {
        let t = Instant::now();
        let Some(lt) = &self.learned else {
            return Ok(Vec::new());
        };
        let mut out = Vec::with_capacity(frames.len());
        for chunk in frames.chunks(self.settings.batch.max(1)) {
            let refs: Vec<&[Vec3]> = chunk.iter().map(Vec::as_slice).collect();
            out.extend(lt.transfer_many(matched, &refs, opts, None)?);
            done(chunk.len());
        }
        self.times.solve_s += t.elapsed().as_secs_f64();
        Ok(out)
    }

    /// The learned routes: the correspondence network run on the identity once per pipeline and
    /// on the first frame of each source (its match holds for every frame, which share its
    /// vertices; from the network's result on that frame for [`Route::LearnedFromNetwork`]), then
    /// rotation transfer of the identity's surface.
    fn by_learned(
        &mut self,
        engines: &mut Engines,
        opts: &TransferOptions,
        frames: &[Vec<Vec3>],
        route: Route,
        done: impl FnMut(usize),
    ) -> Result<Transferred, PipelineError> {
        let first = &frames[..frames.len().min(1)];
        let guess = match route {
            Route::LearnedFromNetwork => {
                let net = self.by_network(engines.backend.as_mut(), opts, first, |_| {})?;
                net.frames.into_iter().next()
            }
            _ => None,
        };
        let Some(first) = first.first() else {
            return Ok(self.finished(Vec::new(), None, route, opts));
        };
        let mut matched = self.learned_match(engines, opts, first)?;
        if let Some(g) = &guess {
            matched = self.rematch_from(matched, opts, first, g)?;
        }
        let out = self.learned_frames(&matched, opts, frames, done)?;
        Ok(self.finished(out, None, route, opts))
    }

    /// The best-fit route: on a source's first frame the network's result, the learned one and
    /// the learned one re-matched from the network's, each scored by how close it lies to the
    /// pose mesh's surface ([`surface_fit`], which needs no ground truth), one taken by
    /// [`choose_by_fit`]; the rest of the source's frames go its way, so an animation keeps one
    /// route.
    fn by_best_fit(
        &mut self,
        engines: &mut Engines,
        opts: &TransferOptions,
        frames: &[Vec<Vec3>],
        mut done: impl FnMut(usize),
    ) -> Result<Transferred, PipelineError> {
        let (first, rest) = frames.split_at(frames.len().min(1));
        let Some(first_frame) = first.first() else {
            return Ok(self.finished(Vec::new(), None, Route::BestFit, opts));
        };
        let network = self.by_network(engines.backend.as_mut(), opts, first, |_| {})?;
        let net_first = network.frames.first().map_or(&[][..], Vec::as_slice);
        let plain = self.learned_match(engines, opts, first_frame)?;
        let from_net = self.rematch_from(plain.clone(), opts, first_frame, net_first)?;
        let learned = self.learned_frames(&plain, opts, first, |_| {})?;
        let guessed = self.learned_frames(&from_net, opts, first, |_| {})?;
        let pose = pose_in_identity_frame(&self.identity, first_frame, opts)?;
        let fit = |r: Option<&Vec<Vec3>>| {
            r.and_then(|r| surface_fit(r, &pose))
                .unwrap_or(f64::INFINITY)
        };
        let candidates = vec![
            (Route::Network, fit(network.frames.first())),
            (Route::Learned, fit(learned.first())),
            (Route::LearnedFromNetwork, fit(guessed.first())),
        ];
        let best = candidates[choose_by_fit([candidates[0].1, candidates[1].1, candidates[2].1])].0;
        done(1);
        fn joined<T>(mut head: Vec<T>, tail: Vec<T>) -> Vec<T> {
            head.extend(tail);
            head
        }
        let (frames, raw) = match best {
            Route::Learned => {
                let more = self.learned_frames(&plain, opts, rest, &mut done)?;
                (joined(learned, more), None)
            }
            Route::LearnedFromNetwork => {
                let more = self.learned_frames(&from_net, opts, rest, &mut done)?;
                (joined(guessed, more), None)
            }
            // As on the network route, every frame's figure is its raw result's.
            _ => {
                let more = self.by_network(engines.backend.as_mut(), opts, rest, &mut done)?;
                (
                    joined(network.frames, more.frames),
                    Some(joined(network.edge_distortions, more.edge_distortions)),
                )
            }
        };
        let mut result = self.finished(frames, raw, best, opts);
        result.candidates = candidates;
        Ok(result)
    }

    /// The results with their plausibility figures (`raw` ones from the network route, else the
    /// results' own) and their own figures.
    fn finished(
        &self,
        frames: Vec<Vec<Vec3>>,
        raw: Option<Vec<Option<f64>>>,
        route: Route,
        opts: &TransferOptions,
    ) -> Transferred {
        let result_edge_distortions: Vec<Option<f64>> =
            frames.iter().map(|r| self.edge_distortion(r)).collect();
        // Without refinement the network's raw results are the frames: one figure, not two.
        let refined_from_raw = raw.is_some() && self.refiner.is_some();
        let edge_distortions = raw.unwrap_or_else(|| result_edge_distortions.clone());
        Transferred {
            frames,
            route,
            candidates: Vec::new(),
            identity_facing: opts.identity_facing,
            pose_facing: opts.pose_facing,
            facing_doubt: self.facing_doubt.clone(),
            note: self.note.clone(),
            edge_distortions,
            result_edge_distortions,
            refined_from_raw,
            fit: self.fit,
            times: self.times,
            fits: self.fits.clone(),
        }
    }

    /// The identity's fit the last fit-route transfer used (its placement, skeleton and rig).
    pub fn fit_transfer(&self) -> Option<&FitTransfer> {
        self.fitted.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_network_stays_unless_a_learned_result_fits_clearly_better() {
        assert_eq!(choose_by_fit([0.070, 0.060, 0.065]), 0);
        assert_eq!(choose_by_fit([0.100, 0.060, 0.070]), 1);
        assert_eq!(choose_by_fit([0.100, 0.070, 0.060]), 2);
        assert_eq!(choose_by_fit([f64::NAN, 0.070, 0.060]), 2);
        assert_eq!(choose_by_fit([0.070, f64::NAN, f64::INFINITY]), 0);
    }

    fn refined_network_result() -> Transferred {
        Transferred {
            frames: Vec::new(),
            route: Route::Network,
            candidates: Vec::new(),
            identity_facing: Facing::PlusZ,
            pose_facing: Facing::PlusZ,
            facing_doubt: None,
            note: None,
            edge_distortions: vec![Some(0.265)],
            result_edge_distortions: vec![Some(0.043)],
            refined_from_raw: true,
            fit: None,
            fits: Vec::new(),
            times: StageTimes::default(),
        }
    }

    #[test]
    fn the_report_line_gives_the_written_figure_and_the_raw_one_labelled() {
        let t = refined_network_result();
        let line = t.describe();
        assert!(
            line.ends_with("edge distortion 0.043 (raw network 0.265)"),
            "{line}"
        );
        // Warnings judge the raw figure, which the refinement would hide.
        assert_eq!(t.edge_distortion(), Some(0.265));
        assert_eq!(t.result_edge_distortion(), Some(0.043));
        let unrefined = Transferred {
            refined_from_raw: false,
            result_edge_distortions: vec![Some(0.265)],
            ..t
        };
        assert!(unrefined.describe().ends_with("edge distortion 0.265"));
        assert_eq!(unrefined.raw_edge_distortion(), None);
    }

    #[test]
    fn route_names_are_distinct_machine_words() {
        let all = [
            Route::Network,
            Route::VertexOrder,
            Route::Learned,
            Route::LearnedFromNetwork,
            Route::BestFit,
            Route::Fit,
        ];
        let names: std::collections::BTreeSet<&str> = all.iter().map(|r| r.name()).collect();
        assert_eq!(names.len(), all.len());
        assert!(names
            .iter()
            .all(|n| n.bytes().all(|b| b.is_ascii_lowercase() || b == b'_')));
    }
}

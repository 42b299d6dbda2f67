//! The transfer worker: one thread owns the networks, so the UI thread never waits on them.
//!
//! The UI sends jobs tagged with an increasing id; the worker always runs the newest single
//! transfer first (it is what the user is looking at) and works through an animation batch a few
//! frames at a time in between, dropping any job that a newer one of its kind has replaced.
//!
//! Every transfer runs through the apps' shared pipeline ([`npt_runtime::Pipeline`]: the route
//! per pose source, facings, refinement), the same code as `npt transfer`. The worker keeps one
//! pipeline for the current identity and settings, so a new pose (a dragged kit pose, an
//! animation frame) reuses the identity's factored systems and its facing once found.

use glam::Vec3;
use npt_body::BodyModel;
use npt_core::correspondence::Correspondence;
use npt_core::transfer::TransferOptions;
use npt_deform::refine::DEFAULT_SMOOTHING;
use npt_geom::facing::{Facing, FacingChoice};
use npt_mesh::UpAxis;
pub use npt_runtime::BodyModelSource;
use npt_runtime::{
    load_weights, open_backend, BackendKind, Engines, Pipeline, PipelineError, Route, Settings,
    Transferred,
};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{self, Receiver, Sender, TryRecvError};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Frames per forward pass of an animation batch: large enough to use the backend's batching,
/// small enough that a new single transfer waits at most one chunk.
const BATCH_CHUNK: usize = 4;

#[derive(Debug, Clone, Default)]
pub struct WorkerConfig {
    pub backend: BackendKind,
    pub adapter: Option<String>,
    pub weights: Option<PathBuf>,
    /// The correspondence network for the learned route (`None`: the shipped file); opened on
    /// the first learned transfer.
    pub corr_weights: Option<PathBuf>,
    /// Where the fit route's body model comes from (loaded once, on the worker, at the first
    /// transfer): the app takes the built-in one ([`BodyModelSource::embedded`]); `None` (the
    /// default): no body model, so `auto` takes vertex order for bodies of one template.
    pub body_model: BodyModelSource,
}

/// How a job places and transfers its meshes: the viewer's controls, resolved for its inputs.
/// The worker builds a new pipeline when these or the identity mesh change, and only then.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JobSettings {
    pub identity_up: UpAxis,
    pub pose_up: UpAxis,
    /// The user's choices; `auto` sides are found on the worker as `npt transfer` finds them.
    pub identity_facing: FacingChoice,
    pub pose_facing: FacingChoice,
    /// Refine the network's results onto the identity's surface (as `npt transfer` unless
    /// `--no-refine`).
    pub refine: bool,
    pub correspondence: Correspondence,
}

impl Default for JobSettings {
    fn default() -> Self {
        Self {
            identity_up: UpAxis::Z,
            pose_up: UpAxis::Z,
            identity_facing: FacingChoice::Auto,
            pose_facing: FacingChoice::Auto,
            refine: true,
            correspondence: Correspondence::Auto,
        }
    }
}

impl JobSettings {
    /// The pipeline's settings: npt's default scale, welding and smoothing, as `npt transfer`.
    fn pipeline(&self) -> Settings {
        let defaults = TransferOptions::default();
        Settings {
            identity_up: self.identity_up,
            // The viewer resolves the pose's axis itself and passes it with each transfer.
            pose_up: None,
            identity_facing: self.identity_facing,
            pose_facing: self.pose_facing,
            scale: defaults.scale,
            weld: defaults.weld,
            refine: self.refine.then_some(DEFAULT_SMOOTHING),
            correspondence: self.correspondence,
            // One piece per batch chunk, with room for the learned route's extra first frame.
            batch: BATCH_CHUNK + 1,
        }
    }
}

/// How an earlier job on the same inputs placed the meshes, and on which route: `auto` facings
/// reuse it on that route, so detection runs once per input pair (another route places the
/// meshes its own way, so it finds them again).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Placement {
    pub route: Route,
    pub identity: Facing,
    pub pose: Facing,
}

impl Placement {
    fn of(t: &Transferred) -> Self {
        Self {
            // The route asked for: a best-fit choice is made again (the same way) on every call.
            route: if t.candidates.is_empty() {
                t.route
            } else {
                Route::BestFit
            },
            identity: t.identity_facing,
            pose: t.pose_facing,
        }
    }
}

/// What every job carries besides its poses.
#[derive(Debug, Clone)]
pub struct Request {
    pub identity: Arc<Vec<Vec3>>,
    pub identity_triangles: Arc<Vec<[u32; 3]>>,
    /// The pose mesh's triangles (every frame of an animation shares them): with the identity's,
    /// they decide the route.
    pub pose_triangles: Arc<Vec<[u32; 3]>>,
    pub settings: JobSettings,
    /// What an earlier job found for these inputs, if any.
    pub placed: Option<Placement>,
}

/// One result: the positions to show, and the plausibility figure (edge-length distortion against
/// the identity; on the network route taken before the refinement, which would hide a wrong
/// facing or a mesh that is not a body).
#[derive(Debug, Clone)]
pub struct Posed {
    pub positions: Vec<Vec3>,
    pub raw_edge_distortion: Option<f64>,
}

pub enum Job {
    /// One pose onto the identity.
    Single {
        id: u64,
        request: Request,
        pose: Arc<Vec<Vec3>>,
    },
    /// Every frame of an animation onto the identity, reported frame by frame.
    Batch {
        id: u64,
        request: Request,
        frames: Arc<Vec<Vec<Vec3>>>,
    },
    /// Drops the running batch (the animation was closed).
    CancelBatch,
}

#[derive(Debug)]
pub enum Reply {
    /// The backend is open: what runs the network, and a note about the weights when there is one.
    Ready {
        backend: String,
        weights: String,
        note: Option<String>,
    },
    /// The backend could not be opened; no job will ever finish.
    Unavailable(String),
    /// What runs the network changed during a job (a GPU failed and the job went on on the CPU).
    BackendChanged(String),
    Single {
        id: u64,
        result: Posed,
        elapsed: Duration,
        /// How the meshes were placed: identity, pose.
        facing: (Facing, Facing),
        route: Route,
    },
    Frames {
        id: u64,
        first: usize,
        results: Vec<Posed>,
        elapsed: Duration,
        route: Route,
    },
    Failed {
        id: u64,
        message: String,
    },
}

/// The UI's end of the worker.
pub struct Worker {
    jobs: Sender<Job>,
    replies: Receiver<Reply>,
    built: Arc<AtomicUsize>,
}

impl Worker {
    /// Starts the thread. `wake` is called after every reply (the app passes egui's
    /// `request_repaint`), so results show up without user input.
    pub fn spawn(config: WorkerConfig, wake: impl Fn() + Send + 'static) -> Self {
        let (jobs, job_rx) = mpsc::channel();
        let (reply_tx, replies) = mpsc::channel();
        let built = Arc::new(AtomicUsize::new(0));
        let counter = built.clone();
        let spawned = std::thread::Builder::new()
            .name("npt-transfer".into())
            .spawn(move || run(config, job_rx, reply_tx, wake, counter));
        if let Err(e) = spawned {
            // The channel is still open on our side; the UI shows the reason.
            let (tx, rx) = mpsc::channel();
            let _ = tx.send(Reply::Unavailable(format!(
                "cannot start the transfer thread: {e}"
            )));
            return Self {
                jobs,
                replies: rx,
                built,
            };
        }
        Self {
            jobs,
            replies,
            built,
        }
    }

    pub fn send(&self, job: Job) -> bool {
        self.jobs.send(job).is_ok()
    }

    pub fn try_recv(&self) -> Option<Reply> {
        self.replies.try_recv().ok()
    }

    pub fn recv_timeout(&self, timeout: Duration) -> Option<Reply> {
        self.replies.recv_timeout(timeout).ok()
    }

    /// How many pipelines the worker has built so far (one per identity and settings; tests
    /// check that a new pose alone builds none).
    pub fn pipelines_built(&self) -> usize {
        self.built.load(Ordering::Relaxed)
    }
}

struct SingleJob {
    id: u64,
    request: Request,
    pose: Arc<Vec<Vec3>>,
}

struct BatchState {
    id: u64,
    request: Request,
    frames: Arc<Vec<Vec<Vec3>>>,
    /// How the meshes are placed: the app's earlier finding at first, then the first chunk's, so
    /// every later chunk is placed the same way (nothing searched again).
    placed: Option<Placement>,
    next: usize,
}

/// What the worker has to do: the newest single transfer, and the animation batch in progress.
#[derive(Default)]
struct Pending {
    single: Option<SingleJob>,
    batch: Option<BatchState>,
}

impl Pending {
    fn idle(&self) -> bool {
        self.single.is_none() && self.batch.is_none()
    }

    /// Newer jobs replace older ones of their kind.
    fn take(&mut self, job: Job) {
        match job {
            Job::Single { id, request, pose } => {
                self.single = Some(SingleJob { id, request, pose })
            }
            Job::Batch {
                id,
                request,
                frames,
            } => {
                self.batch = Some(BatchState {
                    id,
                    placed: request.placed,
                    request,
                    frames,
                    next: 0,
                })
            }
            Job::CancelBatch => self.batch = None,
        }
    }
}

/// Everything that has arrived, blocking first when there is nothing to do. `None` when the UI
/// has gone.
fn collect(jobs: &Receiver<Job>, block: bool) -> Option<Vec<Job>> {
    let mut incoming = Vec::new();
    if block {
        incoming.push(jobs.recv().ok()?);
    }
    loop {
        match jobs.try_recv() {
            Ok(j) => incoming.push(j),
            Err(TryRecvError::Empty) => return Some(incoming),
            Err(TryRecvError::Disconnected) => return None,
        }
    }
}

/// The pipeline and what it was built for.
struct Built {
    identity: Arc<Vec<Vec3>>,
    triangles: Arc<Vec<[u32; 3]>>,
    settings: JobSettings,
    pipeline: Pipeline,
}

/// Same data: the app sends a fresh copy of an unchanged identity whenever an input is redone
/// (a new pose), so the pointer alone would rebuild too often; comparing is cheap next to a
/// transfer.
fn same<T: PartialEq>(a: &Arc<Vec<T>>, b: &Arc<Vec<T>>) -> bool {
    Arc::ptr_eq(a, b) || a == b
}

/// The current identity's pipeline, and how many have been built.
struct Pipelines {
    current: Option<Built>,
    built: Arc<AtomicUsize>,
    /// Where the body model comes from, and the model once loaded (`Some(None)`: tried, failed).
    source: BodyModelSource,
    model: Option<Option<Arc<BodyModel>>>,
}

impl Pipelines {
    /// The body model, loaded from `source` on first use (one that cannot be loaded leaves the
    /// fit route out).
    fn body_model(&mut self) -> Option<Arc<BodyModel>> {
        let source = &self.source;
        self.model
            .get_or_insert_with(|| source.load().ok().flatten())
            .clone()
    }

    /// The pipeline for `req`: the current one unless the identity or the settings changed.
    fn get(&mut self, req: &Request) -> Result<&mut Pipeline, String> {
        let reusable = |b: &Built| {
            b.settings == req.settings
                && same(&b.identity, &req.identity)
                && same(&b.triangles, &req.identity_triangles)
        };
        let built = match self.current.take() {
            Some(b) if reusable(&b) => self.current.insert(b),
            // The old pipeline is dropped before the new one is factored (they can be large).
            _ => {
                let mut pipeline = Pipeline::new(
                    req.identity.to_vec(),
                    req.identity_triangles.to_vec(),
                    req.settings.pipeline(),
                )
                .map_err(|e| describe(&e))?;
                if let Some(model) = self.body_model() {
                    pipeline = pipeline.with_body_model(model);
                }
                self.built.fetch_add(1, Ordering::Relaxed);
                self.current.insert(Built {
                    identity: req.identity.clone(),
                    triangles: req.identity_triangles.clone(),
                    settings: req.settings,
                    pipeline,
                })
            }
        };
        Ok(&mut built.pipeline)
    }
}

/// The networks and the pipeline they run in.
struct Transfers {
    engines: Engines,
    pipelines: Pipelines,
}

impl Transfers {
    /// `frames` (one pose source) onto `req`'s identity; `placed` is reused for `auto` facings
    /// when this transfer takes the route it was found on.
    fn transfer(
        &mut self,
        req: &Request,
        frames: &[Vec<Vec3>],
        placed: Option<Placement>,
    ) -> Result<Transferred, String> {
        let pipeline = self.pipelines.get(req)?;
        if let Some(first) = frames.first() {
            let route = pipeline
                .route(first.len(), &req.pose_triangles)
                .map_err(|e| describe(&e))?;
            let hint = placed.filter(|p| p.route == route);
            let pick = |choice: FacingChoice, found: Option<Facing>| match (choice, found) {
                (FacingChoice::Auto, Some(f)) => FacingChoice::Fixed(f),
                (c, _) => c,
            };
            // Only the facings change per job: they are read at each transfer, so the pipeline
            // (and what it has factored) stays.
            pipeline.settings.identity_facing =
                pick(req.settings.identity_facing, hint.map(|p| p.identity));
            pipeline.settings.pose_facing = pick(req.settings.pose_facing, hint.map(|p| p.pose));
        }
        pipeline
            .transfer(
                &mut self.engines,
                req.settings.pose_up,
                frames,
                &req.pose_triangles,
                |_| {},
            )
            .map_err(|e| describe(&e))
    }

    fn run_single(&mut self, job: SingleJob) -> Reply {
        let SingleJob { id, request, pose } = job;
        let t = Instant::now();
        let result = self.transfer(&request, std::slice::from_ref(&*pose), request.placed);
        match result {
            Ok(done) => {
                let facing = (done.identity_facing, done.pose_facing);
                let route = done.route;
                match posed(done).into_iter().next() {
                    Some(result) => Reply::Single {
                        id,
                        result,
                        elapsed: t.elapsed(),
                        facing,
                        route,
                    },
                    None => Reply::Failed {
                        id,
                        message: "the transfer returned no result".into(),
                    },
                }
            }
            Err(message) => Reply::Failed { id, message },
        }
    }

    /// The batch's next chunk of frames (placed as the first chunk was); true when it is finished.
    fn run_chunk(&mut self, b: &mut BatchState) -> (Reply, bool) {
        let end = (b.next + BATCH_CHUNK).min(b.frames.len());
        let chunk = &b.frames[b.next..end];
        let t = Instant::now();
        // The learned and best-fit routes match (and choose) on the first frame they are given:
        // later chunks lead with the source's first frame so that every frame uses one match and
        // one route (as `npt transfer`), and its result is dropped.
        let lead = b.next > 0
            && b.placed.is_some_and(|p| {
                matches!(
                    p.route,
                    Route::Learned | Route::LearnedFromNetwork | Route::BestFit
                )
            });
        let result = if lead {
            let frames: Vec<Vec<Vec3>> = b.frames[..1].iter().chain(chunk).cloned().collect();
            self.transfer(&b.request, &frames, b.placed)
                .map(|mut done| {
                    done.frames.drain(..done.frames.len().min(1));
                    done.edge_distortions
                        .drain(..done.edge_distortions.len().min(1));
                    done
                })
        } else {
            self.transfer(&b.request, chunk, b.placed)
        };
        let reply = match result {
            Ok(done) => {
                b.placed = Some(Placement::of(&done));
                let route = done.route;
                Reply::Frames {
                    id: b.id,
                    first: b.next,
                    results: posed(done),
                    elapsed: t.elapsed(),
                    route,
                }
            }
            Err(message) => Reply::Failed { id: b.id, message },
        };
        b.next = end;
        let done = matches!(reply, Reply::Failed { .. }) || b.next >= b.frames.len();
        (reply, done)
    }
}

/// The pipeline's results as the UI keeps them.
fn posed(t: Transferred) -> Vec<Posed> {
    let figures = t
        .edge_distortions
        .into_iter()
        .chain(std::iter::repeat(None));
    t.frames
        .into_iter()
        .zip(figures)
        .map(|(positions, raw_edge_distortion)| Posed {
            positions,
            raw_edge_distortion,
        })
        .collect()
}

/// A pipeline error for the status line.
fn describe(e: &PipelineError) -> String {
    match e {
        // The pipeline's own words name the CLI's flag; here it is the panel's control.
        PipelineError::NoSharedTopology(why) => format!(
            "correspondence \"index\" needs meshes that share a topology, but {why} (choose auto \
             or none)"
        ),
        e => chain(e),
    }
}

fn run(
    config: WorkerConfig,
    jobs: Receiver<Job>,
    replies: Sender<Reply>,
    wake: impl Fn(),
    built: Arc<AtomicUsize>,
) {
    let send = |r: Reply| {
        let ok = replies.send(r).is_ok();
        wake();
        ok
    };
    let engines = match open(&config) {
        Ok((engines, weights, note)) => {
            send(Reply::Ready {
                backend: engines.backend.describe(),
                weights,
                note,
            });
            engines
        }
        Err(message) => {
            send(Reply::Unavailable(message));
            return;
        }
    };
    let mut transfers = Transfers {
        engines,
        pipelines: Pipelines {
            current: None,
            built,
            source: config.body_model.clone(),
            model: None,
        },
    };
    let mut pending = Pending::default();
    let mut described = transfers.engines.backend.describe();
    loop {
        // `auto` moves to the CPU when a GPU fails mid-job: tell the UI once it has happened.
        let now = transfers.engines.backend.describe();
        if now != described {
            described = now.clone();
            if !send(Reply::BackendChanged(now)) {
                return;
            }
        }
        let Some(incoming) = collect(&jobs, pending.idle()) else {
            return;
        };
        for job in incoming {
            pending.take(job);
        }
        // The single transfer first: it is what the user is looking at.
        let reply = if let Some(job) = pending.single.take() {
            transfers.run_single(job)
        } else if let Some(b) = pending.batch.as_mut() {
            let (reply, done) = transfers.run_chunk(b);
            if done {
                pending.batch = None;
            }
            reply
        } else {
            continue;
        };
        if !send(reply) {
            return;
        }
    }
}

type Opened = (Engines, String, Option<String>);

fn open(config: &WorkerConfig) -> Result<Opened, String> {
    let loaded = load_weights(config.weights.as_deref(), None).map_err(|e| chain(&e))?;
    let backend = open_backend(
        config.backend,
        config.adapter.as_deref(),
        &loaded.weights.network,
        // The panel shows the backend's description, which names a GPU failure and the fallback.
        None,
    )
    .map_err(|e| chain(&e))?;
    // The correspondence network opens on the same choice of engine, on first use.
    let engines = Engines::new(
        backend,
        config.backend,
        config.adapter.clone(),
        config.corr_weights.clone(),
    )
    .with_corr_notice(|m| eprintln!("npt-viewer warning: {m}"));
    // The file name and variant: a full path would push the panel wide and differ per machine.
    // The embedded copy shows as the file it was built from.
    let name = match npt_runtime::embedded(&loaded.path) {
        Some(e) => e.name.to_string(),
        None => loaded.path.file_name().map_or_else(
            || loaded.path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        ),
    };
    let label = format!("{name} ({})", loaded.weights.config().variant);
    Ok((engines, label, loaded.note))
}

/// An error with its causes, "a: b: c", for the status line.
pub fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(c) = src {
        s.push_str(": ");
        s.push_str(&c.to_string());
        src = c.source();
    }
    s
}

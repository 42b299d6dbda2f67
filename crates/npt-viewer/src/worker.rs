//! The transfer worker: one thread owns the network backend, so the UI thread never waits on it.
//!
//! The UI sends jobs tagged with an increasing id; the worker always runs the newest single
//! transfer first (it is what the user is looking at) and works through an animation batch a few
//! frames at a time in between, dropping any job that a newer one of its kind has replaced.

use glam::Vec3;
use npt_core::facing::{detect_facing, Facing, FacingChoice};
use npt_core::metrics::edge_distortion;
use npt_core::transfer::{transfer_with, TransferOptions};
use npt_core::Backend;
use npt_deform::refine::{Refiner, DEFAULT_SMOOTHING};
use npt_runtime::{load_weights, open_backend, BackendKind};
use std::path::PathBuf;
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
}

/// The facings a job asks for, and whether its results are refined onto the identity's surface
/// (`npt_deform::refine`, as `npt transfer` does unless `--no-refine`); `auto` facings are found on
/// the worker (as `npt transfer` does: [`detect_facing`] on the first pose). Both need the
/// identity's triangles.
#[derive(Debug, Clone)]
pub struct FacingRequest {
    pub identity: FacingChoice,
    pub pose: FacingChoice,
    pub triangles: Arc<Vec<[u32; 3]>>,
    pub refine: bool,
}

/// One result: the positions to show (refined when asked), and the edge distortion of the
/// network's own result against the identity, the plausibility figure (taken before the
/// refinement, which would hide a wrong facing or a mesh that is not a body).
#[derive(Debug, Clone)]
pub struct Posed {
    pub positions: Vec<Vec3>,
    pub raw_edge_distortion: Option<f64>,
}

pub enum Job {
    /// One pose onto the identity.
    Single {
        id: u64,
        identity: Arc<Vec<Vec3>>,
        pose: Arc<Vec<Vec3>>,
        options: TransferOptions,
        facing: FacingRequest,
    },
    /// Every frame of an animation onto the identity, reported frame by frame.
    Batch {
        id: u64,
        identity: Arc<Vec<Vec3>>,
        frames: Arc<Vec<Vec<Vec3>>>,
        options: TransferOptions,
        facing: FacingRequest,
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
    },
    Frames {
        id: u64,
        first: usize,
        results: Vec<Posed>,
        elapsed: Duration,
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
}

impl Worker {
    /// Starts the thread. `wake` is called after every reply (the app passes egui's
    /// `request_repaint`), so results show up without user input.
    pub fn spawn(config: WorkerConfig, wake: impl Fn() + Send + 'static) -> Self {
        let (jobs, job_rx) = mpsc::channel();
        let (reply_tx, replies) = mpsc::channel();
        let spawned = std::thread::Builder::new()
            .name("npt-transfer".into())
            .spawn(move || run(config, job_rx, reply_tx, wake));
        if let Err(e) = spawned {
            // The channel is still open on our side; the UI shows the reason.
            let (tx, rx) = mpsc::channel();
            let _ = tx.send(Reply::Unavailable(format!(
                "cannot start the transfer thread: {e}"
            )));
            return Self { jobs, replies: rx };
        }
        Self { jobs, replies }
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
}

struct BatchState {
    id: u64,
    identity: Arc<Vec<Vec3>>,
    frames: Arc<Vec<Vec<Vec3>>>,
    options: TransferOptions,
    /// Taken (and resolved into `options`) before the first chunk.
    facing: Option<FacingRequest>,
    /// Made with the first chunk when the batch refines, used for every chunk.
    refiner: Option<Refiner>,
    /// The identity's triangles, kept from the request for the raw edge distortion.
    triangles: Option<Arc<Vec<[u32; 3]>>>,
    next: usize,
}

type SingleJob = (
    u64,
    Arc<Vec<Vec3>>,
    Arc<Vec<Vec3>>,
    TransferOptions,
    FacingRequest,
);

/// Puts the requested facings into `options`, finding `auto` ones with the first pose.
fn place(
    backend: &mut dyn Backend,
    identity: &[Vec3],
    pose: &[Vec3],
    options: &mut TransferOptions,
    req: &FacingRequest,
) -> Result<(), String> {
    if let (Some(i), Some(p)) = (req.identity.known(), req.pose.known()) {
        options.identity_facing = i;
        options.pose_facing = p;
        return Ok(());
    }
    let found = detect_facing(
        backend,
        identity,
        &req.triangles,
        pose,
        options,
        req.identity,
        req.pose,
    )
    .map_err(|e| chain(&e))?;
    options.identity_facing = found.identity;
    options.pose_facing = found.pose;
    Ok(())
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
            Job::Single {
                id,
                identity,
                pose,
                options,
                facing,
            } => self.single = Some((id, identity, pose, options, facing)),
            Job::Batch {
                id,
                identity,
                frames,
                options,
                facing,
            } => {
                self.batch = Some(BatchState {
                    id,
                    identity,
                    frames,
                    options,
                    facing: Some(facing),
                    refiner: None,
                    triangles: None,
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

/// The refinement a request asks for, onto `identity`.
fn refiner_for(identity: &[Vec3], req: &FacingRequest) -> Result<Option<Refiner>, String> {
    req.refine
        .then(|| Refiner::new(identity, &req.triangles, DEFAULT_SMOOTHING))
        .transpose()
        .map_err(|e| e.to_string())
}

/// The network's results as shown: refined when asked, each with its raw edge distortion.
fn posed(
    raw: Vec<Vec<Vec3>>,
    identity: &[Vec3],
    triangles: &[[u32; 3]],
    refiner: Option<&Refiner>,
) -> Result<Vec<Posed>, String> {
    raw.into_iter()
        .map(|r| {
            let raw_edge_distortion = edge_distortion(triangles, &r, identity);
            let positions = match refiner {
                Some(f) => f.refine(&r).map_err(|e| e.to_string())?,
                None => r,
            };
            Ok(Posed {
                positions,
                raw_edge_distortion,
            })
        })
        .collect()
}

fn run_single(backend: &mut dyn Backend, job: SingleJob) -> Reply {
    let (id, identity, pose, mut options, facing) = job;
    let t = Instant::now();
    let result = place(backend, &identity, &pose, &mut options, &facing).and_then(|()| {
        let raw = transfer_with(backend, &identity, &[pose.as_slice()], &options)
            .map_err(|e| e.to_string())?;
        let refiner = refiner_for(&identity, &facing)?;
        posed(raw, &identity, &facing.triangles, refiner.as_ref())
    });
    match result {
        Ok(mut out) if !out.is_empty() => Reply::Single {
            id,
            result: out.swap_remove(0),
            elapsed: t.elapsed(),
            facing: (options.identity_facing, options.pose_facing),
        },
        Ok(_) => Reply::Failed {
            id,
            message: "the backend returned no result".into(),
        },
        Err(message) => Reply::Failed { id, message },
    }
}

/// The batch's next chunk of frames (its facings found on the first); true when it is finished.
fn run_chunk(backend: &mut dyn Backend, b: &mut BatchState) -> (Reply, bool) {
    let end = (b.next + BATCH_CHUNK).min(b.frames.len());
    let chunk: Vec<&[Vec3]> = b.frames[b.next..end].iter().map(Vec::as_slice).collect();
    let t = Instant::now();
    let placed = match (b.facing.take(), chunk.first()) {
        (Some(req), Some(first)) => place(backend, &b.identity, first, &mut b.options, &req)
            .and_then(|()| {
                b.refiner = refiner_for(&b.identity, &req)?;
                b.triangles = Some(req.triangles);
                Ok(())
            }),
        _ => Ok(()),
    };
    let result = placed.and_then(|()| {
        let raw =
            transfer_with(backend, &b.identity, &chunk, &b.options).map_err(|e| e.to_string())?;
        let triangles = b.triangles.as_deref().map_or(&[][..], Vec::as_slice);
        posed(raw, &b.identity, triangles, b.refiner.as_ref())
    });
    let reply = match result {
        Ok(out) => Reply::Frames {
            id: b.id,
            first: b.next,
            results: out,
            elapsed: t.elapsed(),
        },
        Err(message) => Reply::Failed { id: b.id, message },
    };
    b.next = end;
    let done = matches!(reply, Reply::Failed { .. }) || b.next >= b.frames.len();
    (reply, done)
}

fn run(config: WorkerConfig, jobs: Receiver<Job>, replies: Sender<Reply>, wake: impl Fn()) {
    let send = |r: Reply| {
        let ok = replies.send(r).is_ok();
        wake();
        ok
    };
    let mut backend = match open(&config) {
        Ok((b, weights, note)) => {
            send(Reply::Ready {
                backend: b.describe(),
                weights,
                note,
            });
            b
        }
        Err(message) => {
            send(Reply::Unavailable(message));
            return;
        }
    };
    let mut pending = Pending::default();
    let mut described = backend.describe();
    loop {
        // `auto` moves to the CPU when a GPU fails mid-job: tell the UI once it has happened.
        let now = backend.describe();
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
            run_single(backend.as_mut(), job)
        } else if let Some(b) = pending.batch.as_mut() {
            let (reply, done) = run_chunk(backend.as_mut(), b);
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

type Opened = (Box<dyn Backend + Send>, String, Option<String>);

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
    // The file name and variant: a full path would push the panel wide and differ per machine.
    let name = loaded.path.file_name().map_or_else(
        || loaded.path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let label = format!("{name} ({})", loaded.weights.config().variant);
    Ok((backend, label, loaded.note))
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

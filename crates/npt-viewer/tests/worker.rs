//! The transfer worker without a window: routes, their errors, and the pipeline kept between jobs.

use glam::Vec3;
use npt_core::correspondence::Correspondence;
use npt_geom::facing::{Facing, FacingChoice};
use npt_mesh::Mesh;
use npt_runtime::{BackendKind, Route};
use npt_viewer::worker::{BodyModelSource, Job, JobSettings, Reply, Request, Worker};
use npt_viewer::WorkerConfig;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

/// A loaded 2-core machine can take long over a cold backend and a few transfers.
const WAIT: Duration = Duration::from_secs(300);

fn sample(name: &str) -> Mesh {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/samples")
        .join(name);
    npt_mesh::load_mesh(&path).expect("shipped sample loads")
}

fn worker(config: WorkerConfig) -> Worker {
    let w = Worker::spawn(
        WorkerConfig {
            // Same numbers on every machine (a GPU machine would pick its GPU).
            backend: BackendKind::Cpu,
            ..config
        },
        || {},
    );
    match w.recv_timeout(WAIT) {
        Some(Reply::Ready { .. }) => w,
        Some(Reply::Unavailable(e)) => panic!("no backend: {e}"),
        other => panic!("expected Ready, got {other:?}"),
    }
}

/// The worker's answer to job `id` (other replies are skipped).
fn answer(w: &Worker, id: u64) -> Reply {
    let deadline = std::time::Instant::now() + WAIT;
    while std::time::Instant::now() < deadline {
        match w.recv_timeout(Duration::from_millis(200)) {
            Some(r @ (Reply::Single { id: i, .. } | Reply::Failed { id: i, .. })) if i == id => {
                return r
            }
            _ => {}
        }
    }
    panic!("no answer to job {id} within {WAIT:?}");
}

fn request(identity: &Mesh, pose: &Mesh, settings: JobSettings) -> Request {
    Request {
        identity: Arc::new(identity.positions.clone()),
        identity_triangles: Arc::new(identity.triangles.clone()),
        pose_triangles: Arc::new(pose.triangles.clone()),
        settings,
        placed: None,
    }
}

fn single(w: &Worker, id: u64, identity: &Mesh, pose: &Mesh, settings: JobSettings) -> Reply {
    assert!(w.send(Job::Single {
        id,
        request: request(identity, pose, settings),
        pose: Arc::new(pose.positions.clone()),
    }));
    answer(w, id)
}

/// The sample files are OBJ (Z up) and face +z: fixed facings spare the network route the
/// facing search, which these tests do not look at.
fn settings(correspondence: Correspondence) -> JobSettings {
    JobSettings {
        identity_facing: FacingChoice::Fixed(Facing::PlusZ),
        pose_facing: FacingChoice::Fixed(Facing::PlusZ),
        correspondence,
        ..JobSettings::default()
    }
}

#[test]
fn routes_follow_the_correspondence_and_the_pipeline_is_kept_between_poses() {
    // The sample pose and identity are bodies of the kit's template: one topology.
    let identity = sample("identity.obj");
    let pose = sample("pose.obj");
    let w = worker(WorkerConfig::default());

    let auto = JobSettings {
        correspondence: Correspondence::Auto,
        ..JobSettings::default()
    };
    let first = match single(&w, 1, &identity, &pose, auto) {
        Reply::Single {
            result,
            route,
            facing,
            ..
        } => {
            assert_eq!(route, Route::VertexOrder);
            // The identity keeps the convention (nothing searched); the pose gets the turn that
            // lines it up with the identity vertex by vertex.
            assert_eq!(facing.0, Facing::PlusZ);
            assert_eq!(result.positions.len(), identity.positions.len());
            result.positions
        }
        other => panic!("expected a result, got {other:?}"),
    };
    assert_eq!(w.pipelines_built(), 1);

    // Another pose onto the same identity (as when dragging through poses): the same pipeline,
    // nothing factored again.
    let moved = Mesh {
        positions: pose
            .positions
            .iter()
            .map(|p| *p + Vec3::new(0.0, 0.0, 0.02 * p.x))
            .collect(),
        ..pose.clone()
    };
    match single(&w, 2, &identity, &moved, auto) {
        Reply::Single { result, route, .. } => {
            assert_eq!(route, Route::VertexOrder);
            assert_ne!(result.positions, first, "another pose gives another result");
        }
        other => panic!("expected a result, got {other:?}"),
    }
    assert_eq!(
        w.pipelines_built(),
        1,
        "a new pose alone rebuilt the pipeline"
    );

    // No correspondence: the network (refined), on a pipeline for the new setting.
    match single(&w, 3, &identity, &pose, settings(Correspondence::None)) {
        Reply::Single {
            result,
            route,
            facing,
            ..
        } => {
            assert_eq!(route, Route::Network);
            assert_eq!(facing, (Facing::PlusZ, Facing::PlusZ));
            assert_eq!(result.positions.len(), identity.positions.len());
            assert!(result.raw_edge_distortion.is_some());
        }
        other => panic!("expected a result, got {other:?}"),
    }
    assert_eq!(w.pipelines_built(), 2);
}

#[test]
fn index_on_meshes_of_two_topologies_and_a_missing_correspondence_network_are_failures() {
    let identity = sample("identity_remeshed.obj");
    let pose = sample("pose.obj");
    let missing = std::env::temp_dir().join(format!(
        "npt-viewer-no-such-corr-{}.safetensors",
        std::process::id()
    ));
    let w = worker(WorkerConfig {
        corr_weights: Some(missing.clone()),
        ..WorkerConfig::default()
    });

    // Refinement off: the failure comes before any transfer, no need to factor the identity.
    let index = JobSettings {
        refine: false,
        ..settings(Correspondence::Index)
    };
    match single(&w, 1, &identity, &pose, index) {
        Reply::Failed { message, .. } => {
            let (n_identity, n_pose) = (identity.positions.len(), pose.positions.len());
            assert_ne!(n_identity, n_pose);
            assert!(
                message.contains(&format!("identity has {n_identity} vertices"))
                    && message.contains(&format!("pose mesh {n_pose}")),
                "{message}"
            );
            assert!(message.contains("index"), "{message}");
        }
        other => panic!("expected a failure, got {other:?}"),
    }

    let learned = JobSettings {
        refine: false,
        ..settings(Correspondence::Learned)
    };
    match single(&w, 2, &identity, &pose, learned) {
        Reply::Failed { message, .. } => {
            let name = missing
                .file_name()
                .map(|n| n.to_string_lossy().into_owned());
            assert!(
                name.is_some_and(|n| message.contains(&n)),
                "the message names the file: {message}"
            );
        }
        other => panic!("expected a failure, got {other:?}"),
    }

    // The worker goes on after failures: the same pair with auto takes the network (the
    // topologies differ).
    match single(&w, 3, &identity, &pose, index_to_auto(index)) {
        Reply::Single { route, .. } => assert_eq!(route, Route::Network),
        other => panic!("expected a result, got {other:?}"),
    }
}

fn index_to_auto(s: JobSettings) -> JobSettings {
    JobSettings {
        correspondence: Correspondence::Auto,
        ..s
    }
}

#[test]
fn a_learned_batch_uses_one_match_for_every_chunk() {
    let identity = sample("identity_remeshed.obj");
    let pose = sample("pose.obj");
    let w = worker(WorkerConfig::default());
    // Six frames, two chunks; the last frame is the first again. The learned route matches on
    // the first frame it gets: with one match for the whole source, frame 5 comes out as frame 0
    // did (with a match from frame 4 it would not).
    let bend = |k: f32| -> Vec<Vec3> {
        pose.positions
            .iter()
            .map(|p| *p + Vec3::new(0.0, 0.03 * k * p.z, 0.0))
            .collect()
    };
    let frames: Vec<Vec<Vec3>> = vec![
        pose.positions.clone(),
        bend(1.0),
        bend(2.0),
        bend(3.0),
        bend(4.0),
        pose.positions.clone(),
    ];
    let learned = JobSettings {
        refine: false,
        ..settings(Correspondence::Learned)
    };
    assert!(w.send(Job::Batch {
        id: 1,
        request: request(&identity, &pose, learned),
        frames: Arc::new(frames),
    }));
    let mut results = Vec::new();
    let deadline = std::time::Instant::now() + WAIT;
    while results.len() < 6 && std::time::Instant::now() < deadline {
        match w.recv_timeout(Duration::from_millis(200)) {
            Some(Reply::Frames {
                first,
                results: r,
                route,
                ..
            }) => {
                assert_eq!(route, Route::Learned);
                assert_eq!(first, results.len());
                results.extend(r);
            }
            Some(Reply::Failed { message, .. }) => panic!("{message}"),
            _ => {}
        }
    }
    assert_eq!(results.len(), 6);
    assert!(results
        .iter()
        .all(|r| r.positions.len() == identity.positions.len()));
    let worst = results[0]
        .positions
        .iter()
        .zip(&results[5].positions)
        .map(|(a, b)| (*a - *b).length())
        .fold(0f32, f32::max);
    assert!(worst < 1e-4, "frame 5 differs from frame 0 by {worst}");
    assert!(results[1].positions != results[0].positions);
}

/// With the built-in body model (as the app has it), bodies of the kit's template go by the body
/// model's fit, and so do meshes of another topology (from the correspondence network's
/// coordinates).
#[test]
fn with_the_body_model_template_bodies_take_the_fit_route() {
    let w = worker(WorkerConfig {
        body_model: BodyModelSource::embedded(),
        ..WorkerConfig::default()
    });
    let identity = sample("identity.obj");
    let pose = sample("pose.obj");
    match single(&w, 1, &identity, &pose, settings(Correspondence::Auto)) {
        Reply::Single { result, route, .. } => {
            assert_eq!(route, Route::Fit);
            assert_eq!(result.positions.len(), identity.positions.len());
        }
        other => panic!("expected a result, got {other:?}"),
    }
    // Another topology: the fit from the correspondence network's coordinates.
    let remeshed = sample("identity_remeshed.obj");
    match single(&w, 2, &remeshed, &pose, settings(Correspondence::Fit)) {
        Reply::Single { result, route, .. } => {
            assert_eq!(route, Route::Fit);
            assert_eq!(result.positions.len(), remeshed.positions.len());
        }
        other => panic!("expected a result, got {other:?}"),
    }
}

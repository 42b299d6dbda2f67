//! No silent turns on kit bodies (issue 35): every benchmark pair of the body kit, posed as
//! `npt kit pose` writes it (OBJ, Z up: the kit's own coordinates, facing +z), through the pipeline
//! `npt transfer` runs with default flags: in the kit's vertex order without the body model (the
//! vertex-order route, what `npt transfer` takes where it finds no kit) and with it (the fit route,
//! where it does), and with the pose shuffled (the network route). Every reported facing must be
//! +z and no result may be turned against the ground truth. Also the chain of two transfers that
//! came back turned, and one identity with many sources.

use glam::Vec3;
use npt_body::{BodyModel, Kit, PoseRef, PoseSet};
use npt_core::correspondence::Correspondence;
use npt_core::transfer::ScaleMode;
use npt_deform::refine::DEFAULT_SMOOTHING;
use npt_geom::facing::{yaw_by_order, Facing, FacingChoice};
use npt_geom::metrics::pmd;
use npt_geom::perturb::{permute_points, permute_triangles};
use npt_mesh::random::SplitMix64;
use npt_mesh::UpAxis;
use npt_runtime::{load_weights, open_backend, BackendKind, Engines, Pipeline, Route, Settings};
use std::path::Path;
use std::sync::Arc;

fn kit() -> Kit {
    Kit::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/kit/anny_kit.safetensors"))
        .expect("the kit ships in assets/kit")
}

fn body_model(kit: &Kit) -> Arc<BodyModel> {
    Arc::new(npt_runtime::fit_route::body_model(kit).unwrap())
}

/// What `npt transfer` runs for two Z-up OBJ files with no flags (`Converter::open`).
fn default_settings() -> Settings {
    Settings {
        identity_up: UpAxis::Z,
        pose_up: None,
        identity_facing: FacingChoice::Auto,
        pose_facing: FacingChoice::Auto,
        scale: ScaleMode::Auto,
        weld: true,
        refine: Some(DEFAULT_SMOOTHING),
        correspondence: Correspondence::Auto,
        batch: 8,
    }
}

fn engines() -> Engines {
    let weights = load_weights(None, None).expect("shipped weights");
    let backend = open_backend(BackendKind::Cpu, None, &weights.weights.network, None).unwrap();
    Engines::new(backend, BackendKind::Cpu, None, None)
}

/// What one transfer made and reported.
struct Done {
    result: Vec<Vec3>,
    route: Route,
    identity: Facing,
    pose: Facing,
    line: String,
}

/// One default transfer, with the body model when given (as `npt transfer` has it where it finds
/// the kit).
fn transfer(
    engines: &mut Engines,
    model: Option<&Arc<BodyModel>>,
    identity: (&[Vec3], &[[u32; 3]]),
    pose: (&[Vec3], &[[u32; 3]]),
) -> Done {
    let mut p =
        Pipeline::new(identity.0.to_vec(), identity.1.to_vec(), default_settings()).unwrap();
    if let Some(m) = model {
        p = p.with_body_model(m.clone());
    }
    let mut out = p
        .transfer(engines, UpAxis::Z, &[pose.0.to_vec()], pose.1, |_| {})
        .unwrap();
    Done {
        line: out.describe(),
        result: out.frames.remove(0),
        route: out.route,
        identity: out.identity_facing,
        pose: out.pose_facing,
    }
}

/// A failure line when a transfer is turned: a facing other than +z, or a result that lines up
/// with its ground truth only turned (the robust fit's yaw over 20 degrees).
fn turned(what: &str, d: &Done, truth: &[Vec3], triangles: &[[u32; 3]]) -> Option<String> {
    let yaw = yaw_by_order(truth, &d.result, triangles)
        .expect("measurable")
        .yaw_deg;
    (d.identity != Facing::PlusZ || d.pose != Facing::PlusZ || yaw.abs() > 20.0)
        .then(|| format!("{what}: yaw {yaw:.0}; {}", d.line))
}

#[test]
fn benchmark_pairs_come_out_unturned_with_default_flags() {
    let kit = kit();
    let tris = kit.triangles();
    let mut engines = engines();
    let model = body_model(&kit);
    let mut rng = SplitMix64::new(35);
    let pairs = kit.benchmark();
    assert!(pairs.len() >= 72, "the benchmark has {} pairs", pairs.len());
    let mut failures = Vec::new();
    let mut fallbacks = 0;
    for (k, pair) in pairs.iter().enumerate() {
        let m = kit.pair_meshes(pair).unwrap();
        let (id, pose, gt) = (
            &m.identity.positions,
            &m.pose.positions,
            &m.ground_truth.positions,
        );
        // Vertex order kept, no body model: the vertex-order route, on every pair.
        let d = transfer(&mut engines, None, (id, tris), (pose, tris));
        assert_eq!(d.route, Route::VertexOrder);
        failures.extend(turned(&format!("pair {k} in order"), &d, gt, tris));
        // With the body model: the fit route, every twelfth pair (two fits each), 6 of each set.
        if k % 12 == 0 {
            let d = transfer(&mut engines, Some(&model), (id, tris), (pose, tris));
            assert_eq!(d.route, Route::Fit, "{}", d.line);
            failures.extend(turned(&format!("pair {k} by fit"), &d, gt, tris));
        }
        // The pose shuffled: every third pair, 72 in all, 24 of each set (the network's facing
        // search is the costly part of this test). Without the body model the network route;
        // with it (every other one of those) the fit from the pose's canonical coordinates.
        if k % 3 == 0 {
            let perm = rng.permutation(pose.len());
            let pose_s = permute_points(pose, &perm);
            let tris_s = permute_triangles(tris, &perm);
            let with_model = k % 6 == 0;
            let d = transfer(
                &mut engines,
                with_model.then_some(&model),
                (id, tris),
                (&pose_s, &tris_s),
            );
            if with_model {
                // A fit that stays far hands the source to the network, and says so.
                let fell_back = d.route == Route::Network && d.line.contains("used instead");
                assert!(d.route == Route::Fit || fell_back, "pair {k}: {}", d.line);
                fallbacks += usize::from(fell_back);
            } else {
                assert_eq!(d.route, Route::Network, "pair {k}: {}", d.line);
            }
            failures.extend(turned(&format!("pair {k} shuffled"), &d, gt, tris));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // The benchmark's shuffled fits stay within 1 cm on all but a few wide poses (docs/FIT.md).
    assert!(
        fallbacks <= 3,
        "{fallbacks} of 36 shuffled fits fell back to the network"
    );
}

fn posed(kit: &Kit, identity: usize, set: PoseSet, index: usize) -> Vec<Vec3> {
    kit.posed(identity, PoseRef::new(set, index))
        .unwrap()
        .positions
}

/// Body 25 in unseen:7 onto body 20 (seen:5), then that result back onto body 25 (seen:3): the
/// round trip lands near body 25 in unseen:7 (issue 35 measured 2,091 when the second step picked
/// a +x pose facing; the first step alone is about 7 by vertex order), by either route through the
/// shared vertex order.
#[test]
fn a_chain_of_two_transfers_through_the_vertex_order_comes_back() {
    let kit = kit();
    let tris = kit.triangles();
    let mut engines = engines();
    let model = body_model(&kit);
    let truth = posed(&kit, 25, PoseSet::Unseen, 7);
    let middle = posed(&kit, 20, PoseSet::Seen, 5);
    let back_onto = posed(&kit, 25, PoseSet::Seen, 3);
    for (model, want, bound) in [
        (None, Route::VertexOrder, 15.0),
        (Some(&model), Route::Fit, 1.0),
    ] {
        let first = transfer(&mut engines, model, (&middle, tris), (&truth, tris));
        assert_eq!(
            (first.route, first.pose),
            (want, Facing::PlusZ),
            "{}",
            first.line
        );
        let back = transfer(
            &mut engines,
            model,
            (&back_onto, tris),
            (&first.result, tris),
        );
        assert_eq!(back.pose, Facing::PlusZ, "{}", back.line);
        let e4 = pmd(&back.result, &truth).unwrap() * 1e4;
        assert!(
            e4 <= bound,
            "{want:?}: round trip PMD x1e-4 {e4:.2}; {}",
            back.line
        );
    }
}

/// A batch job's shape: one pipeline (one identity) for many pose sources of different poses and
/// all three routes in turn, as `npt batch` and the viewer keep it. The identity's facing found
/// with the first source is kept for the rest; no source may come out turned.
#[test]
fn one_identity_many_sources_keep_their_facings() {
    let kit = kit();
    let tris = kit.triangles();
    let mut engines = engines();
    let identity = posed(&kit, 22, PoseSet::Seen, 11);
    let mut rng = SplitMix64::new(7);
    let sources = [
        (17, PoseSet::Unseen, 3),
        (23, PoseSet::WideUnseen, 12),
        (19, PoseSet::Seen, 40),
        (26, PoseSet::WideUnseen, 31),
        (18, PoseSet::Unseen, 22),
        (21, PoseSet::Seen, 99),
    ];
    for model in [None, Some(body_model(&kit))] {
        let mut p = Pipeline::new(identity.clone(), tris.to_vec(), default_settings()).unwrap();
        if let Some(m) = model {
            p = p.with_body_model(m);
        }
        for (k, (body, set, index)) in sources.into_iter().enumerate() {
            let pose = posed(&kit, body, set, index);
            let (points, triangles) = if k % 2 == 0 {
                (pose, tris.to_vec())
            } else {
                let perm = rng.permutation(pose.len());
                (permute_points(&pose, &perm), permute_triangles(tris, &perm))
            };
            let out = p
                .transfer(&mut engines, UpAxis::Z, &[points], &triangles, |_| {})
                .unwrap();
            assert_eq!(
                (out.identity_facing, out.pose_facing),
                (Facing::PlusZ, Facing::PlusZ),
                "source {k}: {}",
                out.describe()
            );
        }
    }
}

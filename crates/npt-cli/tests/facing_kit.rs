//! No silent turns on kit bodies (issue 35): every benchmark pair of the body kit, posed as
//! `npt kit pose` writes it (OBJ, Z up: the kit's own coordinates, facing +z), through the pipeline
//! `npt transfer` runs with default flags, once in the kit's vertex order (the vertex-order route)
//! and once with the pose shuffled (the network route). Every reported facing must be +z and no
//! result may be turned against the ground truth. Also the chain of two vertex-order transfers
//! that came back turned.

use glam::Vec3;
use npt_body::{Kit, PoseRef, PoseSet};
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

fn kit() -> Kit {
    Kit::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/kit/anny_kit.safetensors"))
        .expect("the kit ships in assets/kit")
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

/// One default transfer: the result, its route, and the facings it reports.
fn transfer(
    engines: &mut Engines,
    identity: (&[Vec3], &[[u32; 3]]),
    pose: (&[Vec3], &[[u32; 3]]),
) -> (Vec<Vec3>, Route, Facing, Facing, String) {
    let mut p =
        Pipeline::new(identity.0.to_vec(), identity.1.to_vec(), default_settings()).unwrap();
    let mut out = p
        .transfer(engines, UpAxis::Z, &[pose.0.to_vec()], pose.1, |_| {})
        .unwrap();
    let line = out.describe();
    (
        out.frames.remove(0),
        out.route,
        out.identity_facing,
        out.pose_facing,
        line,
    )
}

/// The yaw (degrees) that lines a result up with its ground truth: near 0 unless it came out
/// turned.
fn yaw_against(truth: &[Vec3], result: &[Vec3], triangles: &[[u32; 3]]) -> f32 {
    yaw_by_order(truth, result, triangles)
        .expect("measurable")
        .yaw_deg
}

#[test]
fn benchmark_pairs_come_out_unturned_with_default_flags() {
    let kit = kit();
    let tris = kit.triangles();
    let mut engines = engines();
    let mut rng = SplitMix64::new(35);
    let pairs = kit.benchmark();
    assert!(pairs.len() >= 72, "the benchmark has {} pairs", pairs.len());
    let mut failures = Vec::new();
    for (k, pair) in pairs.iter().enumerate() {
        let m = kit.pair_meshes(pair).unwrap();
        let (id, pose, gt) = (
            &m.identity.positions,
            &m.pose.positions,
            &m.ground_truth.positions,
        );
        // Vertex order kept: the vertex-order route, on every pair.
        let (out, route, fi, fp, line) = transfer(&mut engines, (id, tris), (pose, tris));
        assert_eq!(route, Route::VertexOrder);
        let yaw = yaw_against(gt, &out, tris);
        if fi != Facing::PlusZ || fp != Facing::PlusZ || yaw.abs() > 20.0 {
            failures.push(format!("pair {k} in order: yaw {yaw:.0}; {line}"));
        }
        // The pose shuffled: the network route. Every third pair, 72 in all, 24 of each set (the
        // network's facing search and transfer are the costly part of this test).
        if k % 3 == 0 {
            let perm = rng.permutation(pose.len());
            let pose_s = permute_points(pose, &perm);
            let tris_s = permute_triangles(tris, &perm);
            let (out, route, fi, fp, line) = transfer(&mut engines, (id, tris), (&pose_s, &tris_s));
            assert_eq!(route, Route::Network);
            let yaw = yaw_against(gt, &out, tris);
            if fi != Facing::PlusZ || fp != Facing::PlusZ || yaw.abs() > 20.0 {
                failures.push(format!("pair {k} shuffled: yaw {yaw:.0}; {line}"));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

fn posed(kit: &Kit, identity: usize, set: PoseSet, index: usize) -> Vec<Vec3> {
    kit.posed(identity, PoseRef::new(set, index))
        .unwrap()
        .positions
}

/// Body 25 in unseen:7 onto body 20 (seen:5), then that result back onto body 25 (seen:3): the
/// round trip lands near body 25 in unseen:7 (issue 35 measured 2,091 when the second step picked
/// a +x pose facing; the first step alone is about 7).
#[test]
fn a_chain_of_two_vertex_order_transfers_comes_back() {
    let kit = kit();
    let tris = kit.triangles();
    let mut engines = engines();
    let truth = posed(&kit, 25, PoseSet::Unseen, 7);
    let middle = posed(&kit, 20, PoseSet::Seen, 5);
    let (first, route, _, fp, line) = transfer(&mut engines, (&middle, tris), (&truth, tris));
    assert_eq!((route, fp), (Route::VertexOrder, Facing::PlusZ), "{line}");
    let back_onto = posed(&kit, 25, PoseSet::Seen, 3);
    let (back, _, _, fp, line) = transfer(&mut engines, (&back_onto, tris), (&first, tris));
    assert_eq!(fp, Facing::PlusZ, "{line}");
    let e4 = pmd(&back, &truth).unwrap() * 1e4;
    assert!(e4 <= 15.0, "round trip PMD x1e-4 {e4:.2}; {line}");
}

/// A batch job's shape: one pipeline (one identity) for many pose sources of different poses and
/// both routes in turn, as `npt batch` and the viewer keep it. The identity's facing found with
/// the first source is kept for the rest; no source may come out turned.
#[test]
fn one_identity_many_sources_keep_their_facings() {
    let kit = kit();
    let tris = kit.triangles();
    let mut engines = engines();
    let identity = posed(&kit, 22, PoseSet::Seen, 11);
    let mut p = Pipeline::new(identity.clone(), tris.to_vec(), default_settings()).unwrap();
    let mut rng = SplitMix64::new(7);
    let sources = [
        (17, PoseSet::Unseen, 3),
        (23, PoseSet::WideUnseen, 12),
        (19, PoseSet::Seen, 40),
        (26, PoseSet::WideUnseen, 31),
        (18, PoseSet::Unseen, 22),
        (21, PoseSet::Seen, 99),
    ];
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

//! The viewer rendered headless (egui_kittest + wgpu on lavapipe, paint callbacks included): a kit
//! pair is loaded, transferred on the worker, and the rendered image is checked.
//!
//! Kit bodies share one topology, so by default (`correspondence: auto`) they take the
//! vertex-order route; the tests of the network's behaviour (its snapshots, refinement, facing
//! search, permutation invariance) pin `none`, the network's route.

use egui_kittest::kittest::Queryable;
use egui_kittest::{Harness, SnapshotOptions};
use image::RgbaImage;
use npt_core::correspondence::Correspondence;
use npt_runtime::{BackendKind, Route};
use npt_viewer::{SampleChoice, Settings, ViewerApp, ViewerOptions, WorkerConfig};
use std::time::Duration;

/// Transfer on the CPU backend of a 2-core machine takes about a second; a cold start of the
/// backend and a loaded machine can take much longer.
const WAIT: Duration = Duration::from_secs(180);
const SIZE: egui::Vec2 = egui::Vec2::new(1180.0, 620.0);

fn harness(sample: usize) -> Harness<'static, ViewerApp> {
    harness_with(sample, Correspondence::Auto)
}

/// The network's route whatever the meshes.
fn network_harness(sample: usize) -> Harness<'static, ViewerApp> {
    harness_with(sample, Correspondence::None)
}

fn harness_with(sample: usize, correspondence: Correspondence) -> Harness<'static, ViewerApp> {
    let options = ViewerOptions {
        sample: Some(SampleChoice::Benchmark(sample)),
        // The native CPU backend everywhere (a GPU machine would pick its GPU): same numbers
        // for the snapshot on every machine.
        worker: WorkerConfig {
            backend: BackendKind::Cpu,
            ..Default::default()
        },
        settings: Settings {
            correspondence,
            ..Settings::default()
        },
        ..Default::default()
    };
    let mut h = Harness::builder()
        .with_size(SIZE)
        .with_pixels_per_point(1.0)
        .wgpu()
        .build_eframe(|cc| ViewerApp::new(cc, options).expect("viewer app on a wgpu render state"));
    settle(&mut h);
    h
}

/// Waits for the worker, then runs frames until egui is idle.
fn settle(h: &mut Harness<'static, ViewerApp>) {
    h.state_mut().wait_idle(WAIT).expect("transfer finished");
    h.run();
}

/// Pixels of `rect` (points; the harness runs at 1 pixel per point).
fn crop(img: &RgbaImage, rect: egui::Rect) -> RgbaImage {
    let x = rect.left().round().max(0.0) as u32;
    let y = rect.top().round().max(0.0) as u32;
    let w = (rect.width().round() as u32).min(img.width() - x);
    let h = (rect.height().round() as u32).min(img.height() - y);
    image::imageops::crop_imm(img, x, y, w, h).to_image()
}

/// Fraction of pixels that differ from the top-left pixel (the viewport background) by more
/// than a faint grid line does.
fn covered(img: &RgbaImage) -> f64 {
    let bg = *img.get_pixel(2, 2);
    let n = img
        .pixels()
        .filter(|p| {
            (0..3)
                .map(|c| (p[c] as i32 - bg[c] as i32).abs())
                .sum::<i32>()
                > 60
        })
        .count();
    n as f64 / (img.width() * img.height()) as f64
}

/// Mean absolute difference per channel (0-255) of two same-sized images.
fn mean_diff(a: &RgbaImage, b: &RgbaImage) -> f64 {
    assert_eq!(a.dimensions(), b.dimensions());
    let sum: u64 = a
        .pixels()
        .zip(b.pixels())
        .map(|(p, q)| {
            (0..3)
                .map(|c| (p[c] as i64 - q[c] as i64).unsigned_abs())
                .sum::<u64>()
        })
        .sum();
    sum as f64 / (3 * a.width() * a.height()) as f64
}

#[test]
fn kit_pair_transfer_renders_the_result() {
    let mut h = network_harness(0);
    let app = h.state();
    let result = app.result().expect("a result after the transfer");
    let identity = app.network_identity().expect("identity loaded");
    assert_eq!(result.mesh.vertex_count(), identity.vertex_count());
    assert!(result.pmd.is_some(), "kit pairs have a ground truth");
    let layout = app.layout();

    let img = h.render().expect("render");
    let [pose, ident, res] = layout.viewports.map(|r| crop(&img, r));
    for (name, v) in [("pose", &pose), ("identity", &ident), ("result", &res)] {
        let c = covered(v);
        // A body fills roughly a fifth to a half of a viewport; the empty view is the grid only.
        assert!(
            c > 0.08,
            "{name} viewport looks empty ({:.1}% covered)",
            c * 100.0
        );
    }
    // The result is the identity's body in another pose, and heat-mapped: it must not look like
    // the identity viewport.
    let d = mean_diff(&ident, &res);
    assert!(
        d > 8.0,
        "result viewport too close to the identity's (mean diff {d:.1})"
    );

    // Timings in the status bar change from run to run; the backend line names the machine's CPU.
    h.mask(layout.status.expand(2.0));
    h.mask(layout.backend.expand(2.0));
    // Per-pixel YIQ threshold as kittest's default; a few hundred pixels (about 0.05% of the
    // window) may differ, for the CPU backend's threaded sums rounding differently.
    h.snapshot_options(
        "kit_pair_0",
        &SnapshotOptions::new().threshold(0.6).max_failed_pixels(400),
    );
}

#[test]
fn refine_toggle_switches_between_the_refined_and_the_raw_network_result() {
    let mut h = network_harness(0);
    let refined = h.state().result().expect("result").clone();
    let raw_figure = refined.edge_distortion.expect("edge distortion");
    let shown = refined
        .shown_edge_distortion
        .expect("shown edge distortion");
    // The warning figure is the network's; the refined mesh keeps the identity's edges.
    assert!(
        shown < 0.1 && shown < 0.4 * raw_figure,
        "shown {shown}, raw {raw_figure}"
    );

    h.get_by_label("refine").click();
    h.run_steps(2);
    settle(&mut h);
    let raw = h.state().result().expect("result").clone();
    assert!(!h.state().settings().refine);
    let raw_shown = raw.shown_edge_distortion.expect("shown edge distortion");
    assert!(
        (raw_shown - raw_figure).abs() < 1e-6,
        "unrefined, the mesh shown is the network's ({raw_shown} vs {raw_figure})"
    );
    let (p_refined, p_raw) = (refined.pmd.expect("kit pair"), raw.pmd.expect("kit pair"));
    assert!(
        p_refined < p_raw,
        "refinement lowers this pair's PMD ({p_raw} -> {p_refined})"
    );
    assert_ne!(refined.mesh.positions, raw.mesh.positions);
}

#[test]
fn colour_by_vertex_index_toggle_changes_the_image() {
    let mut h = network_harness(1);
    let before = h.render().expect("render");
    assert!(!h.state().settings().color_by_index);

    h.get_by_label("Colour by vertex index").click();
    h.run();
    assert!(
        h.state().settings().color_by_index,
        "the checkbox toggled the setting"
    );
    let after = h.render().expect("render");

    let layout = h.state().layout();
    for (slot, name) in [(0, "pose"), (1, "identity"), (2, "result")] {
        let r = layout.viewports[slot];
        let d = mean_diff(&crop(&before, r), &crop(&after, r));
        assert!(
            d > 3.0,
            "{name} viewport did not change colour (mean diff {d:.2})"
        );
    }
    h.mask(layout.status.expand(2.0));
    h.mask(layout.backend.expand(2.0));
    h.snapshot_options(
        "colour_by_index_1",
        &SnapshotOptions::new().threshold(0.6).max_failed_pixels(400),
    );
}

#[test]
fn shuffling_the_identity_order_keeps_the_result_shape() {
    // The network's property: shuffled, the identity no longer shares the pose's topology, so
    // `auto` would compare two routes.
    let mut h = network_harness(2);
    let plain = h.state().result().expect("result").mesh.positions.clone();
    let identity = h
        .state()
        .network_identity()
        .expect("identity")
        .positions
        .clone();

    h.get_by_label("Shuffle identity vertex order").click();
    // A few frames (not `run`: the spinner repaints while the transfer is out), then wait.
    h.run_steps(2);
    settle(&mut h);
    let app = h.state();
    let shuffled_identity = &app.network_identity().expect("identity").positions;
    let shuffled = &app.result().expect("result").mesh.positions;
    assert!(
        &identity != shuffled_identity,
        "the identity order did not change"
    );

    // Shuffled vertex j is original vertex perm[j]: the result must follow exactly that order.
    let perm = app
        .identity_permutation()
        .expect("a permutation while shuffled");
    let mut worst = 0f32;
    for (j, &i) in perm.iter().enumerate() {
        assert_eq!(shuffled_identity[j], identity[i as usize]);
        worst = worst.max((shuffled[j] - plain[i as usize]).length());
    }
    // The max-pool network is permutation-equivariant in the identity; only float summation
    // order differs.
    assert!(
        worst < 1e-3,
        "result moved by {worst} when the identity order was shuffled"
    );

    // Export undoes the shuffle: the file has the identity's own vertex order.
    let exported = app.export_mesh().expect("a result to export");
    let worst = exported
        .positions
        .iter()
        .zip(&plain)
        .map(|(a, b)| (*a - *b).length())
        .fold(0f32, f32::max);
    assert!(worst < 1e-3, "exported result is off by {worst}");
}

#[test]
fn animation_frames_transfer_in_the_background_and_scrub() {
    let mut h = harness(3);
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/samples/pose_animation.glb"
    );
    let mut seq = npt_viewer::animation::load_sequence(std::path::Path::new(path))
        .expect("the shipped animated sample loads");
    assert!(seq.frames.len() > 6, "{} frames", seq.frames.len());
    // Every third frame, six in all: enough motion to see, quick to transfer.
    seq.frames = seq.frames.into_iter().step_by(3).take(6).collect();
    h.state_mut().set_animation(seq);
    h.run_steps(2);
    settle(&mut h);

    let app = h.state();
    let a = app.animation().expect("animation loaded");
    assert_eq!(a.done(), a.len(), "the batch transferred every frame");
    assert!(
        !app.has_ground_truth(),
        "no ground truth for a file's animation"
    );
    let first = app.result().expect("result").mesh.positions.clone();
    let pose_rect = app.layout().viewports[0];
    let before = h.render().expect("render");

    // Scrub with the slider's keyboard-free path: the app's own frame setter.
    h.state_mut().set_frame(5);
    h.run();
    let app = h.state();
    let a = app.animation().expect("animation");
    assert_eq!(a.frame, 5);
    let shown = &app.result().expect("result").mesh.positions;
    assert_eq!(
        Some(shown),
        a.results[5].as_ref().map(|p| &p.positions),
        "frame 5 shows its batch result"
    );
    assert!(shown != &first, "a later frame gives another result");
    let after = h.render().expect("render");
    let d = mean_diff(&crop(&before, pose_rect), &crop(&after, pose_rect));
    assert!(d > 0.5, "the pose viewport did not move (mean diff {d:.2})");

    // Play advances frames (the harness steps 1/60 s; the animation runs at 30 fps).
    h.get_by_label("Play").click();
    let mut seen = std::collections::BTreeSet::new();
    for _ in 0..12 {
        h.run_steps(1);
        seen.extend(h.state().animation().map(|a| a.frame));
    }
    assert!(h.state().animation().is_some_and(|a| a.playing));
    assert!(seen.len() > 2, "playback showed frames {seen:?}");
}

/// A file dropped from the desktop, as egui-winit hands it over.
#[derive(Debug)]
struct Dropped(std::path::PathBuf);

impl egui::DroppedFile for Dropped {
    fn path(&self) -> &std::path::Path {
        &self.0
    }
    fn bytes(&self) -> Result<Vec<u8>, String> {
        std::fs::read(&self.0).map_err(|e| e.to_string())
    }
}

fn drop_file(h: &mut Harness<'static, ViewerApp>, slot: usize, path: std::path::PathBuf) {
    let at = h.state().layout().viewports[slot].center();
    h.hover_at(at);
    h.step();
    h.input_mut()
        .dropped_files
        .push(std::sync::Arc::new(Dropped(path)));
    h.run_steps(2);
    settle(h);
}

#[test]
fn dropped_files_load_by_viewport_and_bad_files_show_an_error() {
    let mut h = harness(4);

    let sample = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/samples/identity.obj"
    );
    drop_file(&mut h, 1, sample.into());
    let app = h.state();
    let expected = npt_mesh::load_mesh(std::path::Path::new(sample)).expect("sample loads");
    let identity = app.network_identity().expect("identity");
    assert_eq!(
        identity.positions, expected.positions,
        "the drop replaced the identity"
    );
    assert!(
        !app.has_ground_truth(),
        "a file identity has no ground truth"
    );
    let result = app.result().expect("the dropped identity was transferred");
    assert_eq!(result.mesh.vertex_count(), expected.vertex_count());

    // A broken file on the pose viewport: an error in the UI, the old pose stays, no panic.
    // A uniquely named file, deleted when `bad` drops at the end of the test (also on failure).
    let bad = tempfile::Builder::new()
        .prefix("npt-viewer-bad-")
        .suffix(".obj")
        .tempfile()
        .expect("temp file")
        .into_temp_path();
    std::fs::write(&bad, "v 0 0 0\nf 1 2 3\nthis is not a mesh\n").expect("temp file");
    drop_file(&mut h, 0, bad.to_path_buf());
    let app = h.state();
    let (level, text) = app.messages().last().expect("a message");
    assert_eq!(*level, npt_viewer::app::Level::Error, "{text}");
    assert!(text.contains("pose"), "{text}");
    assert!(
        app.result().is_some(),
        "the previous result stays on screen"
    );
}

#[test]
fn kit_pose_walk_button_makes_an_animation_and_transfers_every_frame() {
    let mut h = harness(5);
    h.get_by_label("Kit pose walk").click();
    h.run_steps(2);
    settle(&mut h);
    let app = h.state();
    let a = app.animation().expect("the button loaded an animation");
    assert_eq!(a.len(), 48, "4 poses x 12 steps");
    assert_eq!(a.done(), a.len());
    assert!(app.result().is_some());
}

#[test]
fn pose_noise_perturbs_the_pose_by_the_chosen_sigma_and_reruns_the_transfer() {
    let mut h = harness(6);
    let clean = h.state().network_pose().expect("pose").positions.clone();
    let before = h.state().result().expect("result").mesh.positions.clone();

    h.state_mut().set_noise_percent(2.0);
    h.run_steps(2);
    settle(&mut h);
    let app = h.state();
    let noisy = &app.network_pose().expect("pose").positions;
    let (lo, hi) = npt_mesh::bounds::bounds(&clean);
    let sigma = (hi - lo).length() * 0.02;
    let rms = (noisy
        .iter()
        .zip(&clean)
        .map(|(a, b)| (*a - *b).length_squared())
        .sum::<f32>()
        / (3 * clean.len()) as f32)
        .sqrt();
    assert!(
        (rms / sigma - 1.0).abs() < 0.05,
        "rms {rms} for sigma {sigma}"
    );
    let after = &app.result().expect("result").mesh.positions;
    let moved = after
        .iter()
        .zip(&before)
        .map(|(a, b)| (*a - *b).length())
        .fold(0f32, f32::max);
    assert!(moved > 1e-4, "the noisy pose was not transferred");
    assert!(
        app.result().expect("result").pmd.is_some(),
        "ground truth stays known"
    );
}

#[test]
fn auto_facing_is_found_once_and_a_forced_wrong_one_reads_as_implausible() {
    use npt_geom::facing::{Facing, FacingChoice};
    use npt_viewer::app::{Level, IDENTITY};
    // The network's facing search (by vertex order the pose is lined up with the identity
    // whichever way the identity is said to face).
    let mut h = network_harness(2);
    let app = h.state();
    // Kit bodies face +z (the glTF front): `auto` finds that for both.
    assert_eq!(app.placed(), Some((Facing::PlusZ, Facing::PlusZ)));
    assert!(app
        .messages()
        .iter()
        .any(|(_, m)| m == "facing: identity +z (auto) · pose +z (auto)"));
    let good = app
        .result()
        .and_then(|r| r.edge_distortion)
        .expect("figure");

    // Forcing the identity to face away turns it round before the network: visibly worse, and
    // the viewer says so in words.
    h.state_mut()
        .set_facing(IDENTITY, FacingChoice::Fixed(Facing::MinusZ));
    h.run_steps(2);
    settle(&mut h);
    let app = h.state();
    assert_eq!(app.placed().map(|p| p.0), Some(Facing::MinusZ));
    let bad = app
        .result()
        .and_then(|r| r.edge_distortion)
        .expect("figure");
    assert!(bad > 1.3 * good, "forced -z {bad} vs auto {good}");
    // Measured with the tiny model: 0.31 auto, 0.91 forced (warning above 0.45).
    assert!(bad > npt_runtime::DISTORTION_WARNING, "{bad}");
    assert!(app
        .messages()
        .iter()
        .any(|(l, m)| *l == Level::Error && m.contains("looks implausible")));
}

#[test]
fn kit_pairs_take_the_vertex_order_route_by_default_and_the_control_switches_it() {
    use npt_viewer::app::Level;
    use npt_viewer::inputs::{KitBody, Slot};
    let mut h = harness(0);
    let app = h.state();
    let result = app.result().expect("result");
    assert_eq!(result.route, Some(Route::VertexOrder));
    let _ = h.get_by_label("route: vertex order");
    assert_eq!(app.pipelines_built(), 1);
    let layout = app.layout();
    h.mask(layout.status.expand(2.0));
    h.mask(layout.backend.expand(2.0));
    h.snapshot_options(
        "kit_pair_0_vertex_order",
        &SnapshotOptions::new().threshold(0.6).max_failed_pixels(400),
    );

    // Another kit pose onto the same identity (as when dragging through poses): nothing is
    // built again.
    let pose = KitBody {
        identity: 5,
        pose: Some(npt_body::PoseRef::new(npt_body::PoseSet::Unseen, 3)),
    };
    h.state_mut().set_kit_body(Slot::Pose, pose);
    h.run_steps(2);
    settle(&mut h);
    let app = h.state();
    let by_order = app.result().expect("result").clone();
    assert_eq!(by_order.route, Some(Route::VertexOrder));
    assert_eq!(app.pipelines_built(), 1, "a new pose rebuilt the pipeline");

    // `none` in the panel: the network, on a new pipeline; by vertex order the result is closer
    // to the ground truth (about 2x on the kit benchmark).
    h.get_by_role_and_label(egui::accesskit::Role::ComboBox, "correspondence")
        .click();
    h.run();
    h.get_by_label("none").click();
    h.run_steps(2);
    settle(&mut h);
    let app = h.state();
    let network = app.result().expect("result").clone();
    assert_eq!(network.route, Some(Route::Network));
    assert_eq!(app.pipelines_built(), 2);
    let _ = h.get_by_label("route: network");
    let (p_order, p_network) = (by_order.pmd.expect("kit"), network.pmd.expect("kit"));
    assert!(
        p_order < p_network,
        "vertex order {p_order}, network {p_network}"
    );

    // `index` with an identity of another topology: an error in the status line, no result.
    h.state_mut().set_correspondence(Correspondence::Index);
    let remeshed = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/samples/identity_remeshed.obj"
    );
    let input = npt_viewer::inputs::load_input(std::path::Path::new(remeshed)).expect("sample");
    let n = input.mesh.vertex_count();
    h.state_mut().set_input(Slot::Identity, input);
    h.run_steps(2);
    settle(&mut h);
    let app = h.state();
    let (level, text) = app.messages().last().expect("a message");
    assert_eq!(*level, Level::Error, "{text}");
    assert!(
        text.contains("index") && text.contains(&format!("identity has {n} vertices")),
        "{text}"
    );
}

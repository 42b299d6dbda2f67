//! The control panel: inputs, kit samples, animation, transfer, the model-insight experiments,
//! view options and export.

use crate::app::{BackendStatus, UpChoice, ViewerApp};
use crate::inputs::{KitBody, Slot};
use crate::samples::Samples;
use npt_body::{PoseRef, PoseSet};
use npt_core::correspondence::Correspondence;
use npt_geom::facing::{Facing, FacingChoice};
use npt_runtime::Route;
use std::path::PathBuf;

pub fn show(app: &mut ViewerApp, ui: &mut egui::Ui) {
    egui::ScrollArea::vertical().show(ui, |ui| {
        ui.add_space(2.0);
        section(ui, "Inputs", |ui| inputs(app, ui));
        section(ui, "Body kit samples", |ui| kit_samples(app, ui));
        section(ui, "Understanding the model", |ui| insight(app, ui));
        section(ui, "Transfer", |ui| transfer(app, ui));
        section(ui, "Animation", |ui| animation(app, ui));
        section(ui, "View", |ui| view(app, ui));
        section(ui, "Export", |ui| export(app, ui));
    });
}

fn section(ui: &mut egui::Ui, title: &str, body: impl FnOnce(&mut egui::Ui)) {
    egui::CollapsingHeader::new(title)
        .default_open(true)
        .show(ui, body);
}

fn inputs(app: &mut ViewerApp, ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        if ui.button("Open pose…").clicked() {
            app.loader.pick_mesh(Slot::Pose);
        }
        if ui.button("Open identity…").clicked() {
            app.loader.pick_mesh(Slot::Identity);
        }
    });
    ui.weak("OBJ / glTF / GLB, or drop files on a view.");
    // A typed path works where no file dialog can open (no desktop portal, no zenity).
    ui.horizontal(|ui| {
        let mut path = app.path_input().to_string();
        let r = ui.add(
            egui::TextEdit::singleline(&mut path)
                .hint_text("path/to/mesh.obj")
                .desired_width(ui.available_width() - 4.0),
        );
        if r.changed() {
            app.set_path_input(path);
        }
    });
    ui.horizontal(|ui| {
        let path = app.path_input().trim().to_string();
        let ok = !path.is_empty();
        if ui
            .add_enabled(ok, egui::Button::new("Load as pose"))
            .clicked()
        {
            app.loader.load_mesh(Slot::Pose, PathBuf::from(&path));
        }
        if ui
            .add_enabled(ok, egui::Button::new("Load as identity"))
            .clicked()
        {
            app.loader.load_mesh(Slot::Identity, PathBuf::from(&path));
        }
    });
}

fn kit_samples(app: &mut ViewerApp, ui: &mut egui::Ui) {
    let samples = match &app.samples {
        Ok(s) => s.clone(),
        Err(e) => {
            ui.colored_label(ui.visuals().error_fg_color, e);
            return;
        }
    };
    ui.horizontal(|ui| {
        if ui.button("Random pair").clicked() {
            app.random_pair();
        }
        let n = samples.kit.benchmark().len();
        let mut i = app.benchmark_index;
        ui.label("benchmark pair");
        let r = ui
            .add(egui::DragValue::new(&mut i).range(0..=n.saturating_sub(1)))
            .accessible_name("benchmark pair");
        if r.changed() {
            app.benchmark_pair(i);
        }
    });
    // Each list shows the kit body on screen (or a default when that input is a file) and
    // replaces only its own input.
    let shown = |input: Option<&crate::inputs::Input>, default: KitBody| {
        input.and_then(|i| i.kit).unwrap_or(default)
    };
    let identity = shown(
        app.identity.as_ref(),
        KitBody {
            identity: 0,
            pose: None,
        },
    );
    let pose = shown(
        app.pose.as_ref().filter(|_| app.animation().is_none()),
        KitBody {
            identity: 1,
            pose: Some(PoseRef::new(PoseSet::Unseen, 0)),
        },
    );
    let from_kit = |input: Option<&crate::inputs::Input>| input.is_some_and(|i| i.kit.is_some());
    let identity_kit = from_kit(app.identity.as_ref());
    let pose_kit = from_kit(app.pose.as_ref()) && app.animation().is_none();
    for (slot, title, mut body, allow_rest, on_screen) in [
        (Slot::Identity, "Identity", identity, true, identity_kit),
        (Slot::Pose, "Pose", pose, false, pose_kit),
    ] {
        let before = body;
        if on_screen {
            ui.label(title);
        } else {
            // The lists show a default, not what is on screen: say so.
            ui.label(format!("{title} (pick to replace what is shown)"));
        }
        let id = slot.name();
        body_combo(ui, &samples, &format!("{id} body"), &mut body.identity);
        pose_picker(
            ui,
            &samples,
            &format!("{id} pose"),
            &mut body.pose,
            allow_rest,
        );
        if body != before {
            app.set_kit_body(slot, body);
        }
    }
}

fn body_combo(ui: &mut egui::Ui, samples: &Samples, id: &str, value: &mut usize) {
    egui::ComboBox::from_id_salt(id)
        .selected_text(samples.body_label(*value))
        .width(ui.available_width() - 8.0)
        .show_ui(ui, |ui| {
            for i in 0..samples.kit.identity_count() {
                ui.selectable_value(value, i, samples.body_label(i));
            }
        })
        .response
        .accessible_name(id);
}

fn pose_picker(
    ui: &mut egui::Ui,
    samples: &Samples,
    id: &str,
    value: &mut Option<PoseRef>,
    allow_rest: bool,
) {
    ui.horizontal(|ui| {
        let label = value.map_or("rest shape", |p| p.set.as_str());
        egui::ComboBox::from_id_salt(id)
            .selected_text(label)
            .show_ui(ui, |ui| {
                if allow_rest {
                    ui.selectable_value(value, None, "rest shape");
                }
                for (set, _) in samples.pose_sets() {
                    let index = value.filter(|p| p.set == set).map_or(0, |p| p.index);
                    ui.selectable_value(value, Some(PoseRef::new(set, index)), set.as_str());
                }
            })
            .response
            .accessible_name(format!("{id} set"));
        if let Some(p) = value.as_mut() {
            let n = samples.kit.pose_set_len(p.set);
            ui.add(egui::DragValue::new(&mut p.index).range(0..=n.saturating_sub(1)))
                .accessible_name(format!("{id} number"));
        }
    });
}

fn animation(app: &mut ViewerApp, ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        if ui.button("Open animated glTF…").clicked() {
            app.loader.pick_sequence();
        }
        let kit_ok = app.samples.is_ok();
        if ui
            .add_enabled(kit_ok, egui::Button::new("Kit pose walk"))
            .on_hover_text("The pose body moving through four kit poses")
            .clicked()
        {
            app.kit_animation();
        }
    });
    if let Some(a) = app.animation() {
        ui.label(format!(
            "{} · {} frames · {} fps",
            a.sequence.name,
            a.len(),
            a.sequence.fps
        ));
        ui.weak("Play, pause and scrub under the viewports.");
        if ui.button("Close animation").clicked() {
            app.close_animation();
        }
    } else {
        ui.weak("No animation: open a skinned glTF with an animation, or try the kit pose walk.");
    }
}

fn transfer(app: &mut ViewerApp, ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        let can = app.network_identity().is_some() && app.derived.pose.is_some();
        if ui
            .add_enabled(can, egui::Button::new("Transfer now"))
            .clicked()
        {
            app.transfer_now();
        }
        let mut auto = app.settings().auto_transfer;
        if ui.checkbox(&mut auto, "automatically").changed() {
            app.set_auto_transfer(auto);
        }
        let mut refine = app.settings().refine;
        if ui
            .checkbox(&mut refine, "refine")
            .on_hover_text(
                "Give the network's result the identity's surface back (as rigid as possible onto \
                 the identity's edges): the network alone leaves it ragged edge by edge. The \
                 vertex-order and learned routes keep the identity's surface by construction",
            )
            .changed()
        {
            app.set_refine(refine);
        }
        if app.pending.is_some() {
            ui.spinner();
        }
    });
    correspondence(app, ui);
    let r = ui.vertical(|ui| match app.backend() {
        BackendStatus::Starting => {
            ui.weak("starting the network…");
        }
        BackendStatus::Ready {
            backend,
            weights,
            note,
        } => {
            ui.label(format!("runs on {backend}"));
            ui.weak(format!("model {weights}"));
            if let Some(n) = note {
                ui.weak(n);
            }
        }
        BackendStatus::Unavailable(e) => {
            ui.colored_label(ui.visuals().error_fg_color, e);
        }
    });
    // The label is as wide as the backend's name, which names the machine's CPU features: the
    // rect the tests mask spans the panel, so snapshots do not depend on the machine.
    let mut rect = r.response.rect;
    rect.max.x = rect.max.x.max(ui.max_rect().max.x);
    app.set_backend_rect(rect);
    // Time per transfer and vertex counts are in the status bar.
}

/// The correspondence control (`npt transfer --correspondence`): it picks each transfer's route.
fn correspondence(app: &mut ViewerApp, ui: &mut egui::Ui) {
    const CHOICES: [(Correspondence, &str); 6] = [
        (
            Correspondence::Auto,
            "the body model's fit for bodies of the kit's template, vertex order for other \
             meshes that share a topology (same vertex count and triangles), else the network",
        ),
        (
            Correspondence::Index,
            "vertex order; an error if the meshes do not share a topology",
        ),
        (
            Correspondence::Learned,
            "the correspondence network matches the meshes whatever their topologies (not yet \
             more accurate than the network)",
        ),
        (
            Correspondence::Best,
            "vertex order when the meshes share a topology, else whichever of the network's and \
             the correspondence network's results lies closest to the pose mesh's surface",
        ),
        (
            Correspondence::Fit,
            "the body model fitted to both meshes, the identity re-skinned into the pose's fitted \
             rotations (bodies of the kit's template; auto takes it for them)",
        ),
        (
            Correspondence::None,
            "the network (with refinement) whatever the meshes",
        ),
    ];
    let current = app.settings().correspondence;
    let mut value = current;
    let hover = std::iter::once(
        "Where the identity's vertices are on the pose mesh; with one, the identity's own surface \
         is turned patch by patch to follow the pose (rotation transfer), its shape kept exactly."
            .to_string(),
    )
    .chain(CHOICES.iter().map(|(c, text)| format!("{c}: {text}")))
    .collect::<Vec<_>>()
    .join("\n");
    // A combo box: a row of four buttons would widen the panel.
    ui.horizontal(|ui| {
        ui.label("correspondence");
        egui::ComboBox::from_id_salt("correspondence")
            .selected_text(current.as_str())
            .show_ui(ui, |ui| {
                for (c, text) in CHOICES {
                    ui.selectable_value(&mut value, c, c.as_str())
                        .on_hover_text(text);
                }
            })
            .response
            .on_hover_text(hover)
            .accessible_name("correspondence");
    });
    if value != current {
        app.set_correspondence(value);
    }
}

fn insight(app: &mut ViewerApp, ui: &mut egui::Ui) {
    // The checkboxes edit copies: the settings change only through the app's setters.
    let mut s = app.settings().clone();
    if ui
        .checkbox(&mut s.color_by_index, "Colour by vertex index")
        .on_hover_text(
            "Rainbow by vertex number (paper Fig. 8): the result takes the identity's vertex order",
        )
        .changed()
    {
        app.set_color_by_index(s.color_by_index);
    }
    if ui
        .checkbox(&mut s.shuffle_identity, "Shuffle identity vertex order")
        .on_hover_text("A random permutation of the identity's vertices (faces remapped): the result's shape should not change")
        .changed()
    {
        app.set_shuffle_identity(s.shuffle_identity);
    }
    if ui
        .checkbox(&mut s.shuffle_pose, "Shuffle pose vertex order")
        .on_hover_text("The pose mesh needs no correspondence either")
        .changed()
    {
        app.set_shuffle_pose(s.shuffle_pose);
    }
    ui.label("Pose noise (σ, % of bbox diagonal)");
    let mut noise = s.noise_percent;
    if ui
        .add(egui::Slider::new(&mut noise, 0.0..=3.0).step_by(0.05))
        .on_hover_text("Gaussian noise on the pose vertices (paper Fig. 12)")
        .changed()
    {
        app.set_noise_percent(noise);
    }
    let has_gt = app.has_ground_truth();
    if ui
        .add_enabled(
            has_gt,
            egui::Checkbox::new(&mut s.heat_map, "Error heat map"),
        )
        .on_hover_text("Distance of each result vertex from the ground truth (kit pairs only)")
        .on_disabled_hover_text("Needs a kit pair: then the identity's body in the pose is known")
        .changed()
    {
        app.set_heat_map(s.heat_map);
    }
    if let Some(r) = app.result() {
        if let (Some(pmd), Some(mean)) = (r.pmd, r.mean_distance) {
            ui.label(format!(
                "PMD {:.2} ×1e-4 · mean vertex error {:.1} mm",
                pmd * 1e4,
                mean * 1e3
            ));
        }
        if let Some(d) = r.edge_distortion {
            // Only the network route refines (and its figure is the raw result's).
            let refined = app.settings().refine && r.route.is_none_or(|x| x == Route::Network);
            let shown = match r.shown_edge_distortion {
                Some(s) if refined => format!(", refined {s:.3}"),
                _ => String::new(),
            };
            let text = format!("edge distortion {d:.3}{shown} (against the identity)");
            if d > npt_runtime::DISTORTION_WARNING {
                ui.colored_label(ui.visuals().error_fg_color, text)
                    .on_hover_text("Implausible: see the message below (facing, up axis?)");
            } else {
                ui.label(text);
            }
        }
    }
    if !has_gt {
        ui.weak("Ground truth is known for kit pairs only.");
    }
}

fn view(app: &mut ViewerApp, ui: &mut egui::Ui) {
    // Widgets edit copies; the app's setters apply them (with the refreshes they need).
    let mut s = app.settings().clone();
    ui.horizontal(|ui| {
        if ui.checkbox(&mut s.wireframe, "Wireframe").changed() {
            app.set_wireframe(s.wireframe);
        }
        if ui.checkbox(&mut s.grid, "Ground grid").changed() {
            app.set_grid(s.grid);
        }
    });
    ui.horizontal(|ui| {
        if ui.checkbox(&mut s.linked, "Link cameras").changed() {
            app.set_linked(s.linked);
        }
        if ui.button("Reset view").clicked() {
            app.reset_view();
        }
    });
    // Up axes matter to the network too (it was trained Z up): a changed axis re-runs the transfer.
    for (label, id, slot) in [
        ("Pose up", "pose up", crate::app::POSE),
        ("Identity up", "identity up", crate::app::IDENTITY),
    ] {
        ui.horizontal(|ui| {
            ui.label(label);
            let current = if slot == crate::app::POSE {
                s.pose_up
            } else {
                s.identity_up
            };
            let mut value = current;
            ui.push_id(id, |ui| {
                for (v, name) in [
                    (UpChoice::Auto, "by file"),
                    (UpChoice::Y, "Y"),
                    (UpChoice::Z, "Z"),
                ] {
                    ui.selectable_value(&mut value, v, name);
                }
            });
            if value != current {
                app.set_up(slot, value);
            }
        });
    }
    // Facings too: `auto` runs the network on the candidate turns once per input pair and keeps
    // the most plausible result (as `npt transfer --facing auto`); the turn it found is shown.
    for (label, id, slot) in [
        ("Pose facing", "pose facing", crate::app::POSE),
        ("Identity facing", "identity facing", crate::app::IDENTITY),
    ] {
        ui.horizontal(|ui| {
            ui.label(label);
            let (current, found) = if slot == crate::app::POSE {
                (s.pose_facing, app.placed().map(|p| p.1))
            } else {
                (s.identity_facing, app.placed().map(|p| p.0))
            };
            let mut value = current;
            ui.push_id(id, |ui| {
                let auto = match (current, found) {
                    (FacingChoice::Auto, Some(f)) => format!("auto: {f}"),
                    _ => "auto".to_string(),
                };
                ui.selectable_value(&mut value, FacingChoice::Auto, auto)
                    .on_hover_text(
                        "Found by trying each turn, or on the vertex-order route by lining the \
                         meshes up (glTF: +z is the front)",
                    );
                for f in Facing::ALL {
                    ui.selectable_value(&mut value, FacingChoice::Fixed(f), f.to_string());
                }
            });
            if value != current {
                app.set_facing(slot, value);
            }
        });
    }
    ui.weak("Drag: orbit · right/middle or shift-drag: pan · scroll: zoom · double-click: reset");
}

fn export(app: &mut ViewerApp, ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        let can = app.result().is_some();
        if ui
            .add_enabled(can, egui::Button::new("Export result…"))
            .on_hover_text("OBJ, glTF or GLB, by the file name's extension")
            .clicked()
        {
            if let Some(m) = app.export_mesh() {
                let up = app.up_of(crate::app::IDENTITY);
                app.loader.export(m, up, "result.obj".into());
            }
        }
        if ui.button("Screenshot").clicked() {
            let path = app.screenshots.next_path();
            let ctx = ui.ctx().clone();
            app.screenshots.request(&ctx, path);
        }
    });
    if let Some(p) = app.screenshots.saved.last() {
        ui.weak(format!("last screenshot: {}", p.display()));
    }
}

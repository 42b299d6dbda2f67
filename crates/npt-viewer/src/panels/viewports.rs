//! The three 3D viewports: header, mouse camera control, the paint callback, and overlays.

use crate::app::{ViewerApp, IDENTITY, POSE, RESULT, VIEW_NAMES};
use crate::camera::{OrbitCamera, UpAxis, UpAxisExt};
use crate::insight::srgb_to_linear;
use crate::render::{CameraUniform, ViewportCallback};
use egui::{Color32, Pos2, Rect, Sense, Vec2};

/// Base colours (sRGB) when no per-vertex colouring is on: pose blue, identity sand, result green.
const BASE: [[f32; 3]; 3] = [[0.45, 0.56, 0.74], [0.84, 0.66, 0.52], [0.48, 0.76, 0.58]];
/// Clear colour of the 3D views (linear).
const BACKGROUND: [f64; 3] = [0.011, 0.013, 0.018];

pub fn show(app: &mut ViewerApp, ui: &mut egui::Ui) {
    let avail = ui.available_size();
    let gap = ui.spacing().item_spacing.x;
    let width = ((avail.x - 2.0 * gap) / 3.0).max(50.0);
    let header =
        2.0 * ui.text_style_height(&egui::TextStyle::Body) + 2.0 * ui.spacing().item_spacing.y;
    // An animation gets a timeline under the viewports.
    let timeline = if app.animation().is_some() {
        ui.spacing().interact_size.y + 2.0 * ui.spacing().item_spacing.y
    } else {
        0.0
    };
    let height = (avail.y - header - timeline).max(50.0);
    app.set_viewport_aspect(width / height);

    ui.horizontal_top(|ui| {
        for slot in 0..3 {
            ui.allocate_ui(Vec2::new(width, height + header), |ui| {
                ui.vertical(|ui| {
                    ui.set_width(width);
                    viewport(app, ui, slot, Vec2::new(width, height));
                });
            });
        }
    });
    if app.animation().is_some() {
        crate::panels::timeline::show(app, ui);
    }
}

fn header_text(app: &ViewerApp, slot: usize) -> String {
    match slot {
        POSE => app
            .pose
            .as_ref()
            .map_or("drop or open a pose mesh".into(), |p| p.label.clone()),
        IDENTITY => app
            .identity
            .as_ref()
            .map_or("drop or open an identity mesh".into(), |p| p.label.clone()),
        _ => {
            if app.pending.is_some() {
                "transferring…".into()
            } else if app.result().is_some() {
                "the identity's body in the pose".into()
            } else {
                "appears when both inputs are loaded".into()
            }
        }
    }
}

fn viewport(app: &mut ViewerApp, ui: &mut egui::Ui, slot: usize, size: Vec2) {
    ui.strong(VIEW_NAMES[slot]);
    ui.add(egui::Label::new(egui::RichText::new(header_text(app, slot)).weak()).truncate());
    let (rect, response) = ui.allocate_exact_size(size, Sense::click_and_drag());
    app.set_viewport_rect(slot, rect);

    control_camera(app, ui, slot, &response, rect);

    let draw = app.draw_mesh(slot);
    let cam = app.camera(slot);
    let colored = app.settings().color_by_index || (slot == RESULT && app.showing_heat_map());
    let center = draw.as_ref().map_or(glam::Vec3::ZERO, |d| d.center);
    let callback = ViewportCallback {
        slot,
        camera: uniform(
            &cam,
            center,
            app.up_of(slot),
            rect.aspect_ratio(),
            BASE[slot],
            colored,
        ),
        mesh: draw.clone(),
        wireframe: app.settings().wireframe,
        grid: app.settings().grid,
        background: BACKGROUND,
        size_points: [rect.width(), rect.height()],
    };
    let painter = ui.painter_at(rect);
    painter.add(egui_wgpu::Callback::new_paint_callback(rect, callback));

    if draw.is_none() {
        let hint = match slot {
            POSE => "Drop a pose mesh here\n(OBJ, glTF) or pick a kit sample",
            IDENTITY => "Drop an identity mesh here\n(OBJ, glTF) or pick a kit sample",
            _ => "",
        };
        painter.text(
            rect.center(),
            egui::Align2::CENTER_CENTER,
            hint,
            egui::FontId::proportional(15.0),
            Color32::from_gray(150),
        );
    }
    drop_highlight(ui, &painter, rect, slot);
    if slot == RESULT && app.showing_heat_map() {
        heat_legend(app, &painter, rect);
    }
}

fn control_camera(
    app: &mut ViewerApp,
    ui: &egui::Ui,
    slot: usize,
    response: &egui::Response,
    rect: Rect,
) {
    let mut cam = app.camera(slot);
    let before = cam;
    let shift = ui.input(|i| i.modifiers.shift);
    let d = response.drag_delta();
    if response.dragged_by(egui::PointerButton::Primary) && !shift {
        cam.orbit(d.x, d.y);
    }
    if response.dragged_by(egui::PointerButton::Secondary)
        || response.dragged_by(egui::PointerButton::Middle)
        || (response.dragged_by(egui::PointerButton::Primary) && shift)
    {
        cam.pan_by(d.x, d.y, rect.height());
    }
    if response.hovered() {
        let (scroll, zoom) = ui.input(|i| (i.smooth_scroll_delta().y, i.zoom_delta()));
        if scroll != 0.0 {
            cam.zoom(scroll);
        }
        if zoom != 1.0 {
            cam.zoom_factor(1.0 / zoom);
        }
    }
    if response.double_clicked() {
        app.reset_view();
        return;
    }
    if cam != before {
        app.set_camera(slot, cam);
    }
}

fn uniform(
    cam: &OrbitCamera,
    center: glam::Vec3,
    up: UpAxis,
    aspect: f32,
    base: [f32; 3],
    vertex_colors: bool,
) -> CameraUniform {
    let (view, proj, eye) = cam.matrices(center, up, aspect);
    let dir = cam.eye_direction(up);
    let (right, _) = cam.screen_axes(up);
    let up = up.vector();
    // Key light above and to the left of the eye, so faces facing the viewer are lit and the
    // body's relief shows.
    let light = (dir - right * 0.6 + up * 0.9).normalize_or_zero();
    let [r, g, b] = base.map(srgb_to_linear);
    CameraUniform {
        view_proj: (proj * view).to_cols_array_2d(),
        eye: eye.extend(1.0).to_array(),
        light: light
            .extend(if vertex_colors { 1.0 } else { 0.0 })
            .to_array(),
        base: [r, g, b, 1.0],
        params: [0.0015, 0.0, 0.0, 0.0],
    }
}

fn drop_highlight(ui: &egui::Ui, painter: &egui::Painter, rect: Rect, slot: usize) {
    let (hovering, pos) = ui.input(|i| (!i.raw.hovered_files.is_empty(), i.pointer.latest_pos()));
    if !hovering || slot == RESULT {
        return;
    }
    let here = pos.is_none_or(|p| rect.contains(p));
    if here {
        let c = ui.visuals().selection.stroke.color;
        painter.rect_stroke(
            rect.shrink(2.0),
            4.0,
            egui::Stroke::new(3.0, c),
            egui::StrokeKind::Inside,
        );
        painter.text(
            rect.center_top() + Vec2::new(0.0, 24.0),
            egui::Align2::CENTER_CENTER,
            format!("drop to load as the {}", VIEW_NAMES[slot].to_lowercase()),
            egui::FontId::proportional(16.0),
            c,
        );
    }
}

/// Colour bar of the heat map with its scale, and PMD, in the result viewport's bottom edge.
fn heat_legend(app: &ViewerApp, painter: &egui::Painter, rect: Rect) {
    let Some(r) = app.result() else {
        return;
    };
    let bar = Rect::from_min_size(
        Pos2::new(rect.left() + 12.0, rect.bottom() - 30.0),
        Vec2::new((rect.width() - 24.0).min(220.0), 10.0),
    );
    // A dark backdrop keeps the text readable over the mesh.
    painter.rect_filled(
        Rect::from_min_max(
            Pos2::new(bar.left() - 6.0, bar.top() - 20.0),
            Pos2::new(bar.right() + 6.0, bar.bottom() + 18.0),
        ),
        4.0,
        Color32::from_black_alpha(160),
    );
    let steps = 32;
    for k in 0..steps {
        let t = k as f32 / (steps - 1) as f32;
        let c = crate::insight::heat(t).map(linear_to_srgb_u8);
        let x0 = bar.left() + bar.width() * k as f32 / steps as f32;
        let x1 = bar.left() + bar.width() * (k + 1) as f32 / steps as f32;
        painter.rect_filled(
            Rect::from_min_max(Pos2::new(x0, bar.top()), Pos2::new(x1 + 0.5, bar.bottom())),
            0.0,
            Color32::from_rgb(c[0], c[1], c[2]),
        );
    }
    let text = Color32::from_gray(210);
    let font = egui::FontId::proportional(12.0);
    painter.text(
        bar.left_bottom() + Vec2::new(0.0, 2.0),
        egui::Align2::LEFT_TOP,
        "0",
        font.clone(),
        text,
    );
    painter.text(
        bar.right_bottom() + Vec2::new(0.0, 2.0),
        egui::Align2::RIGHT_TOP,
        format!("{:.0} mm", r.error_scale * 1e3),
        font.clone(),
        text,
    );
    if let (Some(pmd), Some(mean)) = (r.pmd, r.mean_distance) {
        painter.text(
            bar.left_top() - Vec2::new(0.0, 4.0),
            egui::Align2::LEFT_BOTTOM,
            format!("PMD {:.1} ×1e-4 · mean {:.1} mm", pmd * 1e4, mean * 1e3),
            font,
            text,
        );
    }
}

fn linear_to_srgb_u8(c: f32) -> u8 {
    let s = if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    };
    (s.clamp(0.0, 1.0) * 255.0).round() as u8
}

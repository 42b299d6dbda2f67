//! The status bar: what runs the network, how long the last transfer took, vertex counts, and the
//! newest message.

use crate::app::{BackendStatus, Level, ViewerApp};

pub fn show(app: &ViewerApp, ui: &mut egui::Ui) -> egui::Rect {
    ui.horizontal_wrapped(|ui| {
        match app.backend() {
            BackendStatus::Starting => {
                ui.label("network: starting…");
            }
            BackendStatus::Ready { backend, .. } => {
                ui.label(format!("backend: {backend}"));
            }
            BackendStatus::Unavailable(e) => {
                ui.colored_label(ui.visuals().error_fg_color, format!("no backend: {e}"));
            }
        }
        ui.separator();
        if let Some(r) = app.result() {
            ui.label(format!("transfer {:.0} ms", r.elapsed.as_secs_f64() * 1e3));
            ui.separator();
        }
        let count = |m: Option<&npt_core::Mesh>| {
            m.map_or("-".to_string(), |m| m.vertex_count().to_string())
        };
        ui.label(format!(
            "vertices: pose {} · identity {} · result {}",
            count(app.derived.pose.as_ref()),
            count(app.derived.identity.as_ref()),
            count(app.result().map(|r| &r.mesh)),
        ));
        if let Some((level, text)) = app.messages().last() {
            ui.separator();
            match level {
                Level::Error => ui.colored_label(ui.visuals().error_fg_color, text),
                Level::Info => ui.weak(text),
            };
        }
    })
    .response
    .rect
}

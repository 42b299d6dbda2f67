//! The status bar: what runs the network, how long the last transfer took and the route it took,
//! vertex counts, and the newest message.

use crate::app::{BackendStatus, Level, ViewerApp};

pub fn show(app: &ViewerApp, ui: &mut egui::Ui) {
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
        let count = |m: Option<&npt_mesh::Mesh>| {
            m.map_or("-".to_string(), |m| m.vertex_count().to_string())
        };
        ui.label(format!(
            "vertices: pose {} · identity {} · result {}",
            count(app.derived.pose.as_ref()),
            count(app.derived.identity.as_ref()),
            count(app.result().map(|r| &r.mesh)),
        ));
    });
    // The route and the newest message on a line of their own: a long error wraps there, and
    // the line above keeps room for long backend names.
    let route = app.result().and_then(|r| r.route);
    let message = app.messages().last();
    if route.is_none() && message.is_none() {
        return;
    }
    ui.horizontal_wrapped(|ui| {
        if let Some(route) = route {
            ui.label(format!("route: {}", route.short()))
                .on_hover_text(route.describe());
            if message.is_some() {
                ui.separator();
            }
        }
        match message {
            Some((Level::Error, text)) => {
                ui.colored_label(ui.visuals().error_fg_color, text);
            }
            Some((Level::Info, text)) => {
                ui.weak(text);
            }
            None => {}
        }
    });
}

//! The animation timeline under the viewports: play/pause, the frame scrubber, and how many
//! frames the background batch has transferred.

use crate::app::ViewerApp;

pub fn show(app: &mut ViewerApp, ui: &mut egui::Ui) {
    let mut frame_to = None;
    ui.horizontal(|ui| {
        let Some(a) = app.animation() else {
            return;
        };
        // Copies, so the setters below can borrow the app.
        let (playing, frame, done, n) = (a.playing, a.frame, a.done(), a.len());
        let label = if playing { "Pause" } else { "Play" };
        if ui.button(label).clicked() {
            app.set_playing(!playing);
        }
        let last = n.saturating_sub(1);
        let mut f = frame;
        let bar = 180.0;
        ui.spacing_mut().slider_width = (ui.available_width() - bar - 90.0).max(80.0);
        if ui
            .add(egui::Slider::new(&mut f, 0..=last).text("frame"))
            .changed()
        {
            app.set_playing(false);
            frame_to = Some(f);
        }
        ui.add(
            egui::ProgressBar::new(done as f32 / n.max(1) as f32)
                .desired_width(bar)
                .text(format!("transferred {done} / {n}")),
        );
    });
    if let Some(f) = frame_to {
        app.set_frame(f);
    }
}

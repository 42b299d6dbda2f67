//! The animation timeline under the viewports: play/pause, the frame scrubber, and how many
//! frames the background batch has transferred.

use crate::app::ViewerApp;

pub fn show(app: &mut ViewerApp, ui: &mut egui::Ui) {
    let mut frame_to = None;
    ui.horizontal(|ui| {
        let Some(a) = app.animation.as_mut() else {
            return;
        };
        let label = if a.playing { "Pause" } else { "Play" };
        if ui.button(label).clicked() {
            a.playing = !a.playing;
        }
        let (done, n) = (a.done(), a.len());
        let last = n.saturating_sub(1);
        let mut f = a.frame;
        let bar = 180.0;
        ui.spacing_mut().slider_width = (ui.available_width() - bar - 90.0).max(80.0);
        if ui
            .add(egui::Slider::new(&mut f, 0..=last).text("frame"))
            .changed()
        {
            a.playing = false;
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

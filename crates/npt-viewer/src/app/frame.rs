//! The frame loop: poll the worker and loaders, advance the animation, lay out the panels, and
//! take a pending screenshot once the result is on screen. The only part of the app that names
//! the panels (they in turn only use the app's methods).

use super::ViewerApp;
use crate::panels;
use std::time::Duration;

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.poll();
        let dt = ui.input(|i| i.stable_dt);
        self.tick_animation(dt);
        panels::drop::handle_dropped_files(self, ui.ctx());

        egui::Panel::left("controls")
            .default_size(290.0)
            .resizable(true)
            .show(ui, |ui| panels::controls::show(self, ui));
        // The whole bar, not just its text: tests mask it, and its text changes length.
        let status = egui::Panel::bottom("status").show(ui, |ui| panels::status::show(self, ui));
        self.layout.status = status.response.rect;
        egui::CentralPanel::default().show(ui, |ui| panels::viewports::show(self, ui));

        if self.result.is_some() {
            self.frames_since_result = self.frames_since_result.saturating_add(1);
        }
        let ready = !self.busy() && self.result.is_some() && self.frames_since_result >= 3;
        let ctx = ui.ctx().clone();
        let msgs = self.screenshots.poll(&ctx, ready);
        for (level, text) in msgs {
            self.message(level, text);
        }
    }
}

impl ViewerApp {
    fn poll(&mut self) {
        while let Some(r) = self.worker.try_recv() {
            self.on_reply(r);
        }
        while let Some(l) = self.loader.try_recv() {
            self.on_loaded(l);
        }
    }

    fn tick_animation(&mut self, dt: f32) {
        let changed = self
            .animation
            .as_mut()
            .is_some_and(|a| a.tick(Duration::from_secs_f32(dt.clamp(0.0, 0.25))));
        if changed {
            self.frame_changed();
        }
        if self.animation.as_ref().is_some_and(|a| a.playing) {
            self.ctx.request_repaint();
        }
    }

    /// Where the viewports laid out viewport `slot` this frame (tests and the drop target read it).
    pub(crate) fn set_viewport_rect(&mut self, slot: usize, rect: egui::Rect) {
        self.layout.viewports[slot] = rect;
    }

    /// Where the control panel showed the backend and model lines this frame.
    pub(crate) fn set_backend_rect(&mut self, rect: egui::Rect) {
        self.layout.backend = rect;
    }
}

//! Choosing the two inputs: files, kit bodies and benchmark pairs, animations and their frames,
//! and what the file loaders send back.

use super::{Level, ViewerApp};
use crate::animation::{Animation, Sequence};
use crate::inputs::{Input, Loaded, Slot};
use crate::samples::KitSelection;
use crate::worker::Job;
use npt_mesh::Mesh;
use std::time::Duration;

impl ViewerApp {
    pub fn set_input(&mut self, slot: Slot, input: Input) {
        match slot {
            Slot::Pose => {
                self.animation = None;
                self.worker.send(Job::CancelBatch);
                self.pose = Some(input);
            }
            Slot::Identity => {
                if self
                    .identity
                    .as_ref()
                    .is_none_or(|i| i.mesh.vertex_count() != input.mesh.vertex_count())
                {
                    self.result = None;
                }
                self.identity = Some(input);
            }
        }
        self.refresh_inputs(true);
    }

    /// Shows kit bodies (both inputs at once, one transfer).
    pub fn set_selection(&mut self, selection: KitSelection) {
        let Ok(samples) = &self.samples else {
            return;
        };
        match samples.pair(selection) {
            Ok(pair) => {
                self.animation = None;
                self.worker.send(Job::CancelBatch);
                if self
                    .identity
                    .as_ref()
                    .is_none_or(|i| i.mesh.vertex_count() != pair.identity.mesh.vertex_count())
                {
                    self.result = None;
                }
                self.pose = Some(pair.pose);
                self.identity = Some(pair.identity);
                self.refresh_inputs(true);
            }
            Err(e) => self.message(Level::Error, crate::worker::chain(&e)),
        }
    }

    /// Shows one kit body as the pose or the identity; the other input stays.
    pub fn set_kit_body(&mut self, slot: Slot, body: crate::inputs::KitBody) {
        let Ok(samples) = &self.samples else {
            return;
        };
        match samples.body(body) {
            Ok(input) => self.set_input(slot, input),
            Err(e) => self.message(Level::Error, crate::worker::chain(&e)),
        }
    }

    pub fn benchmark_pair(&mut self, index: usize) {
        let sel = self
            .samples
            .as_ref()
            .ok()
            .and_then(|s| s.benchmark_selection(index));
        if let Some(sel) = sel {
            self.benchmark_index = index;
            self.set_selection(sel);
        }
    }

    pub fn random_pair(&mut self) {
        let n = self
            .samples
            .as_ref()
            .map(|s| s.kit.benchmark().len())
            .unwrap_or(0);
        if n > 0 {
            let i = self.rng.below(n as u64) as usize;
            self.benchmark_pair(i);
        }
    }

    pub fn set_animation(&mut self, sequence: Sequence) {
        if sequence.frames.is_empty() {
            self.message(Level::Error, format!("{}: no frames", sequence.name));
            return;
        }
        let first = Mesh {
            positions: sequence.frames[0].clone(),
            triangles: sequence.triangles.clone(),
            ..Mesh::default()
        };
        if let Err(e) = first.check() {
            self.message(Level::Error, format!("{}: {e}", sequence.name));
            return;
        }
        self.message(
            Level::Info,
            format!(
                "animation {}: {} frames at {} fps",
                sequence.name,
                sequence.frames.len(),
                sequence.fps
            ),
        );
        self.pose = Some(Input {
            mesh: first,
            label: format!("animation {}", sequence.name),
            kit: None,
            up: sequence.up,
        });
        self.animation = Some(Animation::new(sequence));
        self.refresh_inputs(true);
    }

    /// A built-in animation from the kit: the current pose body walking through a few poses
    /// (posed on a loader thread: 48 skinned meshes take a moment).
    pub fn kit_animation(&mut self) {
        let Ok(samples) = &self.samples else {
            return;
        };
        let kit_pose = self.pose.as_ref().and_then(|p| p.kit);
        let body = kit_pose.map_or(0, |b| b.identity);
        let start = kit_pose
            .and_then(|b| b.pose)
            .unwrap_or(npt_body::PoseRef::new(npt_body::PoseSet::Unseen, 0));
        let n = samples.kit.pose_set_len(start.set).max(1);
        let poses: Vec<_> = (0..4)
            .map(|k| npt_body::PoseRef::new(start.set, (start.index + 7 * k) % n))
            .collect();
        let kit = samples.kit.clone();
        self.loader
            .make_sequence(move || crate::animation::kit_pose_walk(&kit, body, &poses, 12, 24.0));
    }

    pub fn close_animation(&mut self) {
        if let Some(a) = self.animation.take() {
            self.worker.send(Job::CancelBatch);
            let positions = a.sequence.frames[a.frame].clone();
            if let Some(p) = self.pose.as_mut() {
                p.mesh.positions = positions;
                p.label = format!("frame {} of {}", a.frame, a.sequence.name);
            }
        }
    }

    /// Play or pause the animation (nothing without one).
    pub fn set_playing(&mut self, playing: bool) {
        if let Some(a) = self.animation.as_mut() {
            a.playing = playing;
        }
    }

    pub fn set_frame(&mut self, frame: usize) {
        let Some(a) = self.animation.as_mut() else {
            return;
        };
        a.set_frame(frame);
        self.frame_changed();
    }

    pub(super) fn frame_changed(&mut self) {
        let Some(a) = self.animation.as_ref() else {
            return;
        };
        let f = a.frame;
        let cached = a.results.get(f).cloned().flatten();
        if let Some(p) = self.pose.as_mut() {
            p.mesh.positions = a.sequence.frames[f].clone();
        }
        self.refresh_pose_only();
        match cached {
            Some(posed) => {
                let elapsed = self.result.as_ref().map_or(Duration::ZERO, |r| r.elapsed);
                let route = self.animation.as_ref().and_then(|a| a.route);
                self.show_result(posed, elapsed, route);
            }
            None => self.submit_single(),
        }
    }

    /// The typed mesh path of the control panel (for machines where no file dialog opens).
    pub(crate) fn path_input(&self) -> &str {
        &self.path_input
    }

    pub(crate) fn set_path_input(&mut self, path: String) {
        self.path_input = path;
    }

    pub(crate) fn on_loaded(&mut self, loaded: Loaded) {
        match loaded {
            Loaded::Mesh { slot, path, result } => match result {
                Ok(input) => {
                    self.message(
                        Level::Info,
                        format!(
                            "{} {}: {} vertices, {} triangles",
                            slot.name(),
                            path.display(),
                            input.mesh.vertex_count(),
                            input.mesh.triangles.len()
                        ),
                    );
                    self.set_input(slot, input);
                }
                Err(e) => self.message(
                    Level::Error,
                    format!("cannot load the {}: {e}", slot.name()),
                ),
            },
            Loaded::Sequence { result, path } => match result {
                Ok(seq) => self.set_animation(seq),
                Err(e) => {
                    self.message(Level::Error, format!("cannot load {}: {e}", path.display()))
                }
            },
            Loaded::Exported { path, result } => match result {
                Ok(()) => self.message(Level::Info, format!("exported {}", path.display())),
                Err(e) => self.message(Level::Error, format!("export failed: {e}")),
            },
            Loaded::Cancelled => {}
        }
    }
}

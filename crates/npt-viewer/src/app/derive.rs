//! The inputs as the network sees them (up axes, shuffles, pose noise, ground truth), and the
//! `refresh_*` entry points that redo them when an input or a setting changes.

use super::{UpChoice, ViewerApp, IDENTITY, POSE};
use crate::camera::UpAxis;
use crate::samples::KitSelection;
use crate::worker::{JobSettings, Posed, Request};
use glam::Vec3;
use npt_geom::facing::FacingChoice;
use npt_geom::perturb::{add_noise, normal_field, permute_mesh, permute_points, unpermute_points};
use npt_mesh::random::SplitMix64;
use npt_mesh::Mesh;
use std::sync::Arc;

// Fixed seeds, so that a shuffle or a noise level looks the same every time it is switched on.
const SHUFFLE_IDENTITY_SEED: u64 = 0x1D;
const SHUFFLE_POSE_SEED: u64 = 0x905E;
const NOISE_SEED: u64 = 0x0015E;

/// A seeded vertex order: `perm[new] = old`.
fn permutation(n: usize, seed: u64) -> Vec<u32> {
    SplitMix64::new(seed).permutation(n)
}

impl ViewerApp {
    /// Up axis of a viewport's mesh (the result keeps the identity's).
    pub(crate) fn up_of(&self, slot: usize) -> UpAxis {
        if slot == POSE {
            let natural = self.pose.as_ref().map_or(UpAxis::Z, |p| p.up);
            self.settings.pose_up.resolve(natural)
        } else {
            let natural = self.identity.as_ref().map_or(UpAxis::Z, |p| p.up);
            self.settings.identity_up.resolve(natural)
        }
    }

    /// How the next job places and transfers the meshes: their up axes as shown, the facing,
    /// refinement and correspondence controls (npt's default scale and welding, as
    /// `npt transfer`).
    pub(super) fn job_settings(&self) -> JobSettings {
        JobSettings {
            identity_up: self.up_of(IDENTITY),
            pose_up: self.up_of(POSE),
            identity_facing: self.settings.identity_facing,
            pose_facing: self.settings.pose_facing,
            refine: self.settings.refine,
            correspondence: self.settings.correspondence,
        }
    }

    /// What the next job carries besides its poses: the identity, the pose mesh's triangles
    /// (they decide the route; an animation's frames share the current frame's) and how an
    /// earlier job on these inputs placed the meshes, so `auto` facings are found once.
    pub(super) fn request(&self) -> Option<Request> {
        let identity = self.derived.identity.as_ref()?;
        let pose = self.derived.pose.as_ref()?;
        Some(Request {
            identity: Arc::new(identity.positions.clone()),
            identity_triangles: Arc::new(identity.triangles.clone()),
            pose_triangles: Arc::new(pose.triangles.clone()),
            settings: self.job_settings(),
            placed: self.placed,
        })
    }

    /// The facing control of the pose (`slot` POSE) or identity: re-runs the transfer and
    /// reframes the views.
    pub fn set_facing(&mut self, slot: usize, choice: FacingChoice) {
        self.set_frame_choice(choice, |s| {
            if slot == POSE {
                &mut s.pose_facing
            } else {
                &mut s.identity_facing
            }
        });
    }

    /// The up-axis control of the pose (`slot` POSE) or identity: the network was trained Z up,
    /// so a changed axis re-runs the transfer; the views are reframed in the new axis.
    pub fn set_up(&mut self, slot: usize, choice: UpChoice) {
        self.set_frame_choice(choice, |s| {
            if slot == POSE {
                &mut s.pose_up
            } else {
                &mut s.identity_up
            }
        });
    }

    /// A per-input placement setting (up axis, facing): when it changes, the inputs are redone
    /// and the views reframed.
    fn set_frame_choice<T: PartialEq>(
        &mut self,
        choice: T,
        field: impl FnOnce(&mut super::Settings) -> &mut T,
    ) {
        let current = field(&mut self.settings);
        if *current != choice {
            *current = choice;
            self.refresh_inputs(false);
            self.fit_pending = true;
        }
    }

    /// "Shuffle identity vertex order": the identity, its ground truth and the result change.
    pub fn set_shuffle_identity(&mut self, on: bool) {
        self.settings.shuffle_identity = on;
        self.refresh_inputs(false);
    }

    /// "Shuffle pose vertex order": only the pose (and an animation's frames) change.
    pub fn set_shuffle_pose(&mut self, on: bool) {
        self.settings.shuffle_pose = on;
        self.refresh_pose_settings();
    }

    pub(super) fn effective_pose_points(&self, points: &[Vec3]) -> Vec<Vec3> {
        let mut p = if self.settings.noise_percent > 0.0 {
            add_noise(
                points,
                &self.derived.noise,
                self.settings.noise_percent / 100.0,
            )
        } else {
            points.to_vec()
        };
        if self.settings.shuffle_pose {
            p = permute_points(&p, &permutation(p.len(), SHUFFLE_POSE_SEED));
        }
        p
    }

    /// The pose as the network gets it: noise first, then the shuffle (the batch of animation
    /// frames goes through the same [`Self::effective_pose_points`]).
    fn derive_pose(&mut self) {
        let Some(input) = self.pose.as_ref() else {
            self.derived.pose = None;
            return;
        };
        let n = input.mesh.vertex_count();
        if self.derived.noise.len() != n {
            // One fixed field: the slider scales the same noise rather than drawing new noise.
            self.derived.noise = normal_field(&mut SplitMix64::new(NOISE_SEED), n);
        }
        let noisy = if self.settings.noise_percent > 0.0 {
            let p = add_noise(
                &input.mesh.positions,
                &self.derived.noise,
                self.settings.noise_percent / 100.0,
            );
            input.mesh.with_positions(p)
        } else {
            input.mesh.clone()
        };
        self.derived.pose = Some(if self.settings.shuffle_pose {
            permute_mesh(&noisy, &permutation(n, SHUFFLE_POSE_SEED))
        } else {
            noisy
        });
    }

    fn derive_identity(&mut self) {
        let Some(input) = self.identity.as_ref() else {
            self.derived.identity = None;
            self.derived.identity_perm = None;
            self.derived.ground_truth = None;
            return;
        };
        let n = input.mesh.vertex_count();
        let perm = self
            .settings
            .shuffle_identity
            .then(|| permutation(n, SHUFFLE_IDENTITY_SEED));
        self.derived.identity = Some(match &perm {
            Some(p) => permute_mesh(&input.mesh, p),
            None => input.mesh.clone(),
        });
        self.derived.ground_truth = self.ground_truth().map(|gt| match &perm {
            Some(p) => permute_points(&gt, p),
            None => gt,
        });
        self.derived.identity_perm = perm;
    }

    /// The identity's body in the pose, when both inputs are kit bodies (not for animations).
    fn ground_truth(&self) -> Option<Vec<Vec3>> {
        if self.animation.is_some() {
            return None;
        }
        let identity = self.identity.as_ref()?.kit?;
        let pose = self.pose.as_ref()?.kit?;
        let samples = self.samples.as_ref().ok()?;
        samples.ground_truth(KitSelection { identity, pose })?.ok()
    }

    /// Both inputs (or a setting that affects both) changed.
    pub(crate) fn refresh_inputs(&mut self, refit: bool) {
        self.placed = None;
        let old_perm = self.derived.identity_perm.take();
        self.derive_identity();
        self.derive_pose();
        for v in &mut self.views {
            v.dirty = true;
        }
        if let Some(r) = self.result.take() {
            // Keep showing the old result (same vertex count) until the new one arrives, moved
            // into the new vertex order and measured against the new ground truth.
            let n = r.mesh.vertex_count();
            let same_count = self
                .derived
                .identity
                .as_ref()
                .is_some_and(|i| i.vertex_count() == n);
            if same_count {
                let original = match &old_perm {
                    Some(p) => unpermute_points(&r.mesh.positions, p),
                    None => r.mesh.positions.clone(),
                };
                let positions = match &self.derived.identity_perm {
                    Some(p) => permute_points(&original, p),
                    None => original,
                };
                let raw_edge_distortion = r.edge_distortion;
                self.show_result(
                    Posed {
                        positions,
                        raw_edge_distortion,
                    },
                    r.elapsed,
                    r.route,
                );
            }
        }
        if refit {
            self.maybe_refit();
        }
        if let Some(a) = self.animation.as_mut() {
            a.clear_results();
        }
        if self.settings.auto_transfer {
            self.transfer_now();
        }
    }

    /// Only the pose changed (noise, pose shuffle, animation frame).
    pub(crate) fn refresh_pose_only(&mut self) {
        self.derive_pose();
        self.views[POSE].dirty = true;
    }

    /// A pose setting changed: the pose and, for animations, every frame must be redone.
    pub(crate) fn refresh_pose_settings(&mut self) {
        self.refresh_pose_only();
        if let Some(a) = self.animation.as_mut() {
            a.clear_results();
        }
        if self.settings.auto_transfer {
            self.transfer_now();
        }
    }

    /// The pose-noise slider: Gaussian noise of `percent`% of the pose's bounding-box diagonal.
    pub fn set_noise_percent(&mut self, percent: f32) {
        let p = if percent.is_finite() {
            percent.max(0.0)
        } else {
            0.0
        };
        if p != self.settings.noise_percent {
            self.settings.noise_percent = p;
            self.refresh_pose_settings();
        }
    }

    /// The pose as the network sees it (after noise and the optional shuffle).
    pub fn network_pose(&self) -> Option<&Mesh> {
        self.derived.pose.as_ref()
    }

    /// Only colours or drawing options changed.
    pub(crate) fn refresh_display(&mut self) {
        for v in &mut self.views {
            v.dirty = true;
        }
    }
}

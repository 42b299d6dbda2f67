//! Transfer jobs: sending the current pair (and an animation's frames) to the worker, handling
//! its replies, and the result they produce.

use super::{BackendStatus, Level, TransferResult, ViewerApp, RESULT};
use crate::insight;
use crate::worker::{Job, Placement, Posed, Reply};
use glam::Vec3;
use npt_core::correspondence::Correspondence;
use npt_mesh::Mesh;
use npt_runtime::Route;
use std::sync::Arc;
use std::time::Duration;

impl ViewerApp {
    /// Runs the current pair now, and (re)starts the animation batch when frames are missing.
    pub fn transfer_now(&mut self) {
        self.submit_single();
        let needs_batch = self
            .animation
            .as_ref()
            .is_some_and(|a| a.batch.is_none() && a.done() < a.len());
        if needs_batch {
            self.submit_batch();
        }
    }

    /// "Transfer automatically": takes effect at the next change of an input or setting.
    pub fn set_auto_transfer(&mut self, on: bool) {
        self.settings.auto_transfer = on;
    }

    /// "Refine onto the identity's surface": every result is redone with the new setting.
    pub fn set_refine(&mut self, on: bool) {
        if self.settings.refine != on {
            self.settings.refine = on;
            self.refresh_pose_settings();
        }
    }

    /// The correspondence control: another route for every result, so the meshes' placement is
    /// found again and every result redone.
    pub fn set_correspondence(&mut self, correspondence: Correspondence) {
        if self.settings.correspondence != correspondence {
            self.settings.correspondence = correspondence;
            self.placed = None;
            self.refresh_pose_settings();
        }
    }

    pub(super) fn submit_single(&mut self) {
        let (Some(request), Some(pose)) = (self.request(), &self.derived.pose) else {
            return;
        };
        let id = self.next_job;
        self.next_job += 1;
        let sent = self.worker.send(Job::Single {
            id,
            request,
            pose: Arc::new(pose.positions.clone()),
        });
        if sent {
            self.pending = Some(id);
        }
    }

    fn submit_batch(&mut self) {
        let Some(request) = self.request() else {
            return;
        };
        let Some(a) = self.animation.as_ref() else {
            return;
        };
        let frames: Vec<Vec<Vec3>> = a
            .sequence
            .frames
            .iter()
            .map(|f| self.effective_pose_points(f))
            .collect();
        let id = self.next_job;
        self.next_job += 1;
        let job = Job::Batch {
            id,
            request,
            frames: Arc::new(frames),
        };
        if self.worker.send(job) {
            if let Some(a) = self.animation.as_mut() {
                a.batch = Some(id);
            }
        }
    }

    pub(super) fn show_result(&mut self, posed: Posed, elapsed: Duration, route: Option<Route>) {
        let Some(identity) = &self.derived.identity else {
            return;
        };
        let Posed {
            positions,
            raw_edge_distortion,
        } = posed;
        if positions.len() != identity.vertex_count() {
            return;
        }
        let mesh = identity.with_positions(positions);
        let gt = self.derived.ground_truth.as_deref();
        let errors = gt.and_then(|g| npt_geom::metrics::vertex_errors(&mesh.positions, g));
        let pmd = gt.and_then(|g| npt_geom::metrics::pmd(&mesh.positions, g));
        let mean_distance =
            gt.and_then(|g| npt_geom::metrics::mean_vertex_distance(&mesh.positions, g));
        let error_scale = errors.as_deref().map_or(0.0, insight::error_scale);
        let shown_edge_distortion = npt_geom::metrics::edge_distortion(
            &identity.triangles,
            &mesh.positions,
            &identity.positions,
        );
        self.result = Some(TransferResult {
            mesh,
            elapsed,
            errors,
            pmd,
            mean_distance,
            error_scale,
            edge_distortion: raw_edge_distortion,
            shown_edge_distortion,
            route,
        });
        self.views[RESULT].dirty = true;
        self.frames_since_result = 0;
    }

    pub(super) fn on_reply(&mut self, reply: Reply) {
        match reply {
            Reply::Ready {
                backend,
                weights,
                note,
            } => {
                self.message(Level::Info, format!("network: {weights} on {backend}"));
                if let Some(n) = &note {
                    self.message(Level::Info, n.clone());
                }
                self.backend = BackendStatus::Ready {
                    backend,
                    weights,
                    note,
                };
            }
            Reply::BackendChanged(now) => {
                self.message(Level::Error, format!("the network now runs on {now}"));
                if let BackendStatus::Ready { backend, .. } = &mut self.backend {
                    *backend = now;
                }
            }
            Reply::Unavailable(e) => {
                self.message(Level::Error, format!("no network backend: {e}"));
                self.backend = BackendStatus::Unavailable(e);
                self.pending = None;
                if let Some(a) = self.animation.as_mut() {
                    a.batch = None;
                }
            }
            Reply::Single {
                id,
                result,
                elapsed,
                facing,
                route,
            } => {
                if self.pending == Some(id) {
                    self.pending = None;
                }
                // An older job may finish after a newer one was sent: show it only if nothing
                // newer is on screen (it is still closer to the inputs than what is).
                if id > self.shown_job {
                    self.shown_job = id;
                    self.show_result(result, elapsed, Some(route));
                    // A new route (e.g. the pose shuffled out of a shared topology) placed the
                    // meshes anew: report it as for a new pair.
                    let found = self.placed.is_none_or(|p| p.route != route);
                    self.placed = Some(Placement {
                        route,
                        identity: facing.0,
                        pose: facing.1,
                    });
                    if found {
                        self.report_placement();
                    }
                }
            }
            Reply::Frames {
                id,
                first,
                results,
                elapsed,
                route,
            } => {
                let per_frame = elapsed / results.len().max(1) as u32;
                let Some(a) = self.animation.as_mut() else {
                    return;
                };
                if a.batch != Some(id) {
                    return;
                }
                a.route = Some(route);
                let current = a.frame;
                let mut show = None;
                for (k, p) in results.into_iter().enumerate() {
                    if let Some(slot) = a.results.get_mut(first + k) {
                        if first + k == current {
                            show = Some(p.clone());
                        }
                        *slot = Some(p);
                    }
                }
                if a.done() >= a.len() {
                    a.batch = None;
                }
                if let (Some(p), None) = (show, self.pending) {
                    self.show_result(p, per_frame, Some(route));
                }
            }
            Reply::Failed { id, message } => {
                if self.pending == Some(id) {
                    self.pending = None;
                }
                if let Some(a) = self.animation.as_mut() {
                    if a.batch == Some(id) {
                        a.batch = None;
                    }
                }
                self.message(Level::Error, format!("transfer failed: {message}"));
            }
        }
    }

    /// Once per input pair: the facings used and, when the result looks implausible, why.
    fn report_placement(&mut self) {
        let Some(Placement { identity, pose, .. }) = self.placed else {
            return;
        };
        let auto =
            |c: npt_geom::facing::FacingChoice| if c.known().is_some() { "" } else { " (auto)" };
        let line = format!(
            "facing: identity {identity}{} · pose {pose}{}",
            auto(self.settings.identity_facing),
            auto(self.settings.pose_facing)
        );
        self.message(Level::Info, line);
        let warning = self
            .result
            .as_ref()
            .and_then(|r| r.edge_distortion)
            .and_then(npt_runtime::distortion_warning);
        if let Some(w) = warning {
            self.message(Level::Error, w);
        }
    }

    /// The result as it should be saved: the identity's own vertex order (undoing the shuffle),
    /// faces, UVs and materials.
    pub fn export_mesh(&self) -> Option<Mesh> {
        let r = self.result.as_ref()?;
        let identity = self.identity.as_ref()?;
        let positions = match &self.derived.identity_perm {
            Some(p) if p.len() == r.mesh.positions.len() => {
                npt_geom::perturb::unpermute_points(&r.mesh.positions, p)
            }
            _ => r.mesh.positions.clone(),
        };
        (positions.len() == identity.mesh.vertex_count())
            .then(|| identity.mesh.with_positions(positions))
    }

    pub fn has_ground_truth(&self) -> bool {
        self.derived.ground_truth.is_some()
    }
}

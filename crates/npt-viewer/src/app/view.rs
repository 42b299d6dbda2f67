//! The viewports: camera fitting and the meshes they draw, with their vertex colours (index
//! colours or the error heat map).

use super::{ViewerApp, IDENTITY, POSE, RESULT};
use crate::camera::{OrbitCamera, UpAxisExt};
use crate::insight;
use crate::render::DrawMesh;
use npt_mesh::Mesh;
use std::sync::Arc;

impl ViewerApp {
    /// Refits the cameras when the scene's size changed a lot (first load, other units).
    pub(super) fn maybe_refit(&mut self) {
        let size = self.scene_size();
        let far_off = self
            .fitted
            .is_none_or(|f| !(0.5..=2.0).contains(&(size / f.max(1e-9))));
        if size > 0.0 && far_off {
            self.fit_pending = true;
        }
    }

    /// Size of the larger input (half its bounding-box diagonal).
    fn scene_size(&self) -> f32 {
        [self.derived.pose.as_ref(), self.derived.identity.as_ref()]
            .into_iter()
            .flatten()
            .map(|m| {
                let (lo, hi) = m.bounds();
                (hi - lo).length() * 0.5
            })
            .fold(0.0, f32::max)
    }

    /// Frames every viewport on both inputs (each around its own centre, in its own up axis),
    /// from the default angles.
    pub fn reset_view(&mut self) {
        let mut points = Vec::new();
        for (mesh, up) in [
            (self.derived.pose.as_ref(), self.up_of(POSE)),
            (self.derived.identity.as_ref(), self.up_of(IDENTITY)),
        ] {
            if let Some(m) = mesh {
                let (lo, hi) = m.bounds();
                let c = (lo + hi) * 0.5;
                points.extend(m.positions.iter().map(|&p| up.canonical(p - c)));
            }
        }
        let cam = OrbitCamera::framing(points, self.aspect);
        self.cameras = [cam; 3];
        self.fitted = Some(self.scene_size());
        self.fit_pending = false;
    }

    pub(crate) fn draw_mesh(&mut self, slot: usize) -> Option<Arc<DrawMesh>> {
        if self.views[slot].dirty {
            self.views[slot].dirty = false;
            let up = self.up_of(slot);
            let wire = self.settings.wireframe;
            let mesh = match slot {
                POSE => self.derived.pose.as_ref(),
                IDENTITY => self.derived.identity.as_ref(),
                _ => self.result.as_ref().map(|r| &r.mesh),
            };
            self.views[slot].draw = mesh.map(|m| {
                let colors = self.colors(slot, m);
                Arc::new(DrawMesh::new(m, colors.as_deref(), wire, up))
            });
        }
        self.views[slot].draw.clone()
    }

    fn colors(&self, slot: usize, mesh: &Mesh) -> Option<Vec<[f32; 3]>> {
        if slot == RESULT && self.settings.heat_map {
            if let Some(r) = &self.result {
                if let Some(e) = &r.errors {
                    return Some(insight::heat_colors(e, r.error_scale));
                }
            }
        }
        self.settings
            .color_by_index
            .then(|| insight::index_colors(mesh.vertex_count()))
    }

    /// The camera viewport `slot` is drawn with: the shared one while the cameras are linked.
    pub(crate) fn camera(&self, slot: usize) -> OrbitCamera {
        if self.settings.linked {
            self.cameras[0]
        } else {
            self.cameras[slot]
        }
    }

    /// A camera moved in viewport `slot` (by the mouse): linked, every view follows it.
    pub(crate) fn set_camera(&mut self, slot: usize, camera: OrbitCamera) {
        if self.settings.linked {
            self.cameras = [camera; 3];
        } else {
            self.cameras[slot] = camera;
        }
    }

    /// "Link cameras": unlinking starts every view from the shared camera.
    pub fn set_linked(&mut self, on: bool) {
        self.settings.linked = on;
        if !on {
            self.cameras = [self.cameras[0]; 3];
        }
    }

    /// The viewports' aspect ratio, known once they are laid out; a pending refit runs now, as
    /// framing needs it.
    pub(crate) fn set_viewport_aspect(&mut self, aspect: f32) {
        self.aspect = aspect;
        if self.fit_pending {
            self.reset_view();
        }
    }

    /// "Colour by vertex index" (rainbow by vertex number).
    pub fn set_color_by_index(&mut self, on: bool) {
        self.settings.color_by_index = on;
        self.refresh_display();
    }

    /// "Error heat map" on the result (shown only where the pair has a ground truth).
    pub fn set_heat_map(&mut self, on: bool) {
        self.settings.heat_map = on;
        self.refresh_display();
    }

    /// "Wireframe": the meshes are rebuilt with their edges.
    pub fn set_wireframe(&mut self, on: bool) {
        self.settings.wireframe = on;
        self.refresh_display();
    }

    /// "Ground grid".
    pub fn set_grid(&mut self, on: bool) {
        self.settings.grid = on;
        self.refresh_display();
    }

    /// Whether the result viewport shows the error heat map now.
    pub fn showing_heat_map(&self) -> bool {
        self.settings.heat_map && self.result.as_ref().is_some_and(|r| r.errors.is_some())
    }
}

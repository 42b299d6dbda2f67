//! Orbit camera: yaw/pitch/distance around a target, with a pan offset.
//!
//! Each viewport orbits its own mesh's centre (pose, identity and result sit in different frames),
//! so a linked view shares the camera's angles, distance and pan, not its absolute target.

use glam::{Mat4, Vec3};

pub use npt_mesh::UpAxis;

/// What the camera needs of an up axis (the type is the transfer's, so display and network agree).
pub trait UpAxisExt {
    fn vector(self) -> Vec3;
    /// Direction from the target towards a viewer facing the body's front at yaw 0: Anny bodies
    /// face -Y (Z up); Y-up files (glTF) face +Z.
    fn front(self) -> Vec3;
    /// Height of `v` along the up axis.
    fn height(self, v: Vec3) -> f32;
    /// `v` in a Z-up frame with the body's front towards -Y: (left-right, front-back, height).
    fn canonical(self, v: Vec3) -> Vec3;
}

impl UpAxisExt for UpAxis {
    fn vector(self) -> Vec3 {
        match self {
            UpAxis::Y => Vec3::Y,
            UpAxis::Z => Vec3::Z,
        }
    }

    fn front(self) -> Vec3 {
        match self {
            UpAxis::Y => Vec3::Z,
            UpAxis::Z => -Vec3::Y,
        }
    }

    fn height(self, v: Vec3) -> f32 {
        match self {
            UpAxis::Y => v.y,
            UpAxis::Z => v.z,
        }
    }

    fn canonical(self, v: Vec3) -> Vec3 {
        match self {
            UpAxis::Y => Vec3::new(v.x, v.z, v.y),
            UpAxis::Z => v,
        }
    }
}

/// Vertical field of view (radians).
pub const FOV_Y: f32 = 0.6;

/// Orbit parameters, relative to each viewport's own up axis and mesh centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitCamera {
    /// Rotation about the up axis (radians); 0 looks at the body's front.
    pub yaw: f32,
    /// Elevation above the horizontal plane (radians).
    pub pitch: f32,
    pub distance: f32,
    /// Offset of the orbit target from the mesh centre, along the view's right and up directions
    /// (world units), so it means the same in viewports with different up axes.
    pub pan: glam::Vec2,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        Self {
            yaw: 0.35,
            pitch: 0.12,
            distance: 3.0,
            pan: glam::Vec2::ZERO,
        }
    }
}

impl OrbitCamera {
    /// A camera at the default angles that frames `points` (relative to the orbit centre, Z up,
    /// front towards -Y: see [`UpAxisExt::canonical`]) in a viewport of `aspect` (width / height).
    pub fn framing(points: impl IntoIterator<Item = Vec3>, aspect: f32) -> Self {
        let cam = Self::default();
        let (right, screen_up) = cam.screen_axes(UpAxis::Z);
        let toward_eye = cam.eye_direction(UpAxis::Z);
        // 1.06: a margin so hands and feet do not touch the viewport border.
        let tan_y = (FOV_Y * 0.5).tan() / 1.06;
        let tan_x = tan_y * aspect.max(0.1);
        // Every point must project inside the view: |x| <= (D - z) tan_x, the same for y.
        let distance = points.into_iter().fold(1e-3f32, |d, c| {
            let z = c.dot(toward_eye);
            d.max(z + c.dot(right).abs() / tan_x)
                .max(z + c.dot(screen_up).abs() / tan_y)
        });
        Self { distance, ..cam }
    }

    /// Unit vector from the target to the eye.
    pub fn eye_direction(&self, up: UpAxis) -> Vec3 {
        let u = up.vector();
        let front = up.front();
        let right = u.cross(front);
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        (front * cy + right * sy) * cp + u * sp
    }

    /// Screen-right and screen-up directions in the world.
    pub fn screen_axes(&self, up: UpAxis) -> (Vec3, Vec3) {
        let dir = self.eye_direction(up);
        let right = up.vector().cross(dir).normalize_or_zero();
        (right, dir.cross(right).normalize_or_zero())
    }

    /// View and projection for a mesh centred at `center`, and the eye position.
    pub fn matrices(&self, center: Vec3, up: UpAxis, aspect: f32) -> (Mat4, Mat4, Vec3) {
        let (right, screen_up) = self.screen_axes(up);
        let target = center + right * self.pan.x + screen_up * self.pan.y;
        let eye = target + self.eye_direction(up) * self.distance;
        let view = glam::camera::rh::view::look_at_mat4(eye, target, up.vector());
        let near = (self.distance * 0.01).max(1e-4);
        let far = self.distance * 20.0;
        // wgpu clip space: depth in [0, 1], y up (the DirectX convention).
        let proj = glam::camera::rh::proj::directx::perspective(FOV_Y, aspect.max(1e-3), near, far);
        (view, proj, eye)
    }

    /// Mouse drag in points: rotate.
    pub fn orbit(&mut self, dx: f32, dy: f32) {
        self.yaw -= dx * 0.01;
        self.pitch = (self.pitch + dy * 0.01).clamp(-1.5, 1.5);
    }

    /// Mouse drag in points: move the target in the screen plane, scaled so the mesh follows the
    /// cursor. `viewport_height` is in points.
    pub fn pan_by(&mut self, dx: f32, dy: f32, viewport_height: f32) {
        let world_per_point = 2.0 * self.distance * (FOV_Y * 0.5).tan() / viewport_height.max(1.0);
        self.pan += glam::Vec2::new(-dx, dy) * world_per_point;
    }

    /// Scroll in points (positive = towards the target).
    pub fn zoom(&mut self, scroll: f32) {
        self.zoom_factor((-scroll * 0.002).exp());
    }

    pub fn zoom_factor(&mut self, factor: f32) {
        if factor.is_finite() && factor > 0.0 {
            self.distance = (self.distance * factor).clamp(1e-3, 1e5);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_zero_looks_at_the_front_of_the_body() {
        let cam = OrbitCamera {
            yaw: 0.0,
            pitch: 0.0,
            ..OrbitCamera::default()
        };
        // Anny bodies face -Y: the eye must sit on the -Y side; glTF bodies face +Z.
        assert!(cam.eye_direction(UpAxis::Z).y < -0.99);
        assert!(cam.eye_direction(UpAxis::Y).z > 0.99);
        let (view, _, eye) = cam.matrices(Vec3::ZERO, UpAxis::Z, 1.0);
        assert!((eye.length() - cam.distance).abs() < 1e-4);
        let t = view.transform_point3(Vec3::ZERO);
        assert!(t.x.abs() < 1e-5 && t.y.abs() < 1e-5 && t.z < 0.0);
        // Screen right is the body's left (+X) in both conventions.
        assert!(cam.screen_axes(UpAxis::Z).0.x > 0.99);
        assert!(cam.screen_axes(UpAxis::Y).0.x > 0.99);
    }

    #[test]
    fn framing_keeps_a_tall_box_inside_the_view() {
        let half = Vec3::new(0.4, 0.15, 0.9);
        let corners: Vec<Vec3> = (0..8)
            .map(|k| {
                let sign = |bit: u32| if k & bit == 0 { -1.0 } else { 1.0 };
                Vec3::new(sign(1) * half.x, sign(2) * half.y, sign(4) * half.z)
            })
            .collect();
        let cam = OrbitCamera::framing(corners.iter().copied(), 0.7);
        let (view, proj, _) = cam.matrices(Vec3::ZERO, UpAxis::Z, 0.7);
        let mut widest = 0f32;
        for &corner in &corners {
            let p = proj.project_point3(view.transform_point3(corner));
            assert!(p.x.abs() < 1.0 && p.y.abs() < 1.0, "{p}");
            widest = widest.max(p.x.abs()).max(p.y.abs());
        }
        // Tight, not just inside: the box reaches the margin on one side.
        assert!(widest > 0.85, "{widest}");
    }

    #[test]
    fn pan_moves_the_target_across_the_screen() {
        let mut cam = OrbitCamera {
            yaw: 0.0,
            pitch: 0.0,
            ..OrbitCamera::default()
        };
        let before = cam.matrices(Vec3::ZERO, UpAxis::Z, 1.0).0;
        cam.pan_by(10.0, 0.0, 100.0);
        let after = cam.matrices(Vec3::ZERO, UpAxis::Z, 1.0).0;
        // Dragging right moves the scene right: the origin's view-space x grows.
        assert!(after.transform_point3(Vec3::ZERO).x > before.transform_point3(Vec3::ZERO).x);
    }

    #[test]
    fn zoom_ignores_nonsense() {
        let mut cam = OrbitCamera::default();
        let d = cam.distance;
        cam.zoom_factor(f32::NAN);
        cam.zoom_factor(0.0);
        assert_eq!(cam.distance, d);
        cam.zoom(100.0);
        assert!(cam.distance < d);
    }
}

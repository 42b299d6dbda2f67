//! The reference's normalization: meshes are centred on their bounding-box centre, not scaled.

use glam::Vec3;

/// Axis-aligned bounds (min, max); (0, 0) for no points.
pub fn bounds(points: &[Vec3]) -> (Vec3, Vec3) {
    if points.is_empty() {
        return (Vec3::ZERO, Vec3::ZERO);
    }
    points.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    )
}

pub fn bbox_center(points: &[Vec3]) -> Vec3 {
    let (lo, hi) = bounds(points);
    (lo + hi) * 0.5
}

pub fn bbox_diagonal(points: &[Vec3]) -> f32 {
    let (lo, hi) = bounds(points);
    (hi - lo).length()
}

/// Points shifted so their bounding-box centre is the origin, and the shift that undoes it.
pub fn centered(points: &[Vec3]) -> (Vec<Vec3>, Vec3) {
    let c = bbox_center(points);
    (points.iter().map(|&p| p - c).collect(), c)
}

use glam::Vec3;

/// The network needs enough points for per-channel statistics to mean anything.
pub const MIN_VERTICES: usize = 4;

/// Checks a point set the network will see: non-empty, enough points, all coordinates finite.
pub fn validate_points(points: &[Vec3]) -> Result<(), String> {
    if points.is_empty() {
        return Err("mesh has no vertices".into());
    }
    if points.len() < MIN_VERTICES {
        return Err(format!(
            "mesh has {} vertices; at least {MIN_VERTICES} are needed",
            points.len()
        ));
    }
    if let Some(i) = points.iter().position(|p| !p.is_finite()) {
        return Err(format!(
            "vertex {i} has a non-finite coordinate {:?}",
            points[i]
        ));
    }
    Ok(())
}

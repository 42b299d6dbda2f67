//! Error metrics exactly as the reference evaluates them.

use crate::normalize::centered;
use glam::Vec3;

/// Point-wise mesh distance as the reference computes it: centre both meshes on their bounding-box
/// centres, then `mean((pred - gt)^2)` over the V x 3 array (mean squared vertex distance / 3).
/// The paper reports it x 1e-4. Returns `None` when the vertex counts differ or are zero.
pub fn pmd(pred: &[Vec3], gt: &[Vec3]) -> Option<f64> {
    if pred.len() != gt.len() || pred.is_empty() {
        return None;
    }
    let (p, _) = centered(pred);
    let (g, _) = centered(gt);
    let sum: f64 = p
        .iter()
        .zip(&g)
        .map(|(a, b)| f64::from((*a - *b).length_squared()))
        .sum();
    Some(sum / (3 * p.len()) as f64)
}

/// Mean per-vertex Euclidean distance after the same centring, in the meshes' units.
pub fn mean_vertex_distance(pred: &[Vec3], gt: &[Vec3]) -> Option<f64> {
    if pred.len() != gt.len() || pred.is_empty() {
        return None;
    }
    let (p, _) = centered(pred);
    let (g, _) = centered(gt);
    let sum: f64 = p
        .iter()
        .zip(&g)
        .map(|(a, b)| f64::from((*a - *b).length()))
        .sum();
    Some(sum / p.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pmd_is_zero_for_translated_copy_and_matches_hand_value() {
        let a = vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z];
        let moved: Vec<Vec3> = a.iter().map(|&p| p + Vec3::splat(5.0)).collect();
        assert_eq!(pmd(&a, &moved), Some(0.0));
        // Moving one vertex by 0.3 along x shifts no bbox (vertex 0 stays inside [0,1]).
        let mut b = a.clone();
        b[0].x += 0.3;
        let v = pmd(&b, &a).unwrap();
        assert!((v - 0.09 / 12.0).abs() < 1e-9, "{v}");
        assert!(pmd(&a, &a[..3]).is_none());
    }
}

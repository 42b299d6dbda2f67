//! Error metrics exactly as the reference evaluates them.

use crate::normalize::centered;
use glam::Vec3;

/// `pred - gt` per vertex after centring both on their bounding-box centres (the alignment PMD
/// uses). `None` when the vertex counts differ or are zero.
fn centred_differences(pred: &[Vec3], gt: &[Vec3]) -> Option<Vec<Vec3>> {
    if pred.len() != gt.len() || pred.is_empty() {
        return None;
    }
    let (p, _) = centered(pred);
    let (g, _) = centered(gt);
    Some(p.iter().zip(&g).map(|(a, b)| *a - *b).collect())
}

/// Per-vertex distance between `pred` and `gt` after that centring: the viewer's heat map.
pub fn vertex_errors(pred: &[Vec3], gt: &[Vec3]) -> Option<Vec<f32>> {
    Some(
        centred_differences(pred, gt)?
            .iter()
            .map(|d| d.length())
            .collect(),
    )
}

/// Point-wise mesh distance as the reference computes it: centre both meshes on their bounding-box
/// centres, then `mean((pred - gt)^2)` over the V x 3 array (mean squared vertex distance / 3).
/// The paper reports it x 1e-4. Returns `None` when the vertex counts differ or are zero.
pub fn pmd(pred: &[Vec3], gt: &[Vec3]) -> Option<f64> {
    let d = centred_differences(pred, gt)?;
    let sum: f64 = d.iter().map(|d| f64::from(d.length_squared())).sum();
    Some(sum / (3 * d.len()) as f64)
}

/// Mean per-vertex Euclidean distance after the same centring, in the meshes' units.
pub fn mean_vertex_distance(pred: &[Vec3], gt: &[Vec3]) -> Option<f64> {
    let d = centred_differences(pred, gt)?;
    Some(d.iter().map(|d| f64::from(d.length())).sum::<f64>() / d.len() as f64)
}

/// The mesh's edges, each once as `[low, high]`, sorted; edges with a corner outside `0..vertex_count`
/// and degenerate ones (both corners the same vertex) are left out.
pub fn unique_edges(triangles: &[[u32; 3]], vertex_count: usize) -> Vec<[u32; 2]> {
    let n = u32::try_from(vertex_count).unwrap_or(u32::MAX);
    let mut edges: Vec<[u32; 2]> = triangles
        .iter()
        .flat_map(|&[a, b, c]| [(a, b), (b, c), (c, a)])
        .filter(|&(a, b)| a < n && b < n && a != b)
        .map(|(a, b)| [a.min(b), a.max(b)])
        .collect();
    edges.sort_unstable();
    edges.dedup();
    edges
}

/// Mean edge-length distortion of `result` against `identity` (same vertices and triangles): the
/// mean over the mesh's unique edges of |len_result / len_identity - 1|. It needs no ground truth or
/// correspondence, so it also scores meshes from outside the kit. Edges of zero length in the
/// identity are skipped; `None` when no edge is left or the vertex counts differ.
pub fn edge_distortion(triangles: &[[u32; 3]], result: &[Vec3], identity: &[Vec3]) -> Option<f64> {
    if result.len() != identity.len() {
        return None;
    }
    let (mut sum, mut count) = (0.0f64, 0usize);
    for [a, b] in unique_edges(triangles, identity.len()) {
        let (a, b) = (a as usize, b as usize);
        let before = f64::from(identity[a].distance(identity[b]));
        if before > 0.0 {
            sum += (f64::from(result[a].distance(result[b])) / before - 1.0).abs();
            count += 1;
        }
    }
    (count > 0).then(|| sum / count as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_ignore_translation_and_need_equal_counts() {
        let a = vec![Vec3::ZERO, Vec3::X, Vec3::Y];
        let b: Vec<Vec3> = a.iter().map(|p| *p + Vec3::splat(3.0)).collect();
        let e = vertex_errors(&a, &b).expect("same count");
        assert!(e.iter().all(|&x| x < 1e-6));
        assert!(vertex_errors(&a, &b[..2]).is_none());
    }

    #[test]
    fn edge_distortion_ignores_rigid_motion_and_sees_stretch() {
        let v = vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(1.0, 1.0, 0.5)];
        let t = [[0, 1, 2], [1, 3, 2]];
        let rot = glam::Quat::from_rotation_z(0.7);
        let moved: Vec<Vec3> = v.iter().map(|&p| rot * p + Vec3::splat(3.0)).collect();
        assert!(edge_distortion(&t, &moved, &v).unwrap() < 1e-6);
        let doubled: Vec<Vec3> = v.iter().map(|&p| p * 2.0).collect();
        assert!((edge_distortion(&t, &doubled, &v).unwrap() - 1.0).abs() < 1e-6);
        // One vertex moved: only its edges change, and shared edges count once.
        let mut one = v.clone();
        one[3].z += 1.0;
        let d = edge_distortion(&t, &one, &v).unwrap();
        assert!(d > 0.0 && d < 1.0, "{d}");
        assert!(edge_distortion(&t, &v[..3], &v).is_none());
        assert!(edge_distortion(&[], &v, &v).is_none());
    }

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

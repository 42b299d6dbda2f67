//! Error metrics exactly as the reference evaluates them.

use glam::Vec3;
use npt_mesh::bounds::centered;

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

/// How far a result lies from the pose mesh's surface, needing no ground truth or
/// correspondence: the symmetric mean nearest-vertex distance between the two point sets after
/// centring both on their bounding-box centres (half of each direction's mean). A limb left in
/// the wrong place adds its whole offset; a different body shape (girth, proportions) adds about
/// the same to every candidate, so the figure ranks candidate results for one pair. `None` when
/// a side is empty or holds a non-finite point.
pub fn surface_fit(result: &[Vec3], pose: &[Vec3]) -> Option<f64> {
    let (r, p) = centred_pair(result, pose)?;
    let mean = |from: &[Vec3], to: &[Vec3]| {
        nearest(from, to).iter().map(|n| n.1).sum::<f64>() / from.len() as f64
    };
    Some(0.5 * (mean(&r, &p) + mean(&p, &r)))
}

/// How well a result's body parts lie on the same parts of the pose mesh, needing no ground
/// truth: each point of one mesh is paired with the nearest point of the other (after centring
/// both on their bounding-box centres, as [`surface_fit`]) and the pair's canonical body
/// coordinates (the correspondence network's, one per vertex of each mesh) are compared; the
/// symmetric mean of those distances. A body of another shape in the right pose pairs points of
/// the same part (small); a limb in the wrong place pairs a hand with a hip (large). `None` when
/// a side is empty, non-finite, or its coordinates do not match its points.
pub fn semantic_fit(
    result: &[Vec3],
    result_canonical: &[Vec3],
    pose: &[Vec3],
    pose_canonical: &[Vec3],
) -> Option<f64> {
    if result.len() != result_canonical.len() || pose.len() != pose_canonical.len() {
        return None;
    }
    let (r, p) = centred_pair(result, pose)?;
    let one_way = |from: &[Vec3], from_c: &[Vec3], to: &[Vec3], to_c: &[Vec3]| {
        let sum: f64 = nearest(from, to)
            .iter()
            .zip(from_c)
            .map(|(&(j, _), c)| f64::from(c.distance(to_c[j as usize])))
            .sum();
        sum / from.len() as f64
    };
    Some(
        0.5 * (one_way(&r, result_canonical, &p, pose_canonical)
            + one_way(&p, pose_canonical, &r, result_canonical)),
    )
}

/// The index of the nearest of `points` to each of `queries`, and its distance (a kiddo
/// KD-tree).
fn nearest(queries: &[Vec3], points: &[Vec3]) -> Vec<(u32, f64)> {
    use kiddo::immutable::float::kdtree::ImmutableKdTree;
    let pts: Vec<[f32; 3]> = points.iter().map(|p| p.to_array()).collect();
    let tree: ImmutableKdTree<f32, u32, 3, 32> = ImmutableKdTree::new_from_slice(&pts);
    queries
        .iter()
        .map(|q| {
            let n = tree.nearest_one::<kiddo::SquaredEuclidean>(&q.to_array());
            (n.item, f64::from(n.distance).sqrt())
        })
        .collect()
}

/// Both point sets centred on their bounding-box centres, `None` when either is empty or holds a
/// non-finite point (what [`surface_fit`] and [`semantic_fit`] compare).
fn centred_pair(a: &[Vec3], b: &[Vec3]) -> Option<(Vec<Vec3>, Vec<Vec3>)> {
    let finite = |p: &[Vec3]| !p.is_empty() && p.iter().all(|v| v.is_finite());
    (finite(a) && finite(b)).then(|| (centered(a).0, centered(b).0))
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
    fn surface_fit_ignores_order_and_translation_and_sees_a_moved_part() {
        // A 10 x 10 grid of points 0.1 apart.
        let grid: Vec<Vec3> = (0..100)
            .map(|k| Vec3::new((k % 10) as f32 * 0.1, (k / 10) as f32 * 0.1, 0.0))
            .collect();
        let shuffled: Vec<Vec3> = grid.iter().rev().map(|p| *p + Vec3::splat(2.0)).collect();
        assert!(surface_fit(&shuffled, &grid).unwrap() < 1e-6);
        // The middle row lifted off the plane by 0.5, alternately up and down (the bounding
        // box stays centred): its 10 points lie 0.5 from the grid, and the grid's row 0.1 from
        // the neighbouring rows, so (10 x 0.5 / 100 + 10 x 0.1 / 100) / 2 = 0.03.
        let moved: Vec<Vec3> = grid
            .iter()
            .enumerate()
            .map(|(k, p)| match (k / 10 == 5, k % 2 == 0) {
                (true, true) => *p + Vec3::Z * 0.5,
                (true, false) => *p - Vec3::Z * 0.5,
                _ => *p,
            })
            .collect();
        let f = surface_fit(&moved, &grid).unwrap();
        assert!((f - 0.03).abs() < 1e-6, "{f}");
        assert!(surface_fit(&[], &grid).is_none());
        assert!(surface_fit(&[Vec3::NAN], &grid).is_none());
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

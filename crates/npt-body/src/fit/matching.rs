//! Where a mesh's points lie on the model when its vertex order says nothing: the start from the
//! correspondence network's canonical coordinates, and the closest-point pairs of the re-matching
//! rounds (both directions, normals compatible).

use glam::{DVec3, Vec3};
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use kiddo::SquaredEuclidean;
use std::num::NonZero;

use super::FitError;
use crate::model::BodyModel;

/// Candidates a closest-point query looks through for one whose normal agrees.
const NORMAL_CANDIDATES: usize = 8;

/// Each point's nearest template vertex in canonical space, and how far it was (metres of the
/// template): `canonical[i]` is where point i sits on the model's canonical template
/// ([`BodyModel::canonical_template`]), as the correspondence network gives it.
pub fn rows_from_canonical(
    model: &BodyModel,
    canonical: &[Vec3],
) -> Result<(Vec<u32>, Vec<f32>), FitError> {
    if let Some(i) = canonical.iter().position(|p| !p.is_finite()) {
        return Err(FitError::NotFinite(i));
    }
    let template: Vec<[f32; 3]> = model
        .canonical_template()
        .iter()
        .map(|p| p.to_array())
        .collect();
    let tree: ImmutableKdTree<f32, u32, 3, 32> = ImmutableKdTree::new_from_slice(&template);
    Ok(canonical
        .iter()
        .map(|c| {
            let n = tree.nearest_one::<SquaredEuclidean>(&c.to_array());
            (n.item, n.distance.sqrt())
        })
        .unzip())
}

/// Closest-point pairs between a mesh and the posed model, as (template row, target point):
/// every mesh point with the nearest model vertex whose normal agrees with its own (cosine at
/// least `min_cos`; the nearest of all when none does, so every point keeps a row), and every
/// model vertex with the nearest mesh point whose normal agrees, when one lies within `reach`
/// (metres: a part the mesh lacks, or one it holds elsewhere, pulls nothing). The first
/// `points.len()` pairs are the mesh's, in its order: their rows are the mesh's correspondence.
pub(crate) fn closest_pairs(
    model_points: &[Vec3],
    model_normals: &[Vec3],
    points: &[Vec3],
    normals: &[Vec3],
    min_cos: f32,
    reach: f32,
) -> (Vec<u32>, Vec<DVec3>) {
    let model_tree = tree_of(model_points);
    let mesh_tree = tree_of(points);
    let mut rows = Vec::with_capacity(points.len() + model_points.len());
    let mut targets = Vec::with_capacity(rows.capacity());
    for (p, n) in points.iter().zip(normals) {
        let row = agreeing(&model_tree, model_normals, *p, *n, min_cos)
            .or_else(|| nearest(&model_tree, *p))
            .unwrap_or(0);
        rows.push(row);
        targets.push(p.as_dvec3());
    }
    for (r, (p, n)) in model_points.iter().zip(model_normals).enumerate() {
        let Some(i) = agreeing(&mesh_tree, normals, *p, *n, min_cos) else {
            continue;
        };
        let q = points[i as usize];
        if q.distance(*p) <= reach {
            rows.push(r as u32);
            targets.push(q.as_dvec3());
        }
    }
    (rows, targets)
}

fn tree_of(points: &[Vec3]) -> ImmutableKdTree<f32, u32, 3, 32> {
    let pts: Vec<[f32; 3]> = points.iter().map(|p| p.to_array()).collect();
    ImmutableKdTree::new_from_slice(&pts)
}

fn nearest(tree: &ImmutableKdTree<f32, u32, 3, 32>, p: Vec3) -> Option<u32> {
    (tree.size() > 0).then(|| tree.nearest_one::<SquaredEuclidean>(&p.to_array()).item)
}

/// The nearest of the `NORMAL_CANDIDATES` nearest points whose normal agrees with `n`.
fn agreeing(
    tree: &ImmutableKdTree<f32, u32, 3, 32>,
    normals: &[Vec3],
    p: Vec3,
    n: Vec3,
    min_cos: f32,
) -> Option<u32> {
    let k = NonZero::new(NORMAL_CANDIDATES.min(tree.size()))?;
    tree.nearest_n::<SquaredEuclidean>(&p.to_array(), k)
        .into_iter()
        .find(|c| normals[c.item as usize].dot(n) >= min_cos)
        .map(|c| c.item)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairs_skip_points_whose_normals_disagree() {
        // Two sheets 1 cm apart facing opposite ways: each point pairs with its own sheet.
        let grid = |z: f32| -> Vec<Vec3> {
            (0..25)
                .map(|k| Vec3::new((k % 5) as f32 * 0.02, (k / 5) as f32 * 0.02, z))
                .collect()
        };
        let model: Vec<Vec3> = grid(0.0).into_iter().chain(grid(0.01)).collect();
        let model_n: Vec<Vec3> = (0..50)
            .map(|k| if k < 25 { Vec3::NEG_Z } else { Vec3::Z })
            .collect();
        // The mesh is the upper sheet only, a little above it.
        let mesh = grid(0.012);
        let mesh_n = vec![Vec3::Z; 25];
        let (rows, targets) = closest_pairs(&model, &model_n, &mesh, &mesh_n, 0.5, 0.05);
        assert!(rows[..25].iter().all(|&r| r >= 25), "{rows:?}");
        // The lower sheet faces away from every mesh point: none of its vertices pulls.
        assert!(rows[25..].iter().all(|&r| r >= 25));
        assert_eq!(rows.len(), 50);
        assert_eq!(targets.len(), rows.len());
        // Out of reach: the model's own pairs are dropped, the mesh's kept.
        let (rows, _) = closest_pairs(&model, &model_n, &mesh, &mesh_n, 0.5, 0.001);
        assert_eq!(rows.len(), 25);
    }
}

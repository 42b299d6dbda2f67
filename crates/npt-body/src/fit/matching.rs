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

/// One side of a match: points, their normals and, when known, their canonical coordinates
/// (where each sits on the canonical template: the model's own, or the network's for a mesh).
#[derive(Clone, Copy)]
pub(crate) struct Side<'a> {
    pub points: &'a [Vec3],
    pub normals: &'a [Vec3],
    pub canonical: Option<&'a [Vec3]>,
}

impl Side<'_> {
    /// Point `i` in the joint space of position and canonical coordinate (weighted by `w`); a
    /// side without canonical coordinates sits at 0 in the canonical part.
    fn key(&self, i: usize, w: f32) -> [f32; 6] {
        let p = self.points[i];
        let c = self.canonical.map_or(Vec3::ZERO, |c| c[i] * w);
        [p.x, p.y, p.z, c.x, c.y, c.z]
    }

    fn tree(&self, w: f32) -> Tree {
        let keys: Vec<[f32; 6]> = (0..self.points.len()).map(|i| self.key(i, w)).collect();
        ImmutableKdTree::new_from_slice(&keys)
    }
}

type Tree = ImmutableKdTree<f32, u32, 6, 32>;

/// Closest-point pairs between a mesh and the posed model, as (template row, target point,
/// target normal): mesh points `mesh_idx` each with the nearest model vertex whose normal agrees
/// with its own (cosine at least `min_cos`; the nearest of all when none does), then model
/// vertices `model_idx` each with the nearest mesh point whose normal agrees, when one lies
/// within `reach` (metres: a part the mesh lacks, or one it holds elsewhere, pulls nothing).
/// "Nearest" is in position and canonical coordinate together (`canonical_weight` on the
/// latter, when both sides have them): a hand lying on a thigh stays matched to the hand.
pub(crate) fn closest_pairs(
    model: Side<'_>,
    mesh: Side<'_>,
    (mesh_idx, model_idx): (&[usize], &[usize]),
    (min_cos, reach, canonical_weight): (f32, f32, f32),
) -> (Vec<u32>, Vec<DVec3>, Vec<DVec3>) {
    let w = joint_weight(model, mesh, canonical_weight);
    let model_tree = model.tree(w);
    let mesh_tree = mesh.tree(w);
    let mut rows = Vec::with_capacity(mesh_idx.len() + model_idx.len());
    let mut targets = Vec::with_capacity(rows.capacity());
    let mut target_normals = Vec::with_capacity(rows.capacity());
    for &i in mesh_idx {
        rows.push(row_of(
            &model_tree,
            model.normals,
            mesh.key(i, w),
            mesh.normals[i],
            min_cos,
        ));
        targets.push(mesh.points[i].as_dvec3());
        target_normals.push(mesh.normals[i].as_dvec3());
    }
    for &r in model_idx {
        let (p, n) = (model.points[r], model.normals[r]);
        let Some(i) = agreeing(&mesh_tree, mesh.normals, model.key(r, w), n, min_cos) else {
            continue;
        };
        let q = mesh.points[i as usize];
        if q.distance(p) <= reach {
            rows.push(r as u32);
            targets.push(q.as_dvec3());
            target_normals.push(mesh.normals[i as usize].as_dvec3());
        }
    }
    (rows, targets, target_normals)
}

/// Every mesh point's template row: its nearest model vertex whose normal agrees (the nearest of
/// all when none does), nearest as in [`closest_pairs`].
pub(crate) fn rows_of(
    model: Side<'_>,
    mesh: Side<'_>,
    min_cos: f32,
    canonical_weight: f32,
) -> Vec<u32> {
    let w = joint_weight(model, mesh, canonical_weight);
    let tree = model.tree(w);
    (0..mesh.points.len())
        .map(|i| {
            row_of(
                &tree,
                model.normals,
                mesh.key(i, w),
                mesh.normals[i],
                min_cos,
            )
        })
        .collect()
}

/// The canonical part's weight: only when both sides have canonical coordinates.
fn joint_weight(model: Side<'_>, mesh: Side<'_>, weight: f32) -> f32 {
    if model.canonical.is_some() && mesh.canonical.is_some() {
        weight
    } else {
        0.0
    }
}

fn row_of(tree: &Tree, normals: &[Vec3], key: [f32; 6], n: Vec3, min_cos: f32) -> u32 {
    agreeing(tree, normals, key, n, min_cos)
        .or_else(|| (tree.size() > 0).then(|| tree.nearest_one::<SquaredEuclidean>(&key).item))
        .unwrap_or(0)
}

/// The nearest of the `NORMAL_CANDIDATES` nearest points whose normal agrees with `n`.
fn agreeing(tree: &Tree, normals: &[Vec3], key: [f32; 6], n: Vec3, min_cos: f32) -> Option<u32> {
    let k = NonZero::new(NORMAL_CANDIDATES.min(tree.size()))?;
    tree.nearest_n::<SquaredEuclidean>(&key, k)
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
        let all = |n: usize| (0..n).collect::<Vec<_>>();
        let (mi, ri) = (all(25), all(50));
        let side = |points, normals| Side {
            points,
            normals,
            canonical: None,
        };
        let (model_side, mesh_side) = (side(&model, &model_n), side(&mesh, &mesh_n));
        let pairs = |reach| closest_pairs(model_side, mesh_side, (&mi, &ri), (0.5, reach, 1.0));
        let (rows, targets, n) = pairs(0.05);
        assert!(n.iter().all(|n| *n == glam::DVec3::Z));
        assert!(rows[..25].iter().all(|&r| r >= 25), "{rows:?}");
        // The lower sheet faces away from every mesh point: none of its vertices pulls.
        assert!(rows[25..].iter().all(|&r| r >= 25));
        assert_eq!(rows.len(), 50);
        assert_eq!(targets.len(), rows.len());
        // Out of reach: the model's own pairs are dropped, the mesh's kept.
        let (rows, _, _) = pairs(0.001);
        assert_eq!(rows.len(), 25);
        assert_eq!(rows_of(model_side, mesh_side, 0.5, 1.0), &rows[..25]);
    }
}

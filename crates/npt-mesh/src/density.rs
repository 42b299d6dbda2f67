//! Meshes at other vertex densities than they were made with, as meshes from other tools are:
//! denser on one side of the body than the other, or uniformly finer. The benchmark's density rows
//! and the tests build their inputs here.

use super::Mesh;
use crate::random::SplitMix64;
use glam::Vec3;
use std::collections::HashMap;

/// A vertex subset whose density changes across the body: a random plane through the bounding-box
/// centre splits the vertices, every vertex on one side is kept and a `sparse_fraction` of those on
/// the other, and the triangles whose three corners survive are kept. Returns the mesh and, per
/// kept vertex, its index in `mesh` (to take the same subset of a ground truth). Deterministic in
/// `seed`.
pub fn plane_subset(mesh: &Mesh, sparse_fraction: f64, seed: u64) -> (Mesh, Vec<u32>) {
    let mut rng = SplitMix64::new(seed);
    let normal = Vec3::new(
        rng.normal() as f32,
        rng.normal() as f32,
        rng.normal() as f32,
    )
    .try_normalize()
    .unwrap_or(Vec3::X);
    let (lo, hi) = mesh.bounds();
    let centre = (lo + hi) * 0.5;
    let kept: Vec<u32> = (0..mesh.positions.len() as u32)
        .filter(|&i| {
            let dense_side = (mesh.positions[i as usize] - centre).dot(normal) >= 0.0;
            // One draw per vertex either way, so the sparse side's choice does not depend on
            // which vertices fall on the dense side.
            let draw = rng.uniform();
            dense_side || draw < sparse_fraction
        })
        .collect();
    (sub_mesh(mesh, &kept), kept)
}

/// The vertices `kept` (indices into `mesh`, in that order) and the triangles among them.
pub fn sub_mesh(mesh: &Mesh, kept: &[u32]) -> Mesh {
    let mut slot = vec![u32::MAX; mesh.positions.len()];
    for (k, &i) in kept.iter().enumerate() {
        slot[i as usize] = k as u32;
    }
    let triangles = mesh
        .triangles
        .iter()
        .filter_map(|t| {
            let m = t.map(|i| slot.get(i as usize).copied().unwrap_or(u32::MAX));
            m.iter().all(|&k| k != u32::MAX).then_some(m)
        })
        .collect();
    Mesh {
        positions: kept.iter().map(|&i| mesh.positions[i as usize]).collect(),
        triangles,
        normals: None,
        uvs: None,
        surface: Default::default(),
    }
}

/// Midpoint subdivision: the same surface with four triangles for each one and a vertex on every
/// edge (about four times the vertices of a closed mesh). The original vertices keep their indices.
pub fn subdivide(mesh: &Mesh) -> Mesh {
    let mut positions = mesh.positions.clone();
    let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
    let mut triangles = Vec::with_capacity(mesh.triangles.len() * 4);
    let mut edge = |a: u32, b: u32, positions: &mut Vec<Vec3>| {
        *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
            positions.push((positions[a as usize] + positions[b as usize]) * 0.5);
            (positions.len() - 1) as u32
        })
    };
    for &[a, b, c] in &mesh.triangles {
        let (ab, bc, ca) = (
            edge(a, b, &mut positions),
            edge(b, c, &mut positions),
            edge(c, a, &mut positions),
        );
        triangles.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    Mesh {
        positions,
        triangles,
        normals: None,
        uvs: None,
        surface: Default::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: u32) -> Mesh {
        let mut positions = Vec::new();
        let mut triangles = Vec::new();
        for y in 0..n {
            for x in 0..n {
                positions.push(Vec3::new(x as f32, y as f32, ((x * y) % 3) as f32));
            }
        }
        for y in 0..n - 1 {
            for x in 0..n - 1 {
                let i = y * n + x;
                triangles.push([i, i + 1, i + n]);
                triangles.push([i + 1, i + n + 1, i + n]);
            }
        }
        Mesh::new(positions, triangles).unwrap()
    }

    #[test]
    fn plane_subsets_are_dense_on_one_side_and_sparse_on_the_other() {
        let m = grid(40);
        let (sub, kept) = plane_subset(&m, 0.25, 9);
        assert_eq!(sub.positions.len(), kept.len());
        let frac = kept.len() as f64 / m.positions.len() as f64;
        assert!(frac > 0.5 && frac < 0.75, "kept {frac}");
        for (k, &i) in kept.iter().enumerate() {
            assert_eq!(sub.positions[k], m.positions[i as usize]);
        }
        assert!(sub.check().is_ok(), "triangles index the subset");
        assert!(!sub.triangles.is_empty() && sub.triangles.len() < m.triangles.len());
        assert_eq!(plane_subset(&m, 0.25, 9).1, kept, "deterministic");
        assert_ne!(plane_subset(&m, 0.25, 10).1, kept);
    }

    #[test]
    fn subdivision_keeps_the_surface_and_adds_edge_midpoints() {
        let m = grid(5);
        let s = subdivide(&m);
        assert_eq!(s.triangles.len(), 4 * m.triangles.len());
        assert_eq!(&s.positions[..m.positions.len()], &m.positions[..]);
        // 25 vertices, 56 unique edges (16 cells x 3 + 8 on the far sides).
        assert_eq!(s.positions.len(), 25 + 56);
        assert!(s.check().is_ok());
        let (lo, hi) = s.bounds();
        assert_eq!((lo, hi), m.bounds());
    }
}

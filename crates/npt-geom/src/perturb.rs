//! Vertex-order shuffles and pose noise: the evaluation protocol's independent shuffles of both
//! meshes, and the paper's noise experiment (Fig. 12). Shared by `npt eval` and the viewer.

use glam::Vec3;
use npt_mesh::bounds::bbox_diagonal;
use npt_mesh::random::SplitMix64;
use npt_mesh::Mesh;

/// `points` in a new order: `out[new] = points[perm[new]]`.
pub fn permute_points(points: &[Vec3], perm: &[u32]) -> Vec<Vec3> {
    perm.iter().map(|&o| points[o as usize]).collect()
}

/// Triangles of a mesh whose points were put in the order `perm` ([`permute_points`]): each
/// corner renamed to its point's new index.
pub fn permute_triangles(triangles: &[[u32; 3]], perm: &[u32]) -> Vec<[u32; 3]> {
    let mut inverse = vec![0u32; perm.len()];
    for (new, &old) in perm.iter().enumerate() {
        inverse[old as usize] = new as u32;
    }
    triangles
        .iter()
        .map(|t| t.map(|i| inverse[i as usize]))
        .collect()
}

/// Undoes [`permute_points`]: `out[perm[new]] = points[new]`.
pub fn unpermute_points(points: &[Vec3], perm: &[u32]) -> Vec<Vec3> {
    let mut out = vec![Vec3::ZERO; points.len()];
    for (new, &old) in perm.iter().enumerate() {
        out[old as usize] = points[new];
    }
    out
}

/// `mesh` with its vertices reordered by `perm` (`perm[new] = old`) and its faces remapped: the
/// surface is unchanged, only the order the network sees differs.
pub fn permute_mesh(mesh: &Mesh, perm: &[u32]) -> Mesh {
    Mesh {
        positions: permute_points(&mesh.positions, perm),
        triangles: permute_triangles(&mesh.triangles, perm),
        normals: mesh.normals.as_ref().map(|n| permute_points(n, perm)),
        uvs: mesh
            .uvs
            .as_ref()
            .map(|uv| perm.iter().map(|&o| uv[o as usize]).collect()),
        // Materials refer to triangles, whose order is unchanged.
        surface: mesh.surface.clone(),
    }
}

/// `n` standard-normal 3-vectors drawn from `rng` (x, y, z per vertex, in order).
pub fn normal_field(rng: &mut SplitMix64, n: usize) -> Vec<Vec3> {
    (0..n)
        .map(|_| {
            Vec3::new(
                rng.normal() as f32,
                rng.normal() as f32,
                rng.normal() as f32,
            )
        })
        .collect()
}

/// `points` plus Gaussian noise of standard deviation `fraction` of their bounding-box diagonal,
/// `field` giving the standard-normal offsets (repeated if shorter than `points`).
pub fn add_noise(points: &[Vec3], field: &[Vec3], fraction: f32) -> Vec<Vec3> {
    let sigma = bbox_diagonal(points) * fraction;
    points
        .iter()
        .zip(field.iter().cycle())
        .map(|(&p, &n)| p + n * sigma)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permuted_mesh_has_the_same_faces_in_space() {
        let mut m = Mesh::new(
            vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
            vec![[0, 1, 2], [0, 2, 3]],
        )
        .expect("valid quad");
        m.normals = Some(vec![Vec3::Z; 4]);
        let perm = SplitMix64::new(7).permutation(4);
        let p = permute_mesh(&m, &perm);
        let faces = |m: &Mesh| {
            let mut f: Vec<Vec<[i32; 3]>> = m
                .triangles
                .iter()
                .map(|t| {
                    let mut c: Vec<[i32; 3]> = t
                        .iter()
                        .map(|&i| (m.positions[i as usize] * 10.0).as_ivec3().to_array())
                        .collect();
                    c.sort();
                    c
                })
                .collect();
            f.sort();
            f
        };
        assert_eq!(faces(&m), faces(&p));
        assert_eq!(p.positions, permute_points(&m.positions, &perm));
        p.check().expect("still valid");
    }

    #[test]
    fn noise_is_relative_to_the_diagonal_and_zero_at_zero() {
        let pts: Vec<Vec3> = (0..2000).map(|i| Vec3::splat(i as f32 / 1999.0)).collect();
        let field = normal_field(&mut SplitMix64::new(1), pts.len());
        assert_eq!(add_noise(&pts, &field, 0.0), pts);
        let noisy = add_noise(&pts, &field, 0.01);
        let sigma = 3f32.sqrt() / 100.0;
        let var: f32 = noisy
            .iter()
            .zip(&pts)
            .map(|(a, b)| (*a - *b).length_squared())
            .sum::<f32>()
            / (3 * pts.len()) as f32;
        assert!((var.sqrt() / sigma - 1.0).abs() < 0.1, "{}", var.sqrt());
    }

    #[test]
    fn unpermute_undoes_permute_and_noise_scales_with_the_diagonal() {
        let pts: Vec<Vec3> = (0..7).map(|i| Vec3::new(i as f32, 0.0, 0.0)).collect();
        let perm = SplitMix64::new(3).permutation(pts.len());
        let shuffled = permute_points(&pts, &perm);
        assert_ne!(shuffled, pts);
        assert_eq!(unpermute_points(&shuffled, &perm), pts);
        let field = vec![Vec3::X];
        let noisy = add_noise(&pts, &field, 0.5);
        // Diagonal 6: every point moves by 3 along x.
        assert!(noisy
            .iter()
            .zip(&pts)
            .all(|(a, b)| (a.x - b.x - 3.0).abs() < 1e-6));
    }
}

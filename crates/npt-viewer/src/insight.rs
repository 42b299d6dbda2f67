//! The paper's experiments, live: vertex-index colours (Fig. 8), vertex-order shuffles, pose noise
//! (Fig. 12) and the per-vertex error against a known ground truth.

use glam::Vec3;
use npt_core::normalize::bbox_diagonal;
use npt_core::resample::SplitMix64;
use npt_core::Mesh;

/// A random vertex order for a mesh: `perm[new] = old`.
pub fn permutation(n: usize, seed: u64) -> Vec<u32> {
    SplitMix64::new(seed).permutation(n)
}

/// Reorders `mesh`'s vertices by `perm` (`perm[new] = old`) and remaps the faces, so the surface is
/// unchanged and only the order the network sees differs.
pub fn permute_mesh(mesh: &Mesh, perm: &[u32]) -> Mesh {
    let mut inverse = vec![0u32; perm.len()];
    for (new, &old) in perm.iter().enumerate() {
        inverse[old as usize] = new as u32;
    }
    let pick3 = |v: &Vec<Vec3>| perm.iter().map(|&o| v[o as usize]).collect::<Vec<_>>();
    Mesh {
        positions: pick3(&mesh.positions),
        triangles: mesh
            .triangles
            .iter()
            .map(|t| t.map(|i| inverse[i as usize]))
            .collect(),
        normals: mesh.normals.as_ref().map(pick3),
        uvs: mesh
            .uvs
            .as_ref()
            .map(|uv| perm.iter().map(|&o| uv[o as usize]).collect()),
        // Materials refer to triangles, whose order is unchanged.
        surface: mesh.surface.clone(),
    }
}

/// Positions reordered by `perm` (`perm[new] = old`).
pub fn permute_points(points: &[Vec3], perm: &[u32]) -> Vec<Vec3> {
    perm.iter().map(|&o| points[o as usize]).collect()
}

/// One fixed standard-normal offset per vertex. The slider scales this field, so moving it shows a
/// growing amount of the same noise rather than new noise every frame.
pub fn noise_field(n: usize, seed: u64) -> Vec<Vec3> {
    let mut rng = SplitMix64::new(seed);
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

/// `points` with Gaussian noise of standard deviation `percent`% of the bounding-box diagonal.
pub fn add_noise(points: &[Vec3], field: &[Vec3], percent: f32) -> Vec<Vec3> {
    let sigma = bbox_diagonal(points) * percent / 100.0;
    points
        .iter()
        .zip(field.iter().cycle())
        .map(|(&p, &n)| p + n * sigma)
        .collect()
}

/// Per-vertex distance between `pred` and `gt` after centring both on their bounding-box centres,
/// the same alignment PMD uses. `None` when the vertex counts differ.
pub fn vertex_errors(pred: &[Vec3], gt: &[Vec3]) -> Option<Vec<f32>> {
    if pred.len() != gt.len() || pred.is_empty() {
        return None;
    }
    let (p, _) = npt_core::normalize::centered(pred);
    let (g, _) = npt_core::normalize::centered(gt);
    Some(p.iter().zip(&g).map(|(a, b)| (*a - *b).length()).collect())
}

/// Rainbow by vertex index (the paper's Fig. 8): neighbouring indices get neighbouring hues.
pub fn index_colors(n: usize) -> Vec<[f32; 3]> {
    let denom = n.max(2) as f32 - 1.0;
    (0..n).map(|i| hue(0.85 * i as f32 / denom)).collect()
}

/// A fully saturated hue, `t` in [0, 1], as linear RGB.
fn hue(t: f32) -> [f32; 3] {
    let h = t.fract() * 6.0;
    let x = 1.0 - (h % 2.0 - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    [r, g, b].map(srgb_to_linear)
}

/// Heat-map colour for `t` in [0, 1]: dark blue (no error) through green and yellow to red.
pub fn heat(t: f32) -> [f32; 3] {
    const STOPS: [[f32; 3]; 5] = [
        [0.16, 0.20, 0.55],
        [0.10, 0.60, 0.80],
        [0.35, 0.80, 0.30],
        [0.98, 0.85, 0.20],
        [0.85, 0.12, 0.10],
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        1.0
    };
    let x = t * (STOPS.len() - 1) as f32;
    let i = (x as usize).min(STOPS.len() - 2);
    let f = x - i as f32;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    [0, 1, 2].map(|k| srgb_to_linear(a[k] + (b[k] - a[k]) * f))
}

pub fn heat_colors(errors: &[f32], max: f32) -> Vec<[f32; 3]> {
    let inv = if max > 0.0 { 1.0 / max } else { 0.0 };
    errors.iter().map(|&e| heat(e * inv)).collect()
}

/// The colour scale of the heat map: the 95th percentile, so a few bad vertices do not wash out
/// the rest.
pub fn error_scale(errors: &[f32]) -> f32 {
    let mut v: Vec<f32> = errors.iter().copied().filter(|e| e.is_finite()).collect();
    if v.is_empty() {
        return 0.0;
    }
    let k = ((v.len() - 1) as f32 * 0.95) as usize;
    let (_, kth, _) = v.select_nth_unstable_by(k, f32::total_cmp);
    *kth
}

pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> Mesh {
        let mut m = Mesh::new(
            vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
            vec![[0, 1, 2], [0, 2, 3]],
        )
        .expect("valid quad");
        m.normals = Some(vec![Vec3::Z; 4]);
        m
    }

    #[test]
    fn permuted_mesh_has_the_same_faces_in_space() {
        let m = quad();
        let perm = permutation(4, 7);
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
        let field = noise_field(pts.len(), 1);
        assert_eq!(add_noise(&pts, &field, 0.0), pts);
        let noisy = add_noise(&pts, &field, 1.0);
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
    fn errors_ignore_translation_and_need_equal_counts() {
        let a = vec![Vec3::ZERO, Vec3::X, Vec3::Y];
        let b: Vec<Vec3> = a.iter().map(|p| *p + Vec3::splat(3.0)).collect();
        let e = vertex_errors(&a, &b).expect("same count");
        assert!(e.iter().all(|&x| x < 1e-6));
        assert!(vertex_errors(&a, &b[..2]).is_none());
    }

    #[test]
    fn colour_ramps_stay_in_range() {
        for c in index_colors(100)
            .into_iter()
            .chain((0..=10).map(|i| heat(i as f32 / 10.0)))
        {
            assert!(c.iter().all(|&x| (0.0..=1.0).contains(&x)), "{c:?}");
        }
        assert_eq!(heat(f32::NAN), heat(1.0));
        assert!((error_scale(&(0..101).map(|i| i as f32).collect::<Vec<_>>()) - 95.0).abs() < 1e-6);
    }
}

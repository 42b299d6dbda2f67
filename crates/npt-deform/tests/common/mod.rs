//! Procedural test meshes: a subdivided icosphere whose vertices are displaced by smooth,
//! deterministic bumps, so that different "identities" share one connectivity.

#![allow(dead_code)]

use std::collections::HashMap;

use glam::{DMat3, DVec3, Vec3};

pub struct Sphere {
    pub triangles: Vec<[u32; 3]>,
    /// Unit-sphere directions of the vertices.
    pub dirs: Vec<DVec3>,
}

/// Icosphere with `levels` 1-to-4 subdivisions (3 levels: 642 vertices, 1280 triangles).
pub fn icosphere(levels: u32) -> Sphere {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut dirs: Vec<DVec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| DVec3::new(x, y, z).normalize())
    .collect();
    let mut triangles: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut midpoint = |a: u32, b: u32, dirs: &mut Vec<DVec3>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                dirs.push((dirs[a as usize] + dirs[b as usize]).normalize());
                (dirs.len() - 1) as u32
            })
        };
        let mut next = Vec::with_capacity(triangles.len() * 4);
        for [a, b, c] in triangles {
            let ab = midpoint(a, b, &mut dirs);
            let bc = midpoint(b, c, &mut dirs);
            let ca = midpoint(c, a, &mut dirs);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        triangles = next;
    }
    Sphere { triangles, dirs }
}

impl Sphere {
    /// One "identity": an ellipsoid with radii `radii`, bumped by smooth waves seeded by `seed`.
    pub fn shape(&self, radii: DVec3, seed: f64) -> Vec<Vec3> {
        self.dirs
            .iter()
            .map(|&d| {
                let bump = 1.0
                    + 0.08 * (3.0 * d.x + seed).sin() * (2.0 * d.y - seed).cos()
                    + 0.05 * (5.0 * d.z + 2.0 * seed).sin();
                (d * radii * bump).as_vec3()
            })
            .collect()
    }
}

/// A non-uniform scale, a shear and a rotation, composed.
pub fn affine() -> DMat3 {
    let scale = DMat3::from_diagonal(DVec3::new(1.7, 0.6, 1.2));
    let shear = DMat3::from_cols(
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(0.4, 1.0, 0.0),
        DVec3::new(-0.3, 0.25, 1.0),
    );
    let rotation = DMat3::from_axis_angle(DVec3::new(1.0, 2.0, -0.5).normalize(), 1.1);
    rotation * shear * scale
}

pub fn apply(m: DMat3, t: DVec3, points: &[Vec3]) -> Vec<Vec3> {
    points
        .iter()
        .map(|p| (m * p.as_dvec3() + t).as_vec3())
        .collect()
}

/// A non-rigid deformation: a twist about y that grows with height, plus a bend.
pub fn twist(points: &[Vec3]) -> Vec<Vec3> {
    points
        .iter()
        .map(|p| {
            let p = p.as_dvec3();
            let r = DMat3::from_rotation_y(1.2 * p.y);
            (r * p + DVec3::new(0.3 * p.y * p.y, 0.0, 0.0)).as_vec3()
        })
        .collect()
}

/// Largest coordinate difference once both point sets are moved to their centroids.
pub fn max_diff_up_to_translation(a: &[Vec3], b: &[Vec3]) -> f64 {
    assert_eq!(a.len(), b.len());
    let centroid = |p: &[Vec3]| p.iter().map(|v| v.as_dvec3()).sum::<DVec3>() / p.len() as f64;
    let (ca, cb) = (centroid(a), centroid(b));
    a.iter()
        .zip(b)
        .map(|(x, y)| {
            ((x.as_dvec3() - ca) - (y.as_dvec3() - cb))
                .abs()
                .max_element()
        })
        .fold(0.0, f64::max)
}

/// A rotation and a uniform scale: the maps that Sumner's normal construction commutes with.
pub fn similarity() -> DMat3 {
    DMat3::from_axis_angle(DVec3::new(-0.3, 1.0, 0.8).normalize(), 2.3) * 1.6
}

/// A flat n×n grid in the z = 0 plane, split into triangles.
pub fn grid_triangles(n: u32) -> Vec<[u32; 3]> {
    let mut triangles = Vec::new();
    for i in 0..n - 1 {
        for j in 0..n - 1 {
            let v = i * n + j;
            triangles.push([v, v + 1, v + n]);
            triangles.push([v + 1, v + n + 1, v + n]);
        }
    }
    triangles
}

/// Grid vertices of a flat n×n grid, warped within the plane by smooth waves seeded by `seed`.
pub fn grid_points(n: u32, seed: f64) -> Vec<Vec3> {
    let mut points = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let (x, y) = (j as f64 / (n - 1) as f64, i as f64 / (n - 1) as f64);
            let dx = 0.02 * (7.0 * y + seed).sin();
            let dy = 0.02 * (5.0 * x - seed).cos();
            points.push(DVec3::new(1.5 * x + 0.3 * y + dx, y + dy, 0.0).as_vec3());
        }
    }
    points
}

/// Largest coordinate difference, translation included.
pub fn max_diff(a: &[Vec3], b: &[Vec3]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x.as_dvec3() - y.as_dvec3()).abs().max_element())
        .fold(0.0, f64::max)
}

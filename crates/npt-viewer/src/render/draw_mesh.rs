//! What one viewport draws, prepared on the CPU: interleaved vertices, faces, edges, ground grid.

use crate::camera::{UpAxis, UpAxisExt};
use bytemuck::{Pod, Zeroable};
use glam::Vec3;
use npt_geom::metrics::unique_edges;
use npt_mesh::Mesh;
use std::sync::atomic::{AtomicU64, Ordering};

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct MeshVertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
    pub color: [f32; 3],
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct LineVertex {
    pub position: [f32; 3],
    /// Linear colour and opacity.
    pub color: [f32; 4],
    /// 1 when the line is pulled towards the eye (a wireframe over its own surface), 0 otherwise.
    pub lift: f32,
}

/// Translucent: a body has ~40k edges, which drawn opaque would hide the shading.
const WIRE_COLOR: [f32; 4] = [0.0, 0.0, 0.0, 0.35];

/// A mesh ready for upload. `version` changes whenever the contents do, so the GPU side re-uploads
/// only then.
#[derive(Debug)]
pub struct DrawMesh {
    pub version: u64,
    pub vertices: Vec<MeshVertex>,
    pub indices: Vec<u32>,
    /// Wireframe as a line list; empty unless asked for (it costs a sort of all edges).
    pub wire: Vec<LineVertex>,
    pub grid: Vec<LineVertex>,
    pub center: Vec3,
    pub half_extent: Vec3,
}

fn next_version() -> u64 {
    static NEXT: AtomicU64 = AtomicU64::new(1);
    NEXT.fetch_add(1, Ordering::Relaxed)
}

impl DrawMesh {
    /// `colors` are per-vertex linear RGB; `None` draws the viewport's base colour.
    pub fn new(mesh: &Mesh, colors: Option<&[[f32; 3]]>, wireframe: bool, up: UpAxis) -> Self {
        let normals = mesh.compute_normals();
        let vertices = mesh
            .positions
            .iter()
            .zip(&normals)
            .enumerate()
            .map(|(i, (p, n))| MeshVertex {
                position: p.to_array(),
                normal: n.to_array(),
                color: colors
                    .and_then(|c| c.get(i).copied())
                    .unwrap_or([1.0, 1.0, 1.0]),
            })
            .collect();
        let indices = mesh.triangles.iter().flatten().copied().collect();
        let wire = if wireframe {
            // The same edge list the metrics use (degenerate edges left out).
            unique_edges(&mesh.triangles, mesh.positions.len())
                .into_iter()
                .flatten()
                .map(|i| LineVertex {
                    position: mesh.positions[i as usize].to_array(),
                    color: WIRE_COLOR,
                    lift: 1.0,
                })
                .collect()
        } else {
            Vec::new()
        };
        let (lo, hi) = mesh.bounds();
        let center = (lo + hi) * 0.5;
        let half_extent = (hi - lo) * 0.5;
        let grid = ground_grid(center, half_extent, up);
        Self {
            version: next_version(),
            vertices,
            indices,
            wire,
            grid,
            center,
            half_extent,
        }
    }
}

/// A square grid on the floor under the mesh (the plane through its lowest point, normal to up),
/// with a spacing of a round number (1, 2 or 5 times a power of ten) near a tenth of the mesh size.
fn ground_grid(center: Vec3, half: Vec3, up: UpAxis) -> Vec<LineVertex> {
    let size = half.max_element().max(1e-6) * 2.0;
    let spacing = nice_step(size / 8.0);
    let (u, v, w) = match up {
        UpAxis::Y => (Vec3::X, Vec3::Z, Vec3::Y),
        UpAxis::Z => (Vec3::X, Vec3::Y, Vec3::Z),
    };
    let floor = up.height(center - half);
    let n = ((size * 0.9 / spacing).ceil() as i32).clamp(2, 60);
    // Lines on multiples of the spacing, so the grid does not slide when the mesh moves a little.
    let cu = (center.dot(u) / spacing).round() * spacing;
    let cv = (center.dot(v) / spacing).round() * spacing;
    let extent = n as f32 * spacing;
    let at = |a: f32, b: f32| (u * a + v * b + w * floor).to_array();
    let mut lines = Vec::with_capacity(8 * n as usize + 4);
    for k in -n..=n {
        let t = k as f32 * spacing;
        let c = if k == 0 {
            [0.30, 0.30, 0.33, 1.0]
        } else {
            [0.13, 0.13, 0.15, 1.0]
        };
        for (p, q) in [
            (at(cu + t, cv - extent), at(cu + t, cv + extent)),
            (at(cu - extent, cv + t), at(cu + extent, cv + t)),
        ] {
            for position in [p, q] {
                lines.push(LineVertex {
                    position,
                    color: c,
                    lift: 0.0,
                });
            }
        }
    }
    lines
}

fn nice_step(x: f32) -> f32 {
    let p = 10f32.powf(x.max(1e-9).log10().floor());
    let m = x / p;
    p * if m < 1.5 {
        1.0
    } else if m < 3.5 {
        2.0
    } else if m < 7.5 {
        5.0
    } else {
        10.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wireframe_draws_each_edge_once_and_skips_degenerate_ones() {
        let m = Mesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z],
            // Two triangles sharing edge 0-2 and a degenerate one (corner 1 twice).
            triangles: vec![[0, 1, 2], [0, 2, 3], [1, 1, 3]],
            ..Mesh::default()
        };
        let d = DrawMesh::new(&m, None, true, UpAxis::Z);
        let at = |i: usize| m.positions[i].to_array();
        let wire: Vec<[f32; 3]> = d.wire.iter().map(|l| l.position).collect();
        // 0-1, 0-2, 0-3, 1-2, 1-3 (from the degenerate face's valid side), 2-3.
        let expected: Vec<[f32; 3]> = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
            .into_iter()
            .flat_map(|(a, b)| [at(a), at(b)])
            .collect();
        assert_eq!(wire, expected);
    }

    #[test]
    fn grid_spacing_is_round() {
        assert_eq!(nice_step(0.23), 0.2);
        assert_eq!(nice_step(0.9), 1.0);
        assert!((nice_step(0.06) - 0.05).abs() < 1e-6);
    }

    #[test]
    fn draw_mesh_matches_the_mesh() {
        let m = Mesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 0.0, 2.0)],
            triangles: vec![[0, 1, 2]],
            ..Mesh::default()
        };
        let d = DrawMesh::new(&m, None, true, UpAxis::Z);
        assert_eq!(d.vertices.len(), 3);
        assert_eq!(d.indices, vec![0, 1, 2]);
        assert_eq!(d.wire.len(), 6);
        assert!(d.grid.iter().all(|l| l.position[2] == 0.0));
        assert_eq!(d.center, Vec3::new(0.5, 0.0, 1.0));
        let d2 = DrawMesh::new(&m, None, false, UpAxis::Z);
        assert_ne!(d.version, d2.version);
        assert!(d2.wire.is_empty());
    }
}

//! The identity's surface as the refinement and the rotation transfer see it: welded (seams
//! closed, so a solve cannot open them), its unique edges, and the density-invariant weight of a
//! data term.

use glam::{DQuat, DVec3, Vec3};
use npt_geom::metrics::unique_edges;
use npt_mesh::Welded;

use crate::error::{DeformError, Input};
use crate::factor::{Method, SpdSystem};

pub(crate) struct Surface {
    pub welded: Welded,
    /// The identity, welded.
    pub rest: Vec<DVec3>,
    pub edges: Vec<[u32; 2]>,
    mean_edge: f64,
    /// The square root of the surface area: a size of the body that its pose does not change.
    size: f64,
}

impl Surface {
    pub fn new(identity: &[Vec3], triangles: &[[u32; 3]]) -> Result<Self, DeformError> {
        if let Some(vertex) = identity.iter().position(|p| !p.is_finite()) {
            return Err(DeformError::NonFinite {
                input: Input::Identity,
                vertex,
            });
        }
        let welded = Welded::new(identity);
        let rest: Vec<DVec3> = welded.points.iter().map(|p| p.as_dvec3()).collect();
        let n = rest.len() as u32;
        // Corners outside the identity map to `n`, which `unique_edges` leaves out.
        let on_welded: Vec<[u32; 3]> = triangles
            .iter()
            .map(|t| t.map(|i| welded.map.get(i as usize).copied().unwrap_or(n)))
            .collect();
        let edges = unique_edges(&on_welded, rest.len());
        if edges.is_empty() {
            return Err(DeformError::NoTriangles);
        }
        let mean_edge = edges
            .iter()
            .map(|&[a, b]| rest[a as usize].distance(rest[b as usize]))
            .sum::<f64>()
            / edges.len() as f64;
        let area: f64 = on_welded
            .iter()
            .filter_map(|t| {
                let [a, b, c] = t.map(|i| rest.get(i as usize).copied());
                Some(0.5 * (b? - a?).cross(c? - a?).length())
            })
            .sum();
        Ok(Self {
            welded,
            rest,
            edges,
            mean_edge,
            size: area.sqrt().max(f64::MIN_POSITIVE),
        })
    }

    pub fn len(&self) -> usize {
        self.rest.len()
    }

    /// The data term's weight for `smoothing`, a fraction of the square root of the surface
    /// area: (mean edge length / that length)^2, about the Laplacian's eigenvalue for a shape
    /// detail of that length, so the same `smoothing` means the same length on any mesh density.
    pub fn lambda(&self, smoothing: f64) -> Result<f64, DeformError> {
        if !(smoothing.is_finite() && smoothing > 0.0) {
            return Err(DeformError::Smoothing(smoothing));
        }
        Ok((self.mean_edge / (smoothing * self.size))
            .powi(2)
            .max(1e-12))
    }

    /// Vertex degrees (the graph Laplacian's diagonal).
    pub fn degrees(&self) -> Vec<f64> {
        let mut degree = vec![0.0; self.len()];
        for &[a, b] in &self.edges {
            degree[a as usize] += 1.0;
            degree[b as usize] += 1.0;
        }
        degree
    }

    /// `L + lambda I`, factored.
    pub fn system(&self, lambda: f64) -> Result<SpdSystem, DeformError> {
        Ok(SpdSystem::laplacian(
            self.len(),
            &self.edges,
            &vec![lambda; self.len()],
            Method::default(),
        )?)
    }

    /// Per-vertex points in the identity's vertex order, checked and welded: copies of a welded
    /// vertex get the mean of their points.
    pub fn weld_points(&self, points: &[Vec3], input: Input) -> Result<Vec<DVec3>, DeformError> {
        self.check_len(points.len(), input)?;
        if let Some(vertex) = points.iter().position(|p| !p.is_finite()) {
            return Err(DeformError::NonFinite { input, vertex });
        }
        let mut sum = vec![DVec3::ZERO; self.len()];
        let mut count = vec![0u32; self.len()];
        for (&w, p) in self.welded.map.iter().zip(points) {
            sum[w as usize] += p.as_dvec3();
            count[w as usize] += 1;
        }
        for (s, &c) in sum.iter_mut().zip(&count) {
            *s /= f64::from(c.max(1));
        }
        Ok(sum)
    }

    pub fn check_len(&self, got: usize, input: Input) -> Result<(), DeformError> {
        let expected = self.welded.map.len();
        if got == expected {
            Ok(())
        } else {
            Err(DeformError::VertexCount {
                input,
                got,
                expected,
            })
        }
    }

    /// Welded points back in the identity's vertex order.
    pub fn unweld(&self, x: &[DVec3]) -> Vec<Vec3> {
        self.welded
            .map
            .iter()
            .map(|&w| x[w as usize].as_vec3())
            .collect()
    }

    /// Adds, per vertex, the edge term's share of the right-hand side: sum over its edges of the
    /// rest edge turned by the mean of the two ends' rotations.
    pub fn add_turned_edges(&self, turns: &[DQuat], b: &mut [DVec3]) {
        for &[i, j] in &self.edges {
            let (i, j) = (i as usize, j as usize);
            let dp = self.rest[i] - self.rest[j];
            let g = 0.5 * (turns[i] * dp + turns[j] * dp);
            b[i] += g;
            b[j] -= g;
        }
    }
}

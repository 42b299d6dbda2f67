//! Deformation Transfer (Sumner & Popović, "Deformation Transfer for Triangle Meshes", SIGGRAPH
//! 2004) for meshes that share connectivity, the classical baseline of the pose-transfer
//! benchmark.
//!
//! Given a source mesh in a reference pose (S0) and deformed (S1), and a target mesh in the
//! reference pose (T0) with the same triangles, it finds the target deformed (T1) whose
//! per-triangle affine maps are as close as possible to the source's.
//!
//! ```no_run
//! # fn demo(tris: &[[u32; 3]], s0: &[glam::Vec3], s1: &[glam::Vec3], t0: &[glam::Vec3])
//! # -> Result<(), npt_deform::DtError> {
//! // Factor once per target reference mesh ...
//! let dt = npt_deform::DeformationTransfer::new(tris, t0)?;
//! // ... and reuse the factorization for any number of source pairs.
//! let t1: Vec<glam::Vec3> = dt.transfer(s0, s1)?;
//! # Ok(()) }
//! ```
//!
//! # Formulation
//!
//! For source triangle j, Sumner's fourth vertex `v4 = v1 + n / sqrt(|n|)` with
//! `n = (v2 - v1) × (v3 - v1)` gives the 3×3 frame `V = [v2 - v1, v3 - v1, v4 - v1]`, and the
//! source deformation gradient is `Q_j = V(S1) · V(S0)⁻¹`. The energy is Sumner's unweighted
//! `Σ_j ‖T_j − Q_j‖²_F`, where `T_j` is the target triangle's affine map written in terms of the
//! unknown deformed target vertices and a free per-triangle fourth vertex.
//!
//! The target's fourth vertices are eliminated in closed form (as in Botsch et al. 2006): each one
//! only appears in its own triangle's term, and its optimum makes that term's normal component
//! vanish. What remains is `Σ_j ‖G_j X − Q_j‖²` with `G_j` the (constant) gradient operator of the
//! piecewise-linear hat functions on the T0 triangle, so the three coordinates decouple and share
//! one matrix. This is *exactly* Sumner's minimiser, with only the vertex positions as unknowns.
//! The normal equations `Gᵀ G X = Gᵀ Q` (`GᵀG` is a cotangent-style Laplacian of T0) are solved
//! with the crate's shared sparse Cholesky ([`SpdSystem`]), with X's three columns as three
//! right-hand sides. `GᵀG` depends
//! only on T0 and the triangles, so [`DeformationTransfer::new`] factors it once and
//! [`DeformationTransfer::transfer`] costs one right-hand-side assembly and two triangular solves.
//!
//! Exactness: `Q_j` maps the S0 normal to the S1 triangle's normal, not to `M·normal`, so an
//! affine `S1 = M·S0 + t` gives `Q_j = M` only for similarities (rotation, uniform scale). A
//! general affine map (non-uniform scale, shear) is therefore reproduced exactly only when each
//! T0 triangle lies parallel to its S0 triangle (coplanar meshes, scaled copies); onto a
//! differently curved target it is approximate. Any deformation is reproduced exactly when
//! T0 = S0.
//!
//! # Translation null space
//!
//! The energy is blind to a translation of each connected component (the kit's body mesh has
//! four: the body, a 226-vertex part and two 72-vertex eyes). One vertex per component (its lowest index) is softly pinned
//! by adding a weight to its diagonal; since a translation can always satisfy that single
//! equation, the pin changes nothing but the translation, and the factorisation becomes positive
//! definite.
//!
//! After solving, each component is translated so that its vertices best match, in the least
//! squares sense, the per-vertex prediction `S1_v + Q̄_v (T0_v − S0_v)`, with `Q̄_v` the mean
//! source deformation gradient of the triangles at v (the identity for a vertex no triangle
//! uses). In words: every vertex follows its source vertex, plus the identity offset carried
//! along by the local deformation. This keeps separate components (eyes in a head) where the
//! source puts them, returns T0 itself for the identity deformation and S1 itself when T0 = S0,
//! and reproduces `M·T0 + t` exactly for a similarity `S1 = M·S0 + t`. (The benchmark centres
//! meshes on their bounding-box centres before measuring, so for a single component this choice
//! does not affect the metric; for several, it sets their relative placement.)
//!
//! # Degenerate triangles
//!
//! A triangle is degenerate in a mesh when its quality `2√3·|n| / (|e1|² + |e2|² + |e3|²)`
//! (1 for an equilateral triangle, 0 for zero area or a repeated index) is at most
//! [`Options::tolerance`]. Degeneracy matters in T0 (no gradient operator) and in S0 (no
//! inverse frame); a triangle that collapses in S1 is a valid deformation and is kept (its
//! fourth vertex then coincides with v1).
//!
//! With the default [`Degenerate::Error`], [`DeformationTransfer::new`] fails with
//! [`DtError::Degenerate`] naming the first degenerate T0 triangle, and `transfer` likewise for
//! S0. With [`Degenerate::Skip`], those triangles are dropped from the energy: T0's are listed
//! by [`DeformationTransfer::skipped_target`]; when S0 has degenerate triangles the system is
//! re-factored without them for that call (as slow as `new`), and they are reported by
//! [`DeformationTransfer::transfer_detailed`].
//!
//! Sumner's energy trusts every source triangle equally, so a near-degenerate S0 triangle that S1
//! inflates yields a huge `Q_j` that distorts the whole target. Posed skinned meshes have such
//! slivers; `Options::skip(SLIVER_TOLERANCE)` drops them (see [`SLIVER_TOLERANCE`]).

pub use crate::error::{DtError, MeshRole};

use crate::factor::{Method, SpdSystem};
use faer::sparse::Triplet;
use glam::{DMat3, DVec3, Vec3};

/// The quality threshold under which a triangle counts as degenerate, by default. A sliver of this
/// quality has a height about a millionth of its longest edge, below what f32 inputs resolve
/// reliably.
pub const DEFAULT_TOLERANCE: f64 = 1e-6;

/// What to do with degenerate triangles (see the module docs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Degenerate {
    /// Fail with [`DtError::Degenerate`] naming the triangle.
    #[default]
    Error,
    /// Drop the triangle from the energy and report it.
    Skip,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    pub degenerate: Degenerate,
    /// Quality at or below which a triangle is degenerate, in (0, 1).
    pub tolerance: f64,
}

/// A quality threshold for [`Options::skip`] that drops the slivers which linear blend skinning
/// makes of some triangles in some poses: on the body kit, one S0 triangle of quality 0.0015 that
/// S1 inflates 1000-fold otherwise drags the whole target (PMD 0.39 instead of 8e-5).
pub const SLIVER_TOLERANCE: f64 = 1e-2;

impl Options {
    /// Skip the triangles of quality at most `tolerance` in T0 or S0 (see [`SLIVER_TOLERANCE`]).
    pub fn skip(tolerance: f64) -> Self {
        Self {
            degenerate: Degenerate::Skip,
            tolerance,
        }
    }
}

impl Default for Options {
    fn default() -> Self {
        Self {
            degenerate: Degenerate::Error,
            tolerance: DEFAULT_TOLERANCE,
        }
    }
}

/// The result of [`DeformationTransfer::transfer_detailed`].
#[derive(Debug, Clone)]
pub struct Transferred {
    /// T1, the deformed target.
    pub positions: Vec<Vec3>,
    /// Triangles skipped because they are degenerate in S0 (only with [`Degenerate::Skip`]);
    /// T0's skipped triangles are not repeated here.
    pub skipped_source: Vec<usize>,
}

/// Deformation transfer onto one target reference mesh, factored once.
#[derive(Debug, Clone)]
pub struct DeformationTransfer {
    triangles: Vec<[u32; 3]>,
    t0: Vec<DVec3>,
    options: Options,
    skipped_target: Vec<usize>,
    system: System,
}

/// The factored normal equations for one set of used triangles.
#[derive(Debug, Clone)]
struct System {
    /// Indices of the triangles in the energy, and their vertices.
    used: Vec<usize>,
    tris: Vec<[u32; 3]>,
    /// Per used triangle, the T0 gradients of its three corners' hat functions.
    grads: Vec<[DVec3; 3]>,
    /// Connected component of each vertex (over the used triangles).
    component: Vec<u32>,
    components: usize,
    /// `GᵀG` plus the pins, factored.
    system: SpdSystem,
}

impl DeformationTransfer {
    /// Factors the system for target reference `t0` with the default [`Options`].
    pub fn new(triangles: &[[u32; 3]], t0: &[Vec3]) -> Result<Self, DtError> {
        Self::with_options(triangles, t0, Options::default())
    }

    pub fn with_options(
        triangles: &[[u32; 3]],
        t0: &[Vec3],
        options: Options,
    ) -> Result<Self, DtError> {
        // Zero is excluded so that a "non-degenerate" triangle always has a finite gradient.
        if !(options.tolerance > 0.0 && options.tolerance < 1.0) {
            return Err(DtError::InvalidTolerance(options.tolerance));
        }
        if triangles.is_empty() {
            return Err(DtError::NoTriangles);
        }
        if t0.is_empty() {
            return Err(DtError::NoVertices);
        }
        let n = t0.len();
        for (triangle, tri) in triangles.iter().enumerate() {
            if let Some(&index) = tri.iter().find(|&&i| i as usize >= n) {
                return Err(DtError::IndexOutOfRange {
                    triangle,
                    index,
                    vertex_count: n,
                });
            }
        }
        let t0 = to_f64(t0, MeshRole::TargetReference)?;

        let mut skip = vec![false; triangles.len()];
        let mut skipped_target = Vec::new();
        for (j, tri) in triangles.iter().enumerate() {
            let q = quality(corners(&t0, tri));
            if q <= options.tolerance {
                match options.degenerate {
                    Degenerate::Error => {
                        return Err(DtError::Degenerate {
                            mesh: MeshRole::TargetReference,
                            triangle: j,
                            quality: q,
                            tolerance: options.tolerance,
                        })
                    }
                    Degenerate::Skip => {
                        skip[j] = true;
                        skipped_target.push(j);
                    }
                }
            }
        }
        let system = System::factor(triangles, &t0, &skip)?;
        Ok(Self {
            triangles: triangles.to_vec(),
            t0,
            options,
            skipped_target,
            system,
        })
    }

    pub fn vertex_count(&self) -> usize {
        self.t0.len()
    }

    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// Triangles left out because they are degenerate in T0 (only with [`Degenerate::Skip`]).
    pub fn skipped_target(&self) -> &[usize] {
        &self.skipped_target
    }

    /// Transfers the deformation S0 → S1 onto the target, returning T1.
    pub fn transfer(&self, s0: &[Vec3], s1: &[Vec3]) -> Result<Vec<Vec3>, DtError> {
        self.transfer_detailed(s0, s1).map(|t| t.positions)
    }

    /// Like [`Self::transfer`], also reporting the source triangles that were skipped.
    pub fn transfer_detailed(&self, s0: &[Vec3], s1: &[Vec3]) -> Result<Transferred, DtError> {
        let n = self.t0.len();
        for (mesh, len) in [
            (MeshRole::SourceReference, s0.len()),
            (MeshRole::SourceDeformed, s1.len()),
        ] {
            if len != n {
                return Err(DtError::VertexCount {
                    mesh,
                    expected: n,
                    got: len,
                });
            }
        }
        let s0 = to_f64(s0, MeshRole::SourceReference)?;
        let s1 = to_f64(s1, MeshRole::SourceDeformed)?;

        // Q_j for every used triangle; S0-degenerate ones are collected instead.
        let mut gradients = Vec::with_capacity(self.system.used.len());
        let mut skipped_source = Vec::new();
        for &j in &self.system.used {
            let tri = &self.triangles[j];
            let c0 = corners(&s0, tri);
            let q = quality(c0);
            if q <= self.options.tolerance {
                if self.options.degenerate == Degenerate::Error {
                    return Err(DtError::Degenerate {
                        mesh: MeshRole::SourceReference,
                        triangle: j,
                        quality: q,
                        tolerance: self.options.tolerance,
                    });
                }
                skipped_source.push(j);
                continue;
            }
            gradients.push(frame(corners(&s1, tri)) * frame(c0).inverse());
        }

        let positions = if skipped_source.is_empty() {
            self.system.solve(&gradients, &s0, &s1, &self.t0)?
        } else {
            // Dropping triangles changes the matrix, so this call needs its own factorisation.
            let mut skip = vec![false; self.triangles.len()];
            for &j in self.skipped_target.iter().chain(&skipped_source) {
                skip[j] = true;
            }
            System::factor(&self.triangles, &self.t0, &skip)?
                .solve(&gradients, &s0, &s1, &self.t0)?
        };
        Ok(Transferred {
            positions,
            skipped_source,
        })
    }
}

impl System {
    fn factor(triangles: &[[u32; 3]], t0: &[DVec3], skip: &[bool]) -> Result<Self, DtError> {
        let n = t0.len();
        let used: Vec<usize> = (0..triangles.len()).filter(|&j| !skip[j]).collect();
        if used.is_empty() {
            return Err(DtError::AllDegenerate);
        }

        let mut grads = Vec::with_capacity(used.len());
        let mut diag = vec![0.0f64; n];
        // Lower triangle of GᵀG only: faer's Cholesky reads one side, and duplicates are summed.
        let mut entries = Vec::with_capacity(used.len() * 6 + n);
        let mut components = UnionFind::new(n);
        for &j in &used {
            let tri = triangles[j];
            let g = hat_gradients(corners(t0, &tri));
            for a in 0..3 {
                let (ia, ga) = (tri[a] as usize, g[a]);
                diag[ia] += ga.length_squared();
                for b in 0..a {
                    let ib = tri[b] as usize;
                    let (row, col) = (ia.max(ib), ia.min(ib));
                    entries.push(Triplet::new(row, col, ga.dot(g[b])));
                }
            }
            components.union(tri[0] as usize, tri[1] as usize);
            components.union(tri[0] as usize, tri[2] as usize);
            grads.push(g);
        }

        // Relabel components densely, pinning the first vertex met in each (the lowest index).
        // The pin weight is the mean diagonal so that it does not hurt the conditioning.
        let active: Vec<f64> = diag.iter().copied().filter(|&d| d > 0.0).collect();
        let pin = if active.is_empty() {
            1.0
        } else {
            active.iter().sum::<f64>() / active.len() as f64
        };
        let mut label = vec![u32::MAX; n];
        let mut component = vec![0u32; n];
        let mut count = 0u32;
        for v in 0..n {
            let root = components.find(v);
            if label[root] == u32::MAX {
                label[root] = count;
                count += 1;
                diag[v] += pin;
            }
            component[v] = label[root];
        }
        entries.extend(diag.iter().enumerate().map(|(v, &d)| Triplet::new(v, v, d)));

        let system = SpdSystem::from_lower_triplets(n, &entries, Method::default())?;
        Ok(Self {
            tris: used.iter().map(|&j| triangles[j]).collect(),
            used,
            grads,
            component,
            components: count as usize,
            system,
        })
    }

    /// Solves for T1 given one deformation gradient per used triangle, placing each component
    /// as the module docs describe.
    fn solve(
        &self,
        gradients: &[DMat3],
        s0: &[DVec3],
        s1: &[DVec3],
        t0: &[DVec3],
    ) -> Result<Vec<Vec3>, DtError> {
        let n = self.component.len();
        // Row v of Gᵀ Q: Σ over the triangles at v of Q_j · ∇φ_v, all three coordinates at once.
        // The same pass sums the gradients at each vertex for the placement.
        let mut rhs = vec![DVec3::ZERO; n];
        let mut q_sum = vec![(DMat3::ZERO, 0u32); n];
        for ((tri, g), q) in self.tris.iter().zip(&self.grads).zip(gradients) {
            for (k, &v) in tri.iter().enumerate() {
                rhs[v as usize] += *q * g[k];
                q_sum[v as usize].0 += *q;
                q_sum[v as usize].1 += 1;
            }
        }
        let mut out = self.system.solve3(&rhs)?;
        // The least-squares translation of a component is its mean residual to the prediction.
        let mut sums = vec![(DVec3::ZERO, 0usize); self.components];
        for v in 0..n {
            let (q, k) = q_sum[v];
            let q_mean = if k > 0 {
                q / f64::from(k)
            } else {
                DMat3::IDENTITY
            };
            let predicted = s1[v] + q_mean * (t0[v] - s0[v]);
            let c = self.component[v] as usize;
            sums[c].0 += predicted - out[v];
            sums[c].1 += 1;
        }
        for (p, &c) in out.iter_mut().zip(&self.component) {
            let (s, k) = sums[c as usize];
            *p += s / k as f64;
        }
        Ok(out.iter().map(|p| p.as_vec3()).collect())
    }
}

fn to_f64(points: &[Vec3], mesh: MeshRole) -> Result<Vec<DVec3>, DtError> {
    points
        .iter()
        .enumerate()
        .map(|(vertex, p)| {
            if p.is_finite() {
                Ok(p.as_dvec3())
            } else {
                Err(DtError::NonFinite { mesh, vertex })
            }
        })
        .collect()
}

fn corners(points: &[DVec3], tri: &[u32; 3]) -> [DVec3; 3] {
    tri.map(|i| points[i as usize])
}

/// Scale-free triangle quality in [0, 1]: 1 when equilateral, 0 when degenerate.
fn quality([a, b, c]: [DVec3; 3]) -> f64 {
    let (e1, e2, e3) = (b - a, c - a, c - b);
    let sum = e1.length_squared() + e2.length_squared() + e3.length_squared();
    if sum > 0.0 {
        2.0 * 3f64.sqrt() * e1.cross(e2).length() / sum
    } else {
        0.0
    }
}

/// Sumner's frame [v2 - v1, v3 - v1, v4 - v1] with v4 - v1 = n / sqrt(|n|); a collapsed
/// triangle (only valid in S1) gets a zero third column, the limit of that expression.
fn frame([a, b, c]: [DVec3; 3]) -> DMat3 {
    let (e1, e2) = (b - a, c - a);
    let n = e1.cross(e2);
    let len = n.length();
    let normal = if len > 0.0 {
        n / len.sqrt()
    } else {
        DVec3::ZERO
    };
    DMat3::from_cols(e1, e2, normal)
}

/// Gradients of the three hat functions of a non-degenerate triangle: the rows of the
/// pseudo-inverse of E = [e1 e2] give corners b and c, and they sum to zero with corner a.
fn hat_gradients([a, b, c]: [DVec3; 3]) -> [DVec3; 3] {
    let (e1, e2) = (b - a, c - a);
    let (d11, d12, d22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let det = d11 * d22 - d12 * d12;
    let gb = (e1 * d22 - e2 * d12) / det;
    let gc = (e2 * d11 - e1 * d12) / det;
    [-(gb + gc), gb, gc]
}

struct UnionFind {
    parent: Vec<usize>,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        Self {
            parent: (0..n).collect(),
        }
    }

    fn find(&mut self, mut v: usize) -> usize {
        while self.parent[v] != v {
            // Path halving keeps the trees flat without recursion.
            self.parent[v] = self.parent[self.parent[v]];
            v = self.parent[v];
        }
        v
    }

    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        // The smaller root wins, so the root is the lowest index in its component.
        if ra != rb {
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            self.parent[hi] = lo;
        }
    }
}

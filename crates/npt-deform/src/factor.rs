//! The one sparse symmetric positive definite system that every solver of this crate uses.
//!
//! Each solver minimises a quadratic energy whose normal equations have one matrix for the three
//! coordinates: the refinement and the rotation transfer `L + diag(w)` (`L` the graph Laplacian
//! of the identity's edges, `w` the data term's weights), deformation transfer its cotangent-style
//! `GᵀG`. The matrix depends only on the identity (and the weights), never on the pose, so it is
//! factored once ([`SpdSystem`], faer's sparse Cholesky `LLᵀ` behind an approximate minimum
//! degree ordering) and every frame costs two triangular solves with three right-hand sides.
//! Compared with the conjugate gradients the refinement used before (up to 2000 steps per solve),
//! a solve is exact to rounding and its cost does not grow with the system's condition.
//!
//! The solves run on the calling thread (faer without its own threads): the solvers' `*_many`
//! methods run whole frames in parallel instead, and an [`SpdSystem`] is `Sync` so that they
//! can share it.

use std::sync::Arc;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymmetricOrdering,
};
use faer::sparse::linalg::{LltError, SupernodalThreshold};
use faer::sparse::{SparseColMat, Triplet};
use faer::{Conj, Mat, Par, Side};
use glam::DVec3;

use crate::error::FactorError;

/// Which of faer's two Cholesky kernels factors the matrix. On a body mesh's system (13,718
/// unknowns, 6 neighbours each) both factor in about 18 ms and the simplicial one solves twice as
/// fast (0.8 against 1.7 ms; `examples/deform_timings.rs`, `docs/ROTATION_TRANSFER.md`), hence
/// the default.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Column by column: best when the factor stays very sparse (surface meshes).
    #[default]
    Simplicial,
    /// Dense blocks of columns: best for denser factors (volumes, large meshes).
    Supernodal,
    /// faer's own choice from the symbolic analysis' flop count.
    Auto,
}

impl Method {
    fn threshold(self) -> SupernodalThreshold {
        match self {
            Method::Simplicial => SupernodalThreshold::FORCE_SIMPLICIAL,
            Method::Supernodal => SupernodalThreshold::FORCE_SUPERNODAL,
            Method::Auto => SupernodalThreshold::AUTO,
        }
    }
}

/// A sparse symmetric positive definite matrix and its Cholesky factor, ready to solve.
#[derive(Debug, Clone)]
pub struct SpdSystem {
    /// The lower triangle, columns sorted (kept to re-weight the diagonal, [`Self::with_diagonal`]).
    matrix: SparseColMat<usize, f64>,
    /// Where each diagonal entry sits in `matrix`'s values.
    diagonal_at: Vec<usize>,
    /// The ordering and the factor's sparsity pattern, shared by re-weighted copies.
    symbolic: Arc<SymbolicCholesky<usize>>,
    /// The factor's values.
    factor: Vec<f64>,
}

impl SpdSystem {
    /// `L + diag(diagonal)` on `n` unknowns, `L` the graph Laplacian of `edges` (each edge's two
    /// ends get +1 on the diagonal and -1 off it). `edges` must be unique, each `[low, high]`
    /// below `n` (as `npt_geom::metrics::unique_edges` gives them).
    pub fn laplacian(
        n: usize,
        edges: &[[u32; 2]],
        diagonal: &[f64],
        method: Method,
    ) -> Result<Self, FactorError> {
        if diagonal.len() != n {
            return Err(FactorError::Size {
                what: "the diagonal",
                expected: n,
                got: diagonal.len(),
            });
        }
        let mut full = diagonal.to_vec();
        let mut entries = Vec::with_capacity(edges.len() + n);
        for &[a, b] in edges {
            let (a, b) = (a as usize, b as usize);
            full[a] += 1.0;
            full[b] += 1.0;
            entries.push(Triplet::new(a.max(b), a.min(b), -1.0));
        }
        entries.extend(full.iter().enumerate().map(|(i, &d)| Triplet::new(i, i, d)));
        Self::from_lower_triplets(n, &entries, method)
    }

    /// Any matrix from the entries of its lower triangle (row >= column; duplicates are summed).
    /// Every diagonal entry must be present, as in any positive definite matrix.
    pub fn from_lower_triplets(
        n: usize,
        entries: &[Triplet<usize, usize, f64>],
        method: Method,
    ) -> Result<Self, FactorError> {
        let matrix = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, entries)?;
        let symbolic = factorize_symbolic_cholesky(
            matrix.symbolic(),
            Side::Lower,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: method.threshold(),
                ..Default::default()
            },
        )
        .map_err(LltError::Generic)?;
        let (col_ptr, row_idx) = (matrix.symbolic().col_ptr(), matrix.symbolic().row_idx());
        let mut diagonal_at = vec![usize::MAX; n];
        for (col, slot) in diagonal_at.iter_mut().enumerate() {
            if let Some(k) = (col_ptr[col]..col_ptr[col + 1]).find(|&k| row_idx[k] == col) {
                *slot = k;
            }
        }
        if let Some(index) = diagonal_at.iter().position(|&k| k == usize::MAX) {
            // A missing diagonal entry is a zero pivot.
            return Err(LltError::Numeric(
                faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index },
            )
            .into());
        }
        let mut system = Self {
            matrix,
            diagonal_at,
            symbolic: Arc::new(symbolic),
            factor: Vec::new(),
        };
        system.factor_numeric()?;
        Ok(system)
    }

    /// The same matrix with its diagonal replaced by `diagonal`, factored again numerically (the
    /// ordering and the symbolic analysis are reused): what a change of data weights costs.
    pub fn with_diagonal(&self, diagonal: &[f64]) -> Result<Self, FactorError> {
        if diagonal.len() != self.dim() {
            return Err(FactorError::Size {
                what: "the diagonal",
                expected: self.dim(),
                got: diagonal.len(),
            });
        }
        let mut system = Self {
            matrix: self.matrix.clone(),
            diagonal_at: self.diagonal_at.clone(),
            symbolic: Arc::clone(&self.symbolic),
            factor: Vec::new(),
        };
        let values = system.matrix.val_mut();
        for (&k, &d) in self.diagonal_at.iter().zip(diagonal) {
            values[k] = d;
        }
        system.factor_numeric()?;
        Ok(system)
    }

    /// The diagonal of the matrix.
    pub fn diagonal(&self) -> Vec<f64> {
        let values = self.matrix.val();
        self.diagonal_at.iter().map(|&k| values[k]).collect()
    }

    /// The number of unknowns.
    pub fn dim(&self) -> usize {
        self.diagonal_at.len()
    }

    /// Whether faer chose (or was told to use) the supernodal kernel.
    pub fn is_supernodal(&self) -> bool {
        matches!(
            self.symbolic.raw(),
            faer::sparse::linalg::cholesky::SymbolicCholeskyRaw::Supernodal(_)
        )
    }

    fn factor_numeric(&mut self) -> Result<(), FactorError> {
        let mut factor = vec![0.0; self.symbolic.len_val()];
        let mut scratch = MemBuffer::try_new(
            self.symbolic
                .factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
        )
        .map_err(|_| LltError::Generic(faer::sparse::FaerError::OutOfMemory))?;
        self.symbolic
            .factorize_numeric_llt(
                &mut factor,
                self.matrix.as_ref(),
                Side::Lower,
                Default::default(),
                Par::Seq,
                MemStack::new(&mut scratch),
                Default::default(),
            )
            .map_err(LltError::Numeric)?;
        self.factor = factor;
        Ok(())
    }

    /// Solves `A x = rhs` for three right-hand sides at once (the three coordinates).
    pub fn solve3(&self, rhs: &[DVec3]) -> Result<Vec<DVec3>, FactorError> {
        let n = self.dim();
        if rhs.len() != n {
            return Err(FactorError::Size {
                what: "the right-hand side",
                expected: n,
                got: rhs.len(),
            });
        }
        let mut x = Mat::<f64>::from_fn(n, 3, |i, c| rhs[i][c]);
        let mut scratch =
            MemBuffer::try_new(self.symbolic.solve_in_place_scratch::<f64>(3, Par::Seq))
                .map_err(|_| LltError::Generic(faer::sparse::FaerError::OutOfMemory))?;
        LltRef::new(&self.symbolic, &self.factor).solve_in_place_with_conj(
            Conj::No,
            x.as_mut(),
            Par::Seq,
            MemStack::new(&mut scratch),
        );
        Ok((0..n)
            .map(|i| DVec3::new(x[(i, 0)], x[(i, 1)], x[(i, 2)]))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A path graph 0-1-2-3 plus a weighted diagonal, against a dense solve by hand.
    #[test]
    fn laplacian_systems_solve_exactly_with_either_kernel() {
        let edges = [[0, 1], [1, 2], [2, 3], [0, 3]];
        let diagonal = [0.5, 0.1, 2.0, 0.3];
        let x: Vec<DVec3> = (0..4)
            .map(|i| DVec3::new(i as f64, (i * i) as f64 - 1.0, 0.5 - i as f64))
            .collect();
        // b = (L + D) x.
        let mut b: Vec<DVec3> = x.iter().zip(&diagonal).map(|(x, d)| *x * *d).collect();
        for &[i, j] in &edges {
            let (i, j) = (i as usize, j as usize);
            b[i] += x[i] - x[j];
            b[j] += x[j] - x[i];
        }
        for method in [Method::Simplicial, Method::Supernodal, Method::Auto] {
            let s = SpdSystem::laplacian(4, &edges, &diagonal, method).unwrap();
            assert_eq!(s.is_supernodal(), method == Method::Supernodal);
            let got = s.solve3(&b).unwrap();
            for (g, e) in got.iter().zip(&x) {
                assert!(
                    (*g - *e).abs().max_element() < 1e-12,
                    "{method:?}: {g} vs {e}"
                );
            }
            // Re-weighting keeps the off-diagonal part.
            let d2 = [1.0, 1.0, 1.0, 1.0];
            let mut full = s.diagonal();
            for (f, (old, new)) in full.iter_mut().zip(diagonal.iter().zip(&d2)) {
                *f += new - old;
            }
            let r = s.with_diagonal(&full).unwrap();
            let direct = SpdSystem::laplacian(4, &edges, &d2, method).unwrap();
            let (a, c) = (r.solve3(&b).unwrap(), direct.solve3(&b).unwrap());
            for (a, c) in a.iter().zip(&c) {
                assert!((*a - *c).abs().max_element() < 1e-12);
            }
        }
    }

    #[test]
    fn bad_systems_are_errors() {
        // A pure Laplacian is singular (constants are in its null space).
        assert!(matches!(
            SpdSystem::laplacian(3, &[[0, 1], [1, 2]], &[0.0; 3], Method::default()),
            Err(FactorError::Factorization(_))
        ));
        assert!(matches!(
            SpdSystem::laplacian(3, &[[0, 1]], &[1.0; 2], Method::default()),
            Err(FactorError::Size { .. })
        ));
        let s = SpdSystem::laplacian(2, &[[0, 1]], &[1.0; 2], Method::default()).unwrap();
        assert!(matches!(
            s.solve3(&[DVec3::ONE]),
            Err(FactorError::Size { got: 1, .. })
        ));
        // A missing diagonal entry.
        assert!(SpdSystem::from_lower_triplets(
            2,
            &[Triplet::new(0, 0, 1.0), Triplet::new(1, 0, 0.1)],
            Method::default()
        )
        .is_err());
    }
}

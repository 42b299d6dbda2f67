//! The rotation closest to a 3x3 matrix: what the refinement and the rotation transfer fit per
//! vertex from a covariance of edge vectors.
//!
//! For `m = sum of w (a_k b_k^T)` (a deformed edge `a_k` against its rest edge `b_k`), the rotation
//! `R` maximising `sum of w a_k . (R b_k) = tr(R^T m)` over rotations (det +1, never a reflection)
//! is the rotation part of `m`'s polar decomposition with the sign fixed (Kabsch). It is found as
//! Horn's unit quaternion ("Closed-form solution of absolute orientation using unit quaternions",
//! JOSA A 4(4), 1987): the eigenvector of the largest eigenvalue of a symmetric 4x4 matrix built
//! from `m`. Unlike an iteration from a starting rotation it needs no warm start and treats a half
//! turn like any other.
//!
//! The eigenvector is found as in Theobald's QCP method ("Rapid calculation of RMSDs using a
//! quaternion-based characteristic polynomial", Acta Cryst. A61, 2005): the largest root of the
//! matrix's characteristic polynomial by Newton's method from above, then the eigenvector as the
//! largest column of the adjugate of (matrix - root I). Where the largest eigenvalue is (nearly)
//! repeated the adjugate vanishes and the eigenvector is ill-defined; there cyclic Jacobi rotations
//! decide, as they did for every vertex before. The fast path is most of the refinement's speed:
//! per vertex and alternation it was most of a frame's time.

use glam::{DMat3, DQuat};

/// The rotation closest to `m` (see the module docs); the identity for a zero matrix.
pub fn rotation_part(m: &DMat3) -> DQuat {
    let Some(n) = horn_matrix(m) else {
        return DQuat::IDENTITY;
    };
    let [w, x, y, z] = largest_eigenvector_qcp(&n).unwrap_or_else(|| largest_eigenvector(n));
    let q = DQuat::from_xyzw(x, y, z, w);
    let len = q.length();
    if len.is_finite() && len > 0.0 {
        q / len
    } else {
        DQuat::IDENTITY
    }
}

/// Horn's symmetric 4x4 matrix of `m`, scaled to entries of at most 1 in magnitude; `None` for a
/// zero or non-finite `m`.
fn horn_matrix(m: &DMat3) -> Option<[[f64; 4]; 4]> {
    // Horn's S = sum of b_k a_k^T = m^T: s(x, y) = m(y, x), with m(r, c) = m.col(c)[r].
    let s = |x: usize, y: usize| m.col(x)[y];
    let (sxx, sxy, sxz) = (s(0, 0), s(0, 1), s(0, 2));
    let (syx, syy, syz) = (s(1, 0), s(1, 1), s(1, 2));
    let (szx, szy, szz) = (s(2, 0), s(2, 1), s(2, 2));
    let n = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let scale = n.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
    (scale.is_finite() && scale > 0.0).then(|| n.map(|row| row.map(|v| v / scale)))
}

/// Below this (squared) norm of the best adjugate column, against entries of order 1, the largest
/// eigenvalue counts as repeated: the product of its gaps to the other three is under about 1e-5.
const ADJUGATE_FLOOR: f64 = 1e-10;

/// The eigenvector of the largest eigenvalue of a traceless symmetric 4x4 matrix with entries of
/// order 1 (not normalized), or `None` where that eigenvalue is (nearly) repeated.
fn largest_eigenvector_qcp(a: &[[f64; 4]; 4]) -> Option<[f64; 4]> {
    // det(A - l I) = l^4 + c2 l^2 + c1 l + c0 for traceless A: c2 = -tr(A^2) / 2,
    // c1 = -tr(A^3) / 3, c0 = det(A).
    let a2: [[f64; 4]; 4] =
        std::array::from_fn(|i| std::array::from_fn(|j| (0..4).map(|k| a[i][k] * a[k][j]).sum()));
    let tr2: f64 = (0..4).map(|i| a2[i][i]).sum();
    let tr3: f64 = (0..4)
        .map(|i| (0..4).map(|k| a2[i][k] * a[k][i]).sum::<f64>())
        .sum();
    let (c2, c1, c0) = (-0.5 * tr2, -tr3 / 3.0, det4(a));
    // Newton from an upper bound of the spectrum (the Frobenius norm) descends monotonically onto
    // the largest root: right of it the polynomial is increasing and convex.
    let mut l = tr2.sqrt();
    for _ in 0..60 {
        let p = ((l * l + c2) * l + c1) * l + c0;
        let dp = (4.0 * l * l + 2.0 * c2) * l + c1;
        if dp.is_nan() || dp <= 0.0 {
            break;
        }
        let step = p / dp;
        l -= step;
        if step.abs() <= 1e-15 * l.abs().max(1.0) {
            break;
        }
    }
    let mut m = *a;
    for (i, row) in m.iter_mut().enumerate() {
        row[i] -= l;
    }
    // Every column of adj(A - l I) is a multiple of the eigenvector; take the largest.
    let mut best = [0.0; 4];
    let mut best_norm = 0.0;
    for col in 0..4 {
        let v: [f64; 4] = std::array::from_fn(|row| cofactor(&m, col, row));
        let norm = v.iter().map(|x| x * x).sum::<f64>();
        if norm > best_norm {
            (best, best_norm) = (v, norm);
        }
    }
    if !(best_norm.is_finite() && best_norm > ADJUGATE_FLOOR) {
        return None;
    }
    // An unconverged root gives a vector that is no eigenvector: checked, as it costs little.
    let residual: f64 = (0..4)
        .map(|i| {
            let r = (0..4).map(|k| a[i][k] * best[k]).sum::<f64>() - l * best[i];
            r * r
        })
        .sum();
    (residual <= 1e-20 * best_norm).then_some(best)
}

/// The indices other than each one.
const OTHERS: [[usize; 3]; 4] = [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]];

/// The (row, col) cofactor of a 4x4 matrix: (-1)^(row+col) times the minor without them.
fn cofactor(m: &[[f64; 4]; 4], row: usize, col: usize) -> f64 {
    let (rows, cols) = (OTHERS[row], OTHERS[col]);
    let e = |i: usize, j: usize| m[rows[i]][cols[j]];
    let minor = e(0, 0) * (e(1, 1) * e(2, 2) - e(1, 2) * e(2, 1))
        - e(0, 1) * (e(1, 0) * e(2, 2) - e(1, 2) * e(2, 0))
        + e(0, 2) * (e(1, 0) * e(2, 1) - e(1, 1) * e(2, 0));
    if (row + col).is_multiple_of(2) {
        minor
    } else {
        -minor
    }
}

fn det4(m: &[[f64; 4]; 4]) -> f64 {
    (0..4).map(|c| m[0][c] * cofactor(m, 0, c)).sum()
}

/// The unit eigenvector of the largest eigenvalue of a symmetric 4x4 matrix (entries of order 1),
/// by cyclic Jacobi rotations.
fn largest_eigenvector(mut a: [[f64; 4]; 4]) -> [f64; 4] {
    let mut v = [[0.0; 4]; 4];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _ in 0..32 {
        let off: f64 = (0..4)
            .flat_map(|p| (p + 1..4).map(move |q| (p, q)))
            .map(|(p, q)| a[p][q] * a[p][q])
            .sum();
        if off < 1e-32 {
            break;
        }
        for p in 0..3 {
            for q in p + 1..4 {
                if a[p][q].abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in a.iter_mut() {
                    let (kp, kq) = (row[p], row[q]);
                    row[p] = c * kp - s * kq;
                    row[q] = s * kp + c * kq;
                }
                let (row_p, row_q) = (a[p], a[q]);
                for (k, (pk, qk)) in row_p.iter().zip(&row_q).enumerate() {
                    a[p][k] = c * pk - s * qk;
                    a[q][k] = s * pk + c * qk;
                }
                for row in v.iter_mut() {
                    let (kp, kq) = (row[p], row[q]);
                    row[p] = c * kp - s * kq;
                    row[q] = s * kp + c * kq;
                }
            }
        }
    }
    let best = (0..4)
        .max_by(|&i, &j| a[i][i].total_cmp(&a[j][j]))
        .unwrap_or(0);
    [v[0][best], v[1][best], v[2][best], v[3][best]]
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn close(a: DQuat, b: DQuat) -> f64 {
        // q and -q are the same rotation.
        (1.0 - a.dot(b).abs()).max(0.0)
    }

    #[test]
    fn recovers_the_rotation_of_a_rotated_positive_definite_matrix() {
        let spd = DMat3::from_cols(
            DVec3::new(2.0, 0.3, -0.1),
            DVec3::new(0.3, 1.0, 0.2),
            DVec3::new(-0.1, 0.2, 0.05),
        );
        for (axis, angle) in [
            (DVec3::new(1.0, 2.0, -0.5), 0.3),
            (DVec3::new(-0.3, 1.0, 0.8), 2.9),
            (DVec3::Z, std::f64::consts::PI),
            (DVec3::new(0.2, -1.0, 0.1), 1e-7),
        ] {
            let r = DQuat::from_axis_angle(axis.normalize(), angle);
            let got = rotation_part(&(DMat3::from_quat(r) * spd));
            assert!(close(got, r) < 1e-13, "{axis} {angle}: {got} vs {r}");
        }
        // A planar neighbourhood (rank 2) still has one best rotation.
        let planar = DMat3::from_cols(DVec3::X, DVec3::Y * 0.5, DVec3::ZERO);
        let r = DQuat::from_rotation_y(1.3) * DQuat::from_rotation_x(-0.4);
        assert!(close(rotation_part(&(DMat3::from_quat(r) * planar)), r) < 1e-12);
    }

    #[test]
    fn a_reflection_gives_the_best_proper_rotation_and_zero_the_identity() {
        let reflect = DMat3::from_diagonal(DVec3::new(3.0, 2.0, -1.0));
        let q = rotation_part(&reflect);
        // det +1, and the best one keeps the two large axes.
        assert!(close(q, DQuat::IDENTITY) < 1e-13, "{q}");
        assert_eq!(rotation_part(&DMat3::ZERO), DQuat::IDENTITY);
        assert_eq!(
            rotation_part(&DMat3::from_diagonal(DVec3::splat(f64::NAN))),
            DQuat::IDENTITY
        );
    }

    /// Deterministic values in [-1, 1].
    fn noise(seed: &mut u64) -> f64 {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        (*seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    #[test]
    fn the_characteristic_polynomial_path_agrees_with_jacobi_or_hands_over() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let (mut fast, mut handed) = (0, 0);
        for k in 0..4000u32 {
            // Covariances as the solvers make them: a rotation times a positive semi-definite
            // spread (some planar, some nearly linear), plus noise; every 50th one degenerate.
            let axis = DVec3::new(noise(&mut seed), noise(&mut seed), noise(&mut seed));
            let r = DQuat::from_axis_angle(axis.normalize_or(DVec3::X), 3.2 * noise(&mut seed));
            let spread = DVec3::new(
                noise(&mut seed).abs(),
                noise(&mut seed).abs() * if k.is_multiple_of(3) { 1e-9 } else { 1.0 },
                noise(&mut seed).abs() * if k.is_multiple_of(2) { 0.0 } else { 1.0 },
            );
            let wobble = DMat3::from_cols_array(&std::array::from_fn(|_| 0.05 * noise(&mut seed)));
            // A rank-1 spread (one edge direction) leaves the turn about it open: the largest
            // eigenvalue is double.
            let m = if k.is_multiple_of(50) {
                DMat3::from_quat(r) * DMat3::from_diagonal(DVec3::new(1.0, 0.0, 0.0))
            } else {
                DMat3::from_quat(r) * DMat3::from_diagonal(spread) + wobble
            };
            let n = horn_matrix(&m).expect("a non-zero covariance");
            let jacobi = largest_eigenvector(n);
            let value = |v: [f64; 4]| {
                // Rayleigh quotient: how good an answer v is, whichever eigenvector it is.
                let av: [f64; 4] = std::array::from_fn(|i| (0..4).map(|j| n[i][j] * v[j]).sum());
                (0..4).map(|i| v[i] * av[i]).sum::<f64>() / (0..4).map(|i| v[i] * v[i]).sum::<f64>()
            };
            match largest_eigenvector_qcp(&n) {
                Some(v) => {
                    fast += 1;
                    let len = v.iter().map(|x| x * x).sum::<f64>().sqrt();
                    let q = DQuat::from_xyzw(v[1], v[2], v[3], v[0]) / len;
                    let j = DQuat::from_xyzw(jacobi[1], jacobi[2], jacobi[3], jacobi[0]);
                    assert!(close(q, j) < 1e-10, "case {k}: {q} vs Jacobi's {j}");
                    assert!((value(v) - value(jacobi)).abs() < 1e-12, "case {k}");
                }
                None => handed += 1,
            }
        }
        // Nearly all take the fast path; the exact degenerate ones never do.
        assert!(fast > 3800, "{fast} fast, {handed} handed over");
        assert!(handed >= 80, "{fast} fast, {handed} handed over");
    }
}

//! The rotation closest to a 3x3 matrix: what the refinement and the rotation transfer fit per
//! vertex from a covariance of edge vectors.
//!
//! For `m = sum of w (a_k b_k^T)` (a deformed edge `a_k` against its rest edge `b_k`), the rotation
//! `R` maximising `sum of w a_k . (R b_k) = tr(R^T m)` over rotations (det +1, never a reflection)
//! is the rotation part of `m`'s polar decomposition with the sign fixed (Kabsch). It is found as
//! Horn's unit quaternion ("Closed-form solution of absolute orientation using unit quaternions",
//! JOSA A 4(4), 1987): the eigenvector of the largest eigenvalue of a symmetric 4x4 matrix built
//! from `m`, computed here by cyclic Jacobi rotations in f64. Unlike an iteration from a starting
//! rotation it needs no warm start and treats a half turn like any other.

use glam::{DMat3, DQuat};

/// The rotation closest to `m` (see the module docs); the identity for a zero matrix.
pub fn rotation_part(m: &DMat3) -> DQuat {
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
    if !(scale.is_finite() && scale > 0.0) {
        return DQuat::IDENTITY;
    }
    let [w, x, y, z] = largest_eigenvector(n.map(|row| row.map(|v| v / scale)));
    let q = DQuat::from_xyzw(x, y, z, w);
    let len = q.length();
    if len.is_finite() && len > 0.0 {
        q / len
    } else {
        DQuat::IDENTITY
    }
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
}

//! Error measures and awkward configurations shared by every backend's parity tests (behind the
//! `testing` feature: not part of the library's API).

use glam::Vec3;

/// Largest coordinate difference; infinite when any coordinate of either side is NaN or infinite,
/// so a broken output can never pass a tolerance (`f32::max` and glam's `max_element` would drop
/// NaN). Panics on different lengths: callers are tests.
pub fn max_abs_err(a: &[Vec3], b: &[Vec3]) -> f32 {
    assert_eq!(a.len(), b.len(), "outputs differ in vertex count");
    let mut worst = 0.0f32;
    for (x, y) in a.iter().zip(b) {
        for d in (*x - *y).to_array() {
            if !d.is_finite() {
                return f32::INFINITY;
            }
            worst = worst.max(d.abs());
        }
    }
    worst
}

/// Largest difference relative to the reference's largest magnitude (outputs live in [-2, 2]).
pub fn max_rel_err(a: &[Vec3], reference: &[Vec3]) -> f32 {
    let scale = reference
        .iter()
        .map(|p| p.abs().max_element())
        .fold(1e-6, f32::max);
    max_abs_err(a, reference) / scale
}

pub mod corr_parity;
pub mod parity;

/// Triangles of a tube grid open at both ends: `rings` rings of `around` vertices each, ring-major
/// (vertex `k * around + j` is ring `k`, step `j` around), each ring closed on itself.
pub fn tube_triangles(rings: u32, around: u32) -> Vec<[u32; 3]> {
    let mut triangles = Vec::new();
    for k in 0..rings.saturating_sub(1) {
        for j in 0..around {
            let (a, b) = (k * around + j, k * around + (j + 1) % around);
            triangles.push([a, b, b + around]);
            triangles.push([a, b + around, a + around]);
        }
    }
    triangles
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_see_nan_and_infinity() {
        let good = vec![Vec3::ONE; 4];
        let mut bad = good.clone();
        bad[2].y = f32::NAN;
        assert!(max_abs_err(&bad, &good) > 1.0, "NaN output must fail");
        assert!(max_abs_err(&good, &bad) > 1.0, "NaN reference must fail");
        assert!(max_rel_err(&bad, &good) > 1.0);
        bad[2].y = f32::INFINITY;
        assert!(max_abs_err(&bad, &good) > 1.0);
        let all_nan = vec![Vec3::NAN; 4];
        assert!(max_rel_err(&all_nan, &good).is_infinite());
        assert_eq!(max_abs_err(&good, &good), 0.0);
        let mut near = good.clone();
        near[1].x += 0.25;
        assert_eq!(max_abs_err(&near, &good), 0.25);
    }

    #[test]
    #[should_panic(expected = "vertex count")]
    fn errors_reject_length_mismatch() {
        max_abs_err(&[Vec3::ONE; 3], &[Vec3::ONE; 4]);
    }
}

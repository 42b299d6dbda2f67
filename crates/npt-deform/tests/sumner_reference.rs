//! Checks the eliminated formulation against Sumner & Popović's original one, solved densely:
//! unknowns are the deformed target vertices *and* one fourth vertex per triangle.

mod common;

use common::{icosphere, max_diff_up_to_translation, twist};
use faer::prelude::*;
use faer::Side;
use glam::{DMat3, DVec3, Vec3};
use npt_deform::DeformationTransfer;

fn frame(p: &[Vec3], [a, b, c]: [u32; 3]) -> DMat3 {
    let [a, b, c] = [a, b, c].map(|i| p[i as usize].as_dvec3());
    let n = (b - a).cross(c - a);
    DMat3::from_cols(b - a, c - a, n / n.length().sqrt())
}

#[test]
fn matches_sumners_formulation_with_free_fourth_vertices() {
    let sphere = icosphere(1);
    let tris = &sphere.triangles;
    let (nv, nt) = (sphere.dirs.len(), tris.len());
    let s0 = sphere.shape(DVec3::new(1.0, 1.4, 0.9), 0.3);
    let t0 = sphere.shape(DVec3::new(0.7, 1.0, 1.3), 1.9);
    let s1 = twist(&s0);

    // Per triangle and coordinate c: row c of [x_b - x_a, x_c - x_a, x_4 - x_a] · V(T0)⁻¹ = row c
    // of Q. The coordinates decouple, so one matrix with 3 rows per triangle serves all three;
    // a last row pins vertex 0 against the translation null space.
    let unknowns = nv + nt;
    let mut a = Mat::<f64>::zeros(3 * nt + 1, unknowns);
    let mut b = Mat::<f64>::zeros(3 * nt + 1, 3);
    for (j, &tri) in tris.iter().enumerate() {
        let inv = frame(&t0, tri).inverse();
        let q = frame(&s1, tri) * frame(&s0, tri).inverse();
        let cols = [tri[1] as usize, tri[2] as usize, nv + j];
        for k in 0..3 {
            let row = 3 * j + k;
            // (x·V⁻¹)_k = Σ_i x_i V⁻¹[i][k], with x_i = x_{cols[i]} - x_a.
            for (i, &col) in cols.iter().enumerate() {
                let w = inv.col(k)[i];
                a[(row, col)] += w;
                a[(row, tri[0] as usize)] -= w;
            }
            for c in 0..3 {
                b[(row, c)] = q.row(c)[k];
            }
        }
    }
    a[(3 * nt, 0)] = 1.0;
    let ata = a.transpose() * &a;
    let atb = a.transpose() * &b;
    let x = ata.llt(Side::Lower).expect("SPD").solve(&atb);
    let reference: Vec<Vec3> = (0..nv)
        .map(|i| DVec3::new(x[(i, 0)], x[(i, 1)], x[(i, 2)]).as_vec3())
        .collect();

    let dt = DeformationTransfer::new(tris, &t0).unwrap();
    let t1 = dt.transfer(&s0, &s1).unwrap();
    let err = max_diff_up_to_translation(&t1, &reference);
    assert!(
        err < 1e-6,
        "eliminated formulation differs from Sumner's by {err}"
    );
    assert!(max_diff_up_to_translation(&t1, &t0) > 0.1);
}

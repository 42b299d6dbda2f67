mod common;

use common::{
    affine, apply, grid_points, grid_triangles, icosphere, max_diff, max_diff_up_to_translation,
    similarity, twist,
};
use glam::{DVec3, Vec3};
use npt_deform::dt::{DeformationTransfer, Degenerate, DtError, MeshRole, Options};

const TOL: f64 = 1e-6;

struct Setup {
    triangles: Vec<[u32; 3]>,
    s0: Vec<Vec3>,
    t0: Vec<Vec3>,
}

/// Source and target: two differently shaped and bumped ellipsoids on one icosphere topology.
fn setup() -> Setup {
    let sphere = icosphere(3);
    assert_eq!(sphere.dirs.len(), 642);
    Setup {
        s0: sphere.shape(DVec3::new(1.0, 1.4, 0.9), 0.3),
        t0: sphere.shape(DVec3::new(0.7, 1.0, 1.3), 1.9),
        triangles: sphere.triangles,
    }
}

#[test]
fn similarity_transfers_exactly_to_another_shape() {
    let s = setup();
    let (m, t) = (similarity(), DVec3::new(3.0, -2.0, 0.5));
    let s1 = apply(m, t, &s.s0);
    let dt = DeformationTransfer::new(&s.triangles, &s.t0).unwrap();
    let t1 = dt.transfer(&s.s0, &s1).unwrap();
    // The placement carries the translation too: no freedom left.
    let err = max_diff(&t1, &apply(m, t, &s.t0));
    assert!(err < TOL, "similarity transfer off by {err}");
}

#[test]
fn affine_transfers_exactly_between_coplanar_meshes() {
    // Non-uniform scale + shear + rotation. Sumner's Q_j maps the source normal to the deformed
    // triangle's normal, not to M·normal, so Q_j = M only on the source plane; it is reproduced
    // exactly when every target triangle lies in its source triangle's plane, as here: two
    // differently warped flat grids.
    let n = 23;
    let triangles = grid_triangles(n);
    let (s0, t0) = (grid_points(n, 0.4), grid_points(n, 2.5));
    let m = affine();
    let s1 = apply(m, DVec3::new(-1.0, 4.0, 2.0), &s0);
    let dt = DeformationTransfer::new(&triangles, &t0).unwrap();
    let t1 = dt.transfer(&s0, &s1).unwrap();
    let err = max_diff_up_to_translation(&t1, &apply(m, DVec3::ZERO, &t0));
    assert!(err < TOL, "affine transfer off by {err}");
}

#[test]
fn affine_transfers_exactly_to_a_scaled_copy() {
    // Same reason: a uniformly scaled, moved copy of the source has parallel triangle planes.
    let s = setup();
    let t0 = apply(
        glam::DMat3::from_diagonal(DVec3::splat(0.8)),
        DVec3::new(1.0, 2.0, 3.0),
        &s.s0,
    );
    let m = affine();
    let dt = DeformationTransfer::new(&s.triangles, &t0).unwrap();
    let t1 = dt.transfer(&s.s0, &apply(m, DVec3::ZERO, &s.s0)).unwrap();
    let err = max_diff_up_to_translation(&t1, &apply(m, DVec3::ZERO, &t0));
    assert!(err < TOL, "affine transfer off by {err}");
}

#[test]
fn general_affine_onto_another_curved_shape_is_approximate() {
    // Documents the limit of Sumner's formulation (see the test above): where the planes differ,
    // the source normal's image leaks in. Close to the map, but not exact.
    let s = setup();
    let m = affine();
    let dt = DeformationTransfer::new(&s.triangles, &s.t0).unwrap();
    let t1 = dt.transfer(&s.s0, &apply(m, DVec3::ZERO, &s.s0)).unwrap();
    let err = max_diff_up_to_translation(&t1, &apply(m, DVec3::ZERO, &s.t0));
    assert!(err > 1e-3 && err < 0.5, "unexpected error {err}");
}

#[test]
fn identity_deformation_returns_target() {
    let s = setup();
    let dt = DeformationTransfer::new(&s.triangles, &s.t0).unwrap();
    let t1 = dt.transfer(&s.s0, &s.s0).unwrap();
    // Translation included: the placement returns T0 itself.
    let err = max_diff(&t1, &s.t0);
    assert!(err < TOL, "identity transfer moved by {err}");
}

#[test]
fn self_transfer_reproduces_a_nonrigid_deformation() {
    // With T0 = S0 the source's own S1 has zero in-plane residual, so it is the exact minimiser.
    let s = setup();
    let s1 = twist(&s.s0);
    let dt = DeformationTransfer::new(&s.triangles, &s.s0).unwrap();
    let t1 = dt.transfer(&s.s0, &s1).unwrap();
    let err = max_diff(&t1, &s1);
    assert!(err < TOL, "self transfer off by {err}");
}

#[test]
fn one_factorization_serves_many_sources() {
    let s = setup();
    let dt = DeformationTransfer::new(&s.triangles, &s.t0).unwrap();
    let twisted = twist(&s.s0);
    let first = dt.transfer(&s.s0, &twisted).unwrap();
    let _ = dt
        .transfer(&s.s0, &apply(affine(), DVec3::ZERO, &s.s0))
        .unwrap();
    let again = dt.transfer(&s.s0, &twisted).unwrap();
    assert_eq!(first, again);
    // A non-rigid transfer moves the target, and stays finite.
    assert!(first.iter().all(|p| p.is_finite()));
    assert!(max_diff_up_to_translation(&first, &s.t0) > 0.1);
}

#[test]
fn components_are_placed_where_the_source_puts_them() {
    // Two disjoint copies of the sphere, plus one vertex that no triangle uses; the energy does
    // not see their relative translation, the placement has to get it right.
    let s = setup();
    let n = s.t0.len() as u32;
    let mut triangles = s.triangles.clone();
    triangles.extend(s.triangles.iter().map(|t| t.map(|i| i + n)));
    let offset = Vec3::new(5.0, 0.0, 0.0);
    let double = |p: &[Vec3], extra: Vec3| -> Vec<Vec3> {
        p.iter()
            .copied()
            .chain(p.iter().map(|&v| v + offset))
            .chain([extra])
            .collect()
    };
    let s0 = double(&s.s0, Vec3::ZERO);
    let t0 = double(&s.t0, Vec3::new(9.0, 9.0, 9.0));
    let (m, t) = (similarity(), DVec3::new(0.0, 1.0, -2.0));
    let s1 = apply(m, t, &s0);
    let dt = DeformationTransfer::new(&triangles, &t0).unwrap();
    let t1 = dt.transfer(&s0, &s1).unwrap();
    let half = s.t0.len();
    let err = max_diff(&t1[..2 * half], &apply(m, t, &t0)[..2 * half]);
    assert!(err < TOL, "components off by {err}");
    // A lone vertex follows its source vertex, keeping its offset: S1 + (T0 - S0).
    let lone = t1[2 * half].as_dvec3();
    assert!((lone - (t + DVec3::splat(9.0))).abs().max_element() < TOL);

    // A non-rigid pose with T0 = S0 is reproduced, components included.
    let s1 = twist(&s0);
    let dt = DeformationTransfer::new(&triangles, &s0).unwrap();
    let err = max_diff(&dt.transfer(&s0, &s1).unwrap(), &s1);
    assert!(err < TOL, "self transfer of two components off by {err}");
}

/// Moves one vertex of triangle `j` onto the midpoint of its other two: zero area there.
fn collapse(points: &mut [Vec3], tri: [u32; 3]) {
    let [a, b, c] = tri.map(|i| points[i as usize]);
    let _ = c;
    points[tri[2] as usize] = (a + b) * 0.5;
}

#[test]
fn degenerate_target_triangle_is_named() {
    let mut s = setup();
    let j = 100;
    collapse(&mut s.t0, s.triangles[j]);
    match DeformationTransfer::new(&s.triangles, &s.t0) {
        Err(DtError::Degenerate {
            mesh: MeshRole::TargetReference,
            triangle,
            ..
        }) => assert_eq!(triangle, j),
        other => panic!("expected a degenerate-triangle error, got {other:?}"),
    }
    let message = DeformationTransfer::new(&s.triangles, &s.t0)
        .unwrap_err()
        .to_string();
    assert!(message.contains("triangle 100"), "{message}");
}

#[test]
fn degenerate_target_triangle_can_be_skipped() {
    let mut s = setup();
    let j = 100;
    collapse(&mut s.t0, s.triangles[j]);
    let options = Options {
        degenerate: Degenerate::Skip,
        ..Options::default()
    };
    let dt = DeformationTransfer::with_options(&s.triangles, &s.t0, options).unwrap();
    assert_eq!(dt.skipped_target(), &[j]);
    // Without that triangle a similarity is still reproduced exactly.
    let m = similarity();
    let t1 = dt.transfer(&s.s0, &apply(m, DVec3::ZERO, &s.s0)).unwrap();
    let err = max_diff_up_to_translation(&t1, &apply(m, DVec3::ZERO, &s.t0));
    assert!(
        err < TOL,
        "similarity transfer with a skipped triangle off by {err}"
    );
}

#[test]
fn degenerate_source_triangle_errors_or_is_skipped() {
    let mut s = setup();
    let j = 7;
    collapse(&mut s.s0, s.triangles[j]);
    let m = similarity();
    let s1 = apply(m, DVec3::ZERO, &s.s0);

    let dt = DeformationTransfer::new(&s.triangles, &s.t0).unwrap();
    match dt.transfer(&s.s0, &s1) {
        Err(DtError::Degenerate {
            mesh: MeshRole::SourceReference,
            triangle,
            ..
        }) => assert_eq!(triangle, j),
        other => panic!("expected a degenerate-triangle error, got {other:?}"),
    }

    let options = Options {
        degenerate: Degenerate::Skip,
        ..Options::default()
    };
    let dt = DeformationTransfer::with_options(&s.triangles, &s.t0, options).unwrap();
    let out = dt.transfer_detailed(&s.s0, &s1).unwrap();
    assert_eq!(out.skipped_source, vec![j]);
    let err = max_diff_up_to_translation(&out.positions, &apply(m, DVec3::ZERO, &s.t0));
    assert!(
        err < TOL,
        "similarity transfer with a skipped source triangle off by {err}"
    );
}

#[test]
fn collapsed_deformed_triangle_is_fine() {
    // Zero area in S1 is a legitimate deformation, not an error.
    let s = setup();
    let mut s1 = s.s0.clone();
    collapse(&mut s1, s.triangles[3]);
    let dt = DeformationTransfer::new(&s.triangles, &s.t0).unwrap();
    let t1 = dt.transfer(&s.s0, &s1).unwrap();
    assert!(t1.iter().all(|p| p.is_finite()));
}

#[test]
fn all_degenerate_is_an_error() {
    let triangles = [[0, 1, 2]];
    let t0 = [Vec3::ZERO, Vec3::X, Vec3::X * 2.0];
    let options = Options {
        degenerate: Degenerate::Skip,
        ..Options::default()
    };
    assert!(matches!(
        DeformationTransfer::with_options(&triangles, &t0, options),
        Err(DtError::AllDegenerate)
    ));
    // A repeated index is degenerate too.
    assert!(matches!(
        DeformationTransfer::new(&[[0, 0, 1]], &[Vec3::ZERO, Vec3::X]),
        Err(DtError::Degenerate { triangle: 0, .. })
    ));
}

#[test]
fn mismatched_vertex_counts_are_errors() {
    let s = setup();
    let dt = DeformationTransfer::new(&s.triangles, &s.t0).unwrap();
    let short = &s.s0[..s.s0.len() - 1];
    assert!(matches!(
        dt.transfer(short, &s.s0),
        Err(DtError::VertexCount {
            mesh: MeshRole::SourceReference,
            expected: 642,
            got: 641
        })
    ));
    assert!(matches!(
        dt.transfer(&s.s0, short),
        Err(DtError::VertexCount {
            mesh: MeshRole::SourceDeformed,
            ..
        })
    ));
    // A topology that indexes past T0.
    assert!(matches!(
        DeformationTransfer::new(&s.triangles, &s.t0[..600]),
        Err(DtError::IndexOutOfRange {
            vertex_count: 600,
            ..
        })
    ));
}

#[test]
fn bad_inputs_are_errors() {
    let s = setup();
    assert!(matches!(
        DeformationTransfer::new(&[], &s.t0),
        Err(DtError::NoTriangles)
    ));
    assert!(matches!(
        DeformationTransfer::new(&s.triangles, &[]),
        Err(DtError::NoVertices)
    ));
    let mut t0 = s.t0.clone();
    t0[5].y = f32::NAN;
    assert!(matches!(
        DeformationTransfer::new(&s.triangles, &t0),
        Err(DtError::NonFinite {
            mesh: MeshRole::TargetReference,
            vertex: 5
        })
    ));
    let dt = DeformationTransfer::new(&s.triangles, &s.t0).unwrap();
    let mut s1 = s.s0.clone();
    s1[9].x = f32::INFINITY;
    assert!(matches!(
        dt.transfer(&s.s0, &s1),
        Err(DtError::NonFinite {
            mesh: MeshRole::SourceDeformed,
            vertex: 9
        })
    ));
    for tolerance in [0.0, 1.0, f64::NAN, -1.0] {
        let options = Options {
            tolerance,
            ..Options::default()
        };
        assert!(matches!(
            DeformationTransfer::with_options(&s.triangles, &s.t0, options),
            Err(DtError::InvalidTolerance(_))
        ));
    }
}

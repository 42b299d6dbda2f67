//! Rotation transfer on kit bodies with the true correspondence (same topology, vertex i of the
//! pose mesh is vertex i of the identity), and its contract on bad input.

mod kit;

use glam::{Quat, Vec3};
use npt_deform::error::Input;
use npt_deform::rotation::{RotationOptions, RotationTransfer, MAX_RINGS};
use npt_deform::DeformError;
use npt_geom::metrics::{edge_distortion, pmd};
use npt_mesh::random::SplitMix64;

fn max_distance(a: &[Vec3], b: &[Vec3]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f32::max)
}

fn mean_distance(a: &[Vec3], b: &[Vec3]) -> f32 {
    a.iter().zip(b).map(|(a, b)| a.distance(*b)).sum::<f32>() / a.len() as f32
}

#[test]
fn true_correspondence_gives_the_identity_in_the_pose_on_kit_pairs() {
    let kit = kit::load();
    let triangles = kit.triangles();
    let (mut pose_pmd, mut ours_pmd) = (0.0, 0.0);
    let pairs = kit::benchmark_pairs(&kit, 5);
    for (k, pair) in pairs.iter().enumerate() {
        let rt =
            RotationTransfer::new(&pair.identity, triangles, RotationOptions::default()).unwrap();
        let out = rt.transfer(&pair.pose, None).unwrap();
        let (a, b) = (
            pmd(&pair.pose, &pair.truth).unwrap() * 1e4,
            pmd(&out, &pair.truth).unwrap() * 1e4,
        );
        let distortion = edge_distortion(triangles, &out, &pair.identity).unwrap();
        println!("pair {k}: PMD x1e-4 pose mesh {a:.2}, rotation transfer {b:.2}, edge distortion {distortion:.4}");
        assert!(distortion < 0.05, "pair {k}: edge distortion {distortion}");
        pose_pmd += a / pairs.len() as f64;
        ours_pmd += b / pairs.len() as f64;
    }
    println!("mean PMD x1e-4: pose mesh {pose_pmd:.2}, rotation transfer {ours_pmd:.2}");
    // The pose mesh is another body; the transfer must be far closer to the identity in the pose
    // (6.2 against 179 when written).
    assert!(
        ours_pmd < 0.1 * pose_pmd && ours_pmd < 10.0,
        "rotation transfer {ours_pmd} vs the pose mesh itself {pose_pmd}"
    );
}

#[test]
fn a_rigid_motion_of_the_targets_moves_the_identity_rigidly() {
    let kit = kit::load();
    let identity = kit::posed(&kit, 31, 2);
    let turn = Quat::from_rotation_z(2.4) * Quat::from_rotation_x(-0.7);
    let shift = Vec3::new(0.4, -1.2, 0.3);
    let moved: Vec<Vec3> = identity.iter().map(|p| turn * *p + shift).collect();
    for rings in 1..=MAX_RINGS {
        let options = RotationOptions {
            rings,
            ..RotationOptions::default()
        };
        let rt = RotationTransfer::new(&identity, kit.triangles(), options).unwrap();
        let out = rt.transfer(&moved, None).unwrap();
        let err = max_distance(&out, &moved);
        assert!(err < 1e-5, "rings {rings}: {err} m from the moved identity");
    }
}

/// `fraction` of the vertices (at random) get a target anywhere within half a metre of theirs.
fn spoil(points: &[Vec3], fraction: f64, seed: u64) -> (Vec<Vec3>, Vec<f32>) {
    let mut rng = SplitMix64::new(seed);
    let mut targets = points.to_vec();
    let mut confidence = vec![1.0f32; points.len()];
    for (t, c) in targets.iter_mut().zip(&mut confidence) {
        if rng.uniform() < fraction {
            let mut u = || rng.uniform() as f32 - 0.5;
            *t += Vec3::new(u(), u(), u());
            *c = 0.0;
        }
    }
    (targets, confidence)
}

#[test]
fn garbage_targets_with_zero_confidence_leave_the_result_close_to_the_clean_one() {
    let kit = kit::load();
    let pair = kit::benchmark_pairs(&kit, 1).remove(0);
    let rt =
        RotationTransfer::new(&pair.identity, kit.triangles(), RotationOptions::default()).unwrap();
    let clean = rt.transfer(&pair.pose, None).unwrap();
    let (garbage, confidence) = spoil(&pair.pose, 0.2, 3);
    let doubtful = confidence.iter().filter(|&&c| c == 0.0).count() as f64;
    assert!((doubtful / confidence.len() as f64 - 0.2).abs() < 0.02);

    let trusted = rt.transfer(&garbage, None).unwrap();
    let weighed = rt.transfer(&garbage, Some(&confidence)).unwrap();
    let (bad, good) = (
        mean_distance(&trusted, &clean),
        mean_distance(&weighed, &clean),
    );
    let worst = max_distance(&weighed, &clean);
    println!(
        "mean distance to the clean result: garbage trusted {bad:.4} m, with confidence {good:.5} m (max {worst:.4} m)"
    );
    assert!(good < 3e-3, "{good} m on average from the clean result");
    assert!(worst < 2e-2, "{worst} m at worst from the clean result");
    assert!(good < 0.1 * bad, "confidence helps: {bad} -> {good}");
    // The same confidences again reuse the cached factorization, and give the same result.
    assert_eq!(rt.transfer(&garbage, Some(&confidence)).unwrap(), weighed);
    let truth_pmd = pmd(&weighed, &pair.truth).unwrap();
    let clean_pmd = pmd(&clean, &pair.truth).unwrap();
    assert!(truth_pmd < 1.5 * clean_pmd, "{truth_pmd} vs {clean_pmd}");

    // Fallback targets take the doubtful vertices' data term: with the clean result as fallback
    // the result is the clean one, and the matrix is the prefactored one.
    let with_fallback = rt
        .transfer_with_fallback(&garbage, &confidence, &clean)
        .unwrap();
    let d = mean_distance(&with_fallback, &clean);
    assert!(d < good, "fallback {d} vs {good}");
    // Full confidence is the plain transfer.
    let ones = vec![1.0f32; clean.len()];
    assert!(max_distance(&rt.transfer(&pair.pose, Some(&ones)).unwrap(), &clean) < 1e-5);
}

#[test]
fn many_frames_in_parallel_are_the_frames_one_by_one() {
    let kit = kit::load();
    let identity = kit::posed(&kit, 32, 0);
    let rt = RotationTransfer::new(&identity, kit.triangles(), RotationOptions::default()).unwrap();
    let frames: Vec<Vec<Vec3>> = (1..4).map(|p| kit::posed(&kit, 35, p)).collect();
    let refs: Vec<&[Vec3]> = frames.iter().map(Vec::as_slice).collect();
    let many = rt.transfer_many(&refs).unwrap();
    for (f, m) in frames.iter().zip(&many) {
        assert_eq!(&rt.transfer(f, None).unwrap(), m);
    }
    fn is_sync<T: Sync + Send>(_: &T) {}
    is_sync(&rt);
}

#[test]
fn bad_input_is_an_error() {
    let (rings, around) = (6, 8);
    let triangles = npt_core::testing::tube_triangles(rings, around);
    let identity: Vec<Vec3> = (0..rings * around)
        .map(|k| {
            let t = (k % around) as f32 * std::f32::consts::TAU / around as f32;
            Vec3::new(t.cos(), t.sin(), (k / around) as f32 * 0.3)
        })
        .collect();
    let ok = RotationOptions::default();
    let bad_options = [
        RotationOptions { rings: 0, ..ok },
        RotationOptions {
            rings: MAX_RINGS + 1,
            ..ok
        },
        RotationOptions {
            smoothing: 0.0,
            ..ok
        },
        RotationOptions {
            smoothing: f64::NAN,
            ..ok
        },
        RotationOptions {
            confidence_threshold: 1.5,
            ..ok
        },
        RotationOptions {
            confidence_threshold: f32::NAN,
            ..ok
        },
    ];
    for options in bad_options {
        assert!(
            matches!(
                RotationTransfer::new(&identity, &triangles, options),
                Err(DeformError::Rings { .. }
                    | DeformError::Smoothing(_)
                    | DeformError::ConfidenceThreshold(_))
            ),
            "{options:?}"
        );
    }
    assert!(matches!(
        RotationTransfer::new(&identity, &[], ok),
        Err(DeformError::NoTriangles)
    ));
    let mut nan = identity.clone();
    nan[4].x = f32::NAN;
    assert!(matches!(
        RotationTransfer::new(&nan, &triangles, ok),
        Err(DeformError::NonFinite {
            input: Input::Identity,
            vertex: 4
        })
    ));

    let rt = RotationTransfer::new(&identity, &triangles, ok).unwrap();
    assert!(matches!(
        rt.transfer(&identity[1..], None),
        Err(DeformError::VertexCount {
            input: Input::Targets,
            ..
        })
    ));
    assert!(matches!(
        rt.transfer(&nan, None),
        Err(DeformError::NonFinite {
            input: Input::Targets,
            vertex: 4
        })
    ));
    let n = identity.len();
    assert!(matches!(
        rt.transfer(&identity, Some(&vec![1.0; n - 1])),
        Err(DeformError::VertexCount {
            input: Input::Confidence,
            ..
        })
    ));
    for value in [1.5, -0.1, f32::NAN] {
        let mut c = vec![1.0; n];
        c[7] = value;
        assert!(matches!(
            rt.transfer(&identity, Some(&c)),
            Err(DeformError::Confidence { vertex: 7, .. })
        ));
    }
    assert!(matches!(
        rt.transfer_with_fallback(&identity, &vec![0.5; n], &nan),
        Err(DeformError::NonFinite {
            input: Input::Fallback,
            vertex: 4
        })
    ));
    assert!(matches!(
        rt.transfer_many(&[&identity, &nan]),
        Err(DeformError::NonFinite { .. })
    ));
    // No confident vertex at all is not an error: every vertex falls back on its own targets.
    let zero = vec![0.0; n];
    let out = rt.transfer(&identity, Some(&zero)).unwrap();
    assert!(max_distance(&out, &identity) < 1e-4);
}

//! Against the committed kit: Anny's own posed meshes, batch posing, and the benchmark manifest.

use std::path::PathBuf;

use npt_body::{BenchmarkSet, Kit, PoseRef, PoseSet};

fn kit_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/kit/anny_kit.safetensors")
}

fn load() -> Kit {
    Kit::load(&kit_path()).expect("committed kit loads")
}

#[test]
fn reproduces_anny_reference_meshes() {
    let kit = load();
    assert!(!kit.checks().is_empty());
    for check in kit.checks() {
        let mesh = kit.posed(check.identity, check.pose).expect("posed");
        let max = mesh
            .positions
            .iter()
            .zip(&check.positions)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0f32, f32::max);
        println!(
            "identity {} in {:?}: max {:.3e} m",
            check.identity, check.pose, max
        );
        assert!(
            max <= 1e-5,
            "identity {} pose {:?}: {max} m from Anny",
            check.identity,
            check.pose
        );
    }
}

#[test]
fn posed_batch_equals_posed() {
    let kit = load();
    let requests: Vec<(usize, PoseRef)> = PoseSet::ALL
        .iter()
        .enumerate()
        .map(|(k, &set)| (k * 37 % kit.identity_count(), PoseRef::new(set, k * 11)))
        .collect();
    let batch = kit.posed_batch(&requests).expect("batch");
    for (&(i, p), mesh) in requests.iter().zip(&batch) {
        assert_eq!(mesh, &kit.posed(i, p).expect("posed"));
    }
    let bad = [
        (0, PoseRef::new(PoseSet::Seen, 0)),
        (kit.identity_count(), PoseRef::new(PoseSet::Seen, 0)),
    ];
    assert!(kit.posed_batch(&bad).is_err());
}

#[test]
fn sets_and_manifest_have_the_documented_sizes() {
    let kit = load();
    assert_eq!(kit.vertex_count(), 13718);
    assert_eq!(kit.triangles().len(), 27420);
    assert_eq!(kit.bone_count(), 104);
    let sizes: Vec<usize> = ["train", "test", "val", "train_ext"]
        .iter()
        .map(|s| kit.identity_set(s).map_or(0, <[usize]>::len))
        .collect();
    assert_eq!(sizes, [16, 14, 8, 120]);
    assert!(kit.identity_set("nope").is_none());
    assert_eq!(kit.pose_set_len(PoseSet::Seen), 400);
    assert!(kit.pose_set_len(PoseSet::Unseen) >= 100);
    assert!(kit.pose_set_len(PoseSet::WideUnseen) >= 100);
    assert!(kit.pose_set_len(PoseSet::TrainExt) >= 4000);

    let test = kit.identity_set("test").unwrap_or_default();
    let pairs = kit.benchmark();
    assert_eq!(pairs.len(), 216);
    for set in BenchmarkSet::ALL {
        let of_set: Vec<_> = pairs.iter().filter(|p| p.set == set).collect();
        assert_eq!(of_set.len(), 72, "{}", set.as_str());
        for p in of_set {
            assert!(test.contains(&p.identity) && test.contains(&p.pose_identity));
            assert_ne!(p.identity, p.pose_identity);
            assert_eq!(p.pose.set.as_str(), set.as_str());
            assert_eq!(p.identity_pose.set, PoseSet::Seen);
            assert_ne!(p.identity_pose, p.pose);
        }
    }
}

#[test]
fn out_of_range_requests_are_errors() {
    let kit = load();
    let len = kit.pose_set_len(PoseSet::Unseen);
    let err = kit
        .posed(0, PoseRef::new(PoseSet::Unseen, len))
        .unwrap_err();
    assert!(err.to_string().contains("unseen"), "{err}");
    assert!(kit.rest(kit.identity_count()).is_err());
    assert!(kit.posed_with(0, &[[0.0; 3]; 3], [0.0; 3]).is_err());
}

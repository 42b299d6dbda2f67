//! The rigged glTF export, read back through npt-core's glTF skinning and animation sampling, must
//! reproduce the kit's own posing: two independent paths from the same pose parameters.

use npt_body::{Keyframe, Kit, PoseRef, PoseSet};
use npt_mesh::UpAxis;
use npt_mesh::{load_pose_sequence, SequenceOptions};
use std::path::PathBuf;

fn kit() -> Kit {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/kit/anny_kit.safetensors");
    Kit::load(&p).expect("kit loads")
}

#[test]
fn skinned_export_samples_back_to_the_kits_poses() {
    let kit = kit();
    let keys = [
        Keyframe {
            time: 0.0,
            pose: PoseRef::new(PoseSet::Unseen, 0),
        },
        Keyframe {
            time: 1.0,
            pose: PoseRef::new(PoseSet::Unseen, 5),
        },
        Keyframe {
            time: 2.0,
            pose: PoseRef::new(PoseSet::WideUnseen, 2),
        },
    ];
    // Removed when `tmp` drops, also when an assertion fails.
    let tmp = tempfile::Builder::new()
        .prefix("npt-body-export-")
        .tempdir()
        .unwrap();
    let dir = tmp.path();
    for binary in [true, false] {
        let bytes = kit.skinned_gltf(7, &keys, "moves", binary).expect("export");
        let path = dir.join(if binary { "a.glb" } else { "a.gltf" });
        std::fs::write(&path, bytes).unwrap();
        let opts = SequenceOptions {
            fps: Some(2.0),
            ..Default::default()
        };
        let seq = load_pose_sequence(&path, &opts).expect("sample");
        assert_eq!(seq.name.as_deref(), Some("moves"));
        assert_eq!(seq.len(), 5, "0 to 2 s at 2 fps");
        assert_eq!(seq.triangles, kit.triangles());
        for (frame, key) in [(0usize, 0usize), (2, 1), (4, 2)] {
            let want = kit.posed(7, keys[key].pose).unwrap().positions;
            let got: Vec<_> = seq.frames[frame]
                .iter()
                .map(|&p| UpAxis::Y.to_network(p))
                .collect();
            let err = got
                .iter()
                .zip(&want)
                .map(|(a, b)| (*a - *b).length())
                .fold(0.0f32, f32::max);
            assert!(err < 2e-5, "frame {frame}: max error {err} m");
        }
        // Between keys the pose is an interpolation: different from both neighbours.
        let mid: Vec<_> = seq.frames[1]
            .iter()
            .map(|&p| UpAxis::Y.to_network(p))
            .collect();
        let a = kit.posed(7, keys[0].pose).unwrap().positions;
        let d = mid
            .iter()
            .zip(&a)
            .map(|(x, y)| (*x - *y).length())
            .fold(0.0f32, f32::max);
        assert!(
            d > 1e-3,
            "frame at 0.5 s moved away from the first key ({d})"
        );
    }
}

#[test]
fn export_rejects_unordered_keys() {
    let kit = kit();
    let k = Keyframe {
        time: 1.0,
        pose: PoseRef::new(PoseSet::Seen, 0),
    };
    assert!(kit.skinned_gltf(0, &[k, k], "x", true).is_err());
    assert!(kit.skinned_gltf(0, &[], "x", true).is_err());
}

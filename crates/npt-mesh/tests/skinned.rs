//! The skinned-mesh writer (`skinned_to_gltf_bytes`), read back through npt's own glTF skinning
//! and animation sampling: every frame is the linear blend skinning of the bind pose by the
//! joints' tracks, for both compressions and both containers; bad input is an error.

use glam::{Mat4, Quat, Vec3};
use npt_mesh::gltf::{skinned_to_gltf_bytes, Joint, JointAnimation, Skin};
use npt_mesh::{load_pose_sequence, Compression, Mesh, SequenceOptions};

/// A bar of 2 x 11 vertices along X, 0 to 2 m, on six joints in a chain (at x = 0, 0.4, ...,
/// 2.0), each vertex weighted between its two nearest joints; every third also a little on three
/// others (up to five influences: the second JOINTS/WEIGHTS set, sparse), every fifth twice on
/// one joint (to be merged).
fn bar() -> (Mesh, Skin) {
    let mut positions = Vec::new();
    for i in 0..=10 {
        let x = i as f32 * 0.2;
        positions.push(Vec3::new(x, 0.0, 0.0));
        positions.push(Vec3::new(x, 0.1, 0.05));
    }
    let triangles = (0..10u32)
        .flat_map(|i| {
            [
                [2 * i, 2 * i + 2, 2 * i + 1],
                [2 * i + 1, 2 * i + 2, 2 * i + 3],
            ]
        })
        .collect();
    let mesh = Mesh::new(positions.clone(), triangles).unwrap();
    let joints = (0..6usize)
        .map(|c| Joint {
            name: format!("joint{c}"),
            parent: c.checked_sub(1),
            translation: Vec3::new(if c == 0 { 0.0 } else { 0.4 }, 0.0, 0.0),
            rotation: Quat::IDENTITY,
            inverse_bind: Mat4::from_translation(Vec3::new(-0.4 * c as f32, 0.0, 0.0)),
        })
        .collect();
    let influences = positions
        .iter()
        .enumerate()
        .map(|(v, p)| {
            let t = (p.x / 0.4).clamp(0.0, 5.0);
            let a = (t.floor() as u16).min(4);
            let f = t - f32::from(a);
            let mut inf = vec![(a, 1.0 - f), (a + 1, f)];
            if v % 3 == 0 {
                inf.extend(
                    (0..6u16)
                        .filter(|j| *j != a && *j != a + 1)
                        .take(3)
                        .map(|j| (j, 0.04)),
                );
            }
            if v % 5 == 0 {
                inf.push((a, 0.03));
            }
            inf
        })
        .collect();
    (
        mesh,
        Skin {
            joints,
            influences,
            max_influences: 8,
        },
    )
}

/// Three frames: the joints bend by 0, 20 and 45 degrees about Z in turn with twists about X,
/// the root moves up.
fn animation(skin: &Skin) -> JointAnimation {
    let times = vec![0.0, 0.5, 1.0];
    let mut rotations = Vec::new();
    let mut translations = Vec::new();
    for (k, a) in [0.0f32, 20.0, 45.0].into_iter().enumerate() {
        rotations.push(
            (0..6)
                .map(|c| {
                    if c % 2 == 1 {
                        Quat::from_rotation_z(a.to_radians())
                    } else {
                        Quat::from_rotation_x((a * 0.5).to_radians())
                    }
                })
                .collect(),
        );
        let mut t: Vec<Vec3> = skin.joints.iter().map(|j| j.translation).collect();
        t[0] = Vec3::new(0.0, 0.1 * k as f32, 0.0);
        translations.push(t);
    }
    JointAnimation {
        name: "bend".into(),
        times,
        rotations,
        translations,
    }
}

/// What a player computes for frame `k`: world = parent world * local, skin = world * IBM.
fn skinned(mesh: &Mesh, skin: &Skin, anim: &JointAnimation, k: usize) -> Vec<Vec3> {
    let mut world: Vec<Mat4> = Vec::new();
    for (c, j) in skin.joints.iter().enumerate() {
        let local = Mat4::from_rotation_translation(anim.rotations[k][c], anim.translations[k][c]);
        world.push(j.parent.map_or(local, |p| world[p] * local));
    }
    let inf = skin.written_influences();
    mesh.positions
        .iter()
        .zip(&inf)
        .map(|(p, inf)| {
            inf.iter()
                .map(|&(j, w)| {
                    (world[j as usize] * skin.joints[j as usize].inverse_bind).transform_point3(*p)
                        * w
                })
                .sum()
        })
        .collect()
}

/// The JSON part of a .glb or .gltf.
fn gltf_json(bytes: &[u8], binary: bool) -> serde_json::Value {
    let text = if binary {
        let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
        &bytes[20..20 + len]
    } else {
        bytes
    };
    serde_json::from_slice(text).unwrap()
}

#[test]
fn every_frame_reads_back_as_the_skinning_of_the_bind_pose() {
    let (mesh, skin) = bar();
    let anim = animation(&skin);
    let dir = tempfile::Builder::new()
        .prefix("npt-mesh-skinned-")
        .tempdir()
        .unwrap();
    for (compress, tolerance) in [(Compression::None, 1e-5), (Compression::Quantize, 2e-4)] {
        for binary in [true, false] {
            let bytes = skinned_to_gltf_bytes(&mesh, &skin, &anim, binary, compress).unwrap();
            let path = dir.path().join(if binary { "bar.glb" } else { "bar.gltf" });
            std::fs::write(&path, &bytes).unwrap();
            let seq = load_pose_sequence(
                &path,
                &SequenceOptions {
                    fps: Some(2.0),
                    ..Default::default()
                },
            )
            .unwrap();
            assert_eq!(seq.name.as_deref(), Some("bend"));
            assert_eq!(seq.len(), 3);
            assert_eq!(seq.triangles, mesh.triangles);
            for k in 0..3 {
                let want = skinned(&mesh, &skin, &anim, k);
                let err = seq.frames[k]
                    .iter()
                    .zip(&want)
                    .map(|(a, b)| a.distance(*b))
                    .fold(0.0f32, f32::max);
                assert!(err < tolerance, "{compress:?} frame {k}: {err} m");
            }
            // The bend moved the far end: not the bind pose.
            assert!(seq.frames[2][21].distance(mesh.positions[21]) > 0.5);
            // The second JOINTS/WEIGHTS set is stored sparse (only a quarter of the vertices).
            let json = gltf_json(&bytes, binary);
            let weights1 = json["meshes"][0]["primitives"][0]["attributes"]["WEIGHTS_1"]
                .as_u64()
                .unwrap() as usize;
            assert!(json["accessors"][weights1]["sparse"]["count"].as_u64() > Some(0));
        }
    }
}

#[test]
fn influences_are_the_strongest_renormalised_in_sets_of_four() {
    let (_, mut skin) = bar();
    let all = skin.written_influences();
    assert!(all.iter().all(|v| v.len() == 8));
    for v in &all {
        let sum: f32 = v.iter().map(|x| x.1).sum();
        assert!((sum - 1.0).abs() < 1e-6);
        assert!(
            v.windows(2).all(|w| w[0].1 >= w[1].1),
            "strongest first: {v:?}"
        );
    }
    let nonzero = |v: &[(u16, f32)]| v.iter().filter(|x| x.1 > 0.0).count();
    // Vertex 3 (x = 0.2): half on joints 0 and 1, a little on three more: five influences.
    assert_eq!(nonzero(&all[3]), 5);
    // Vertex 5 (x = 0.4): joint 1 twice (1.0 and 0.03), merged into one slot.
    assert_eq!(nonzero(&all[5]), 1);
    assert_eq!(all[5][0], (1, 1.0));
    skin.max_influences = 2;
    let two = skin.written_influences();
    assert_eq!(two[3].len(), 4);
    assert_eq!((two[3][0].0, two[3][1].0), (0, 1));
    assert!((two[3][0].1 + two[3][1].1 - 1.0).abs() < 1e-6);
    assert_eq!(&two[3][2..], &[(0, 0.0), (0, 0.0)]);
}

#[test]
fn bad_skins_and_animations_are_errors() {
    let (mesh, skin) = bar();
    let anim = animation(&skin);
    let write = |s: &Skin, a: &JointAnimation| {
        skinned_to_gltf_bytes(&mesh, s, a, true, Compression::None).map(|_| ())
    };
    assert!(write(&skin, &anim).is_ok());
    let mut s = skin.clone();
    s.joints[0].parent = Some(2);
    assert!(write(&s, &anim).unwrap_err().contains("parent"));
    let mut s = skin.clone();
    s.influences.pop();
    assert!(write(&s, &anim).is_err());
    let mut s = skin.clone();
    s.influences[3] = vec![(7, 1.0)];
    assert!(write(&s, &anim).unwrap_err().contains("joint 7"));
    let mut s = skin.clone();
    s.influences[3] = vec![(0, 0.0)];
    assert!(write(&s, &anim).is_err());
    let mut a = anim.clone();
    a.times[2] = 0.5;
    assert!(write(&skin, &a).unwrap_err().contains("increase"));
    let mut a = anim.clone();
    a.rotations[1][1] = Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0);
    assert!(write(&skin, &a).is_err());
    let mut a = anim.clone();
    a.translations.pop();
    assert!(write(&skin, &a).is_err());
}

//! glTF and OBJ beyond static positions: materials, welding, animation sampling, and bad files.

use glam::{Quat, Vec3};
use npt_mesh::gltf::{load_gltf_sequence, GltfBuilder};
use npt_mesh::{load_mesh, save_mesh, Material, Mesh, SequenceOptions, Surface};
use serde_json::json;
use std::path::Path;

/// A fresh directory for one test, removed when the returned guard drops.
fn tmpdir() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("npt-mesh-gltf-")
        .tempdir()
        .unwrap()
}

/// A 1x1 PNG.
const PNG: &[u8] = include_bytes!("../../../tests/data/texture.png");

/// Two quads with two materials, one textured.
pub fn dressed() -> Mesh {
    let positions = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(1.0, 0.0, 1.0),
    ];
    let mut m = Mesh::new(positions, vec![[0, 1, 2], [0, 2, 3], [0, 1, 5], [0, 5, 4]]).unwrap();
    m.uvs = Some(
        (0..6)
            .map(|i| glam::Vec2::new(i as f32 / 6.0, 0.25))
            .collect(),
    );
    let mut s = Surface::default();
    s.materials.push(Material {
        name: Some("skin".into()),
        base_color_factor: [0.9, 0.7, 0.6, 1.0],
        roughness_factor: 0.6,
        metallic_factor: 0.0,
        base_color_texture: Some(npt_mesh::Image {
            bytes: PNG.to_vec(),
            mime_type: "image/png".into(),
        }),
        ..Material::default()
    });
    s.materials.push(Material {
        name: Some("cloth".into()),
        double_sided: true,
        ..Material::default()
    });
    s.push_group(0, 2, Some(0));
    s.push_group(2, 2, Some(1));
    m.surface = s;
    m
}

#[test]
fn materials_textures_and_uvs_survive_gltf_round_trips() {
    let m = dressed();
    let dir = tmpdir();
    for ext in ["glb", "gltf"] {
        let p = dir.path().join(format!("dressed.{ext}"));
        save_mesh(&m, &p).unwrap();
        let back = load_mesh(&p).unwrap();
        assert_eq!(back.positions, m.positions);
        assert_eq!(back.triangles, m.triangles);
        assert_eq!(back.uvs, m.uvs);
        assert_eq!(back.surface.groups, m.surface.groups, "{ext}");
        assert_eq!(back.surface.materials, m.surface.materials, "{ext}");
    }
}

#[test]
fn obj_material_runs_and_library_are_kept() {
    let tmp = tmpdir();
    let dir = tmp.path().join("objmat");
    std::fs::create_dir_all(&dir).unwrap();
    let src = dir.join("in.obj");
    std::fs::write(
        &src,
        "mtllib body.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl skin\nf 1 2 3\nusemtl hair\nf 1 3 4\nusemtl skin\nf 1 2 4\n",
    )
    .unwrap();
    let m = load_mesh(&src).unwrap();
    assert_eq!(m.surface.materials.len(), 2);
    assert_eq!(m.surface.groups.len(), 3);
    let out = dir.join("out.obj");
    save_mesh(&m, &out).unwrap();
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(
        text.contains(&format!("mtllib {}", dir.join("body.mtl").display())),
        "{text}"
    );
    assert_eq!(text.matches("usemtl skin").count(), 2);
    let again = load_mesh(&out).unwrap();
    assert_eq!(again.surface.groups, m.surface.groups);
}

/// One triangle under node 1, which is animated (translation LINEAR, rotation STEP, scale
/// CUBICSPLINE) — `values` lets tests break the file.
fn animated(times: &[f32], positions: &[Vec3]) -> Vec<u8> {
    let mut b = GltfBuilder::new();
    let pos = b.push_vec3(positions, true);
    let idx = b.push_indices(&[[0, 1, 2], [1, 3, 2]]);
    let input = b.push_f32(times, "SCALAR", None, true);
    let n = times.len();
    let tr: Vec<f32> = (0..n).flat_map(|k| [k as f32, 0.0, 0.0]).collect();
    let rot: Vec<f32> = (0..n)
        .flat_map(|k| Quat::from_rotation_z(k as f32 * 0.5).to_array())
        .collect();
    // Cubic spline: in-tangent, value, out-tangent per key; zero tangents.
    let sc: Vec<f32> = (0..n)
        .flat_map(|k| [0.0, 0.0, 0.0, 1.0 + k as f32, 1.0, 1.0, 0.0, 0.0, 0.0])
        .collect();
    let (t, r, s) = (
        b.push_f32(&tr, "VEC3", None, false),
        b.push_f32(&rot, "VEC4", None, false),
        b.push_f32(&sc, "VEC3", None, false),
    );
    let root = json!({
        "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"children": [1], "translation": [0.0, 10.0, 0.0]}, {"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": pos}, "indices": idx}]}],
        "animations": [{"name": "move", "samplers": [
            {"input": input, "output": t, "interpolation": "LINEAR"},
            {"input": input, "output": r, "interpolation": "STEP"},
            {"input": input, "output": s, "interpolation": "CUBICSPLINE"}],
          "channels": [
            {"sampler": 0, "target": {"node": 1, "path": "translation"}},
            {"sampler": 1, "target": {"node": 1, "path": "rotation"}},
            {"sampler": 2, "target": {"node": 1, "path": "scale"}}]}],
    });
    b.finish(root, true)
}

#[test]
fn node_animation_is_sampled_with_each_interpolation() {
    let tri = [Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(1.0, 1.0, 0.0)];
    let dir = tmpdir();
    let p = dir.path().join("anim.glb");
    std::fs::write(&p, animated(&[0.0, 1.0], &tri)).unwrap();
    let seq = load_gltf_sequence(
        &p,
        &SequenceOptions {
            fps: Some(4.0),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(seq.len(), 5);
    assert_eq!(seq.times, vec![0.0, 0.25, 0.5, 0.75, 1.0]);
    for (f, &t) in seq.times.iter().enumerate() {
        // Translation linear in t, rotation stepped (0 until the last key), scale x Hermite with
        // zero tangents: 1 + (3u^2 - 2u^3); parent node lifts by 10 in y.
        let sx = 1.0 + (3.0 * t * t - 2.0 * t * t * t);
        let rot = if t < 1.0 { 0.0 } else { 0.5 };
        let m = glam::Mat4::from_translation(Vec3::new(0.0, 10.0, 0.0))
            * glam::Mat4::from_scale_rotation_translation(
                Vec3::new(sx, 1.0, 1.0),
                Quat::from_rotation_z(rot),
                Vec3::new(t, 0.0, 0.0),
            );
        for (v, q) in seq.frames[f].iter().zip(&tri) {
            assert!(
                (*v - m.transform_point3(*q)).length() < 1e-5,
                "frame {f}: {v} vs {}",
                m.transform_point3(*q)
            );
        }
    }
    let part = load_gltf_sequence(
        &p,
        &SequenceOptions {
            fps: Some(10.0),
            start: Some(0.2),
            end: Some(0.5),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(part.len(), 4, "0.2, 0.3, 0.4, 0.5 s");
}

fn err_of(dir: &Path, name: &str, bytes: &[u8], opts: &SequenceOptions) -> String {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    let e = load_gltf_sequence(&p, opts).unwrap_err().to_string();
    assert!(e.contains(name), "error names the file: {e}");
    e
}

#[test]
fn bad_animations_and_meshes_are_clear_errors() {
    let tri = [Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(1.0, 1.0, 0.0)];
    let d = SequenceOptions::default();
    let tmp = tmpdir();
    let dir = tmp.path();
    let e = err_of(dir, "backwards.glb", &animated(&[1.0, 0.5], &tri), &d);
    assert!(e.contains("increasing"), "{e}");
    let e = err_of(
        dir,
        "noanim.glb",
        &animated(&[0.0, 1.0], &tri),
        &SequenceOptions {
            animation: Some("dance".into()),
            ..d.clone()
        },
    );
    assert!(
        e.contains("no animation \"dance\"") && e.contains("move"),
        "{e}"
    );
    let e = err_of(
        dir,
        "fps.glb",
        &animated(&[0.0, 1.0], &tri),
        &SequenceOptions {
            fps: Some(0.0),
            ..d.clone()
        },
    );
    assert!(e.contains("frame rate"), "{e}");
    let e = err_of(dir, "many.glb", &animated(&[0.0, 1.0e6], &tri), &d);
    assert!(e.contains("more than"), "{e}");
    let e = err_of(
        dir,
        "nan.glb",
        &animated(&[0.0, 1.0], &[Vec3::ZERO, Vec3::NAN, Vec3::Y, Vec3::ONE]),
        &d,
    );
    assert!(e.contains("non-finite"), "{e}");

    // Lines only: no triangles to transfer.
    let mut b = GltfBuilder::new();
    let pos = b.push_vec3(&tri, true);
    let lines = b.finish(
        json!({"scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": pos}, "mode": 1}]}]}),
        true,
    );
    let p = dir.join("lines.glb");
    std::fs::write(&p, lines).unwrap();
    let e = load_mesh(&p).unwrap_err().to_string();
    assert!(e.contains("lines.glb") && e.contains("no triangle"), "{e}");

    // Index out of range.
    let mut b = GltfBuilder::new();
    let pos = b.push_vec3(&tri, true);
    let idx = b.push_indices(&[[0, 1, 2], [0, 1, 7]]);
    let bad = b.finish(
        json!({"scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": pos}, "indices": idx}]}]}),
        true,
    );
    let p = dir.join("range.glb");
    std::fs::write(&p, bad).unwrap();
    let e = load_mesh(&p).unwrap_err().to_string();
    assert!(e.contains("range.glb") && e.contains("out of range"), "{e}");

    // A skinned vertex naming a joint the skin does not have.
    let mut b = GltfBuilder::new();
    let pos = b.push_vec3(&tri, true);
    let joints: Vec<u16> = vec![0, 0, 0, 0, 5, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0];
    let j = b.push_ints(bytemuck::cast_slice(&joints), 5123, "VEC4", 4, None);
    let w = b.push_f32(&[1.0, 0.0, 0.0, 0.0].repeat(4), "VEC4", None, false);
    let skinned = b.finish(json!({"scenes": [{"nodes": [0, 1]}], "nodes": [{"mesh": 0, "skin": 0}, {}],
        "skins": [{"joints": [1]}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": pos, "JOINTS_0": j, "WEIGHTS_0": w}}]}]}), true);
    let p = dir.join("joint.glb");
    std::fs::write(&p, skinned).unwrap();
    let e = load_mesh(&p).unwrap_err().to_string();
    assert!(e.contains("joint.glb") && e.contains("joint 5"), "{e}");
}

/// Reads a GLB's JSON chunk (without the gltf crate's validation, which refuses required
/// extensions it does not know).
fn glb_json(bytes: &[u8]) -> serde_json::Value {
    let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    serde_json::from_slice(&bytes[20..20 + len]).unwrap()
}

/// The sample identity (a kit body, Z up) and its bounding box.
fn sample_body() -> (Mesh, Vec3, Vec3) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let base = load_mesh(&root.join("assets/samples/identity.obj")).unwrap();
    let (lo, hi) = base.positions.iter().fold(
        (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
        |(a, b), p| (a.min(*p), b.max(*p)),
    );
    (base, lo, hi)
}

#[test]
fn quantized_glb_reads_back_within_its_step_and_keeps_turned_normals_exact() {
    use npt_mesh::gltf::{sequence_to_gltf_bytes, to_gltf_bytes, Compression};
    let (base, lo, hi) = sample_body();
    let centre = (lo + hi) * 0.5;
    // Frame 0: a small sway (normal deltas fit int8); frame 1: the body turned round (normals
    // flip, deltas reach -2, beyond what one int8 target holds).
    let sway: Vec<Vec3> = base
        .positions
        .iter()
        .map(|p| *p + Vec3::new(0.02 * p.y, 0.0, 0.01))
        .collect();
    let turn = Quat::from_rotation_y(std::f32::consts::PI);
    let turned: Vec<Vec3> = base
        .positions
        .iter()
        .map(|p| centre + turn * (*p - centre))
        .collect();
    let frames = vec![sway, turned];
    let times = [0.0, 0.5];
    let dir = tmpdir();
    let mut sizes = Vec::new();
    for compress in [Compression::None, Compression::Quantize] {
        let bytes = sequence_to_gltf_bytes(&base, &frames, &times, "clip", true, compress).unwrap();
        sizes.push(bytes.len());
        let json = glb_json(&bytes);
        let quantized = compress == Compression::Quantize;
        assert_eq!(
            json["extensionsRequired"].as_array().is_some(),
            quantized,
            "{json}"
        );
        let prim = &json["meshes"][0]["primitives"][0];
        let kind = |a: &serde_json::Value| {
            json["accessors"][a.as_u64().unwrap() as usize]["componentType"].clone()
        };
        let (short, byte, float) = (json!(5122), json!(5120), json!(5126));
        let targets = prim["targets"].as_array().unwrap();
        if quantized {
            assert_eq!(kind(&prim["attributes"]["POSITION"]), short);
            assert_eq!(kind(&prim["attributes"]["NORMAL"]), byte);
            for t in targets {
                assert_eq!(kind(&t["POSITION"]), short);
                assert_eq!(kind(&t["NORMAL"]), byte);
            }
            // The sway fits one target; the turn needs a second, normal-only one, sparse over
            // the vertices whose normal deltas left [-1, 1], and weight 1 at the same key.
            assert_eq!(targets.len(), 3);
            let names = &json["meshes"][0]["extras"]["targetNames"];
            assert_eq!(names[2], "frame_00001_normals");
            let rest = &json["accessors"][targets[2]["NORMAL"].as_u64().unwrap() as usize];
            let entries = rest["sparse"]["count"].as_u64().unwrap() as usize;
            assert!(entries > 0 && entries < base.vertex_count(), "{rest}");
            let weights = &json["accessors"][json["animations"][0]["samplers"][0]["output"]
                .as_u64()
                .unwrap() as usize];
            assert_eq!(weights["count"], 2 * 3);
        } else {
            assert_eq!(targets.len(), 2);
            assert_eq!(kind(&targets[1]["NORMAL"]), float);
        }
        let p = dir.path().join("seq.glb");
        std::fs::write(&p, &bytes).unwrap();
        let seq = load_gltf_sequence(
            &p,
            &SequenceOptions {
                fps: Some(2.0),
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(seq.len(), 2);
        // The step is (extent + displacement) / 32767 per axis: 1.7 m body, 0.6 m turn -> ~0.1 mm.
        let tol = if quantized { 1.5e-4 } else { 1e-6 };
        for (got, want) in seq.frames.iter().zip(&frames) {
            let worst = got
                .iter()
                .zip(want)
                .map(|(a, b)| (*a - *b).abs().max_element())
                .fold(0.0f32, f32::max);
            assert!(worst < tol, "{compress:?}: {worst} m off");
        }
        let still = to_gltf_bytes(&base, true, compress);
        let s = dir.path().join("still.glb");
        std::fs::write(&s, &still).unwrap();
        let back = load_mesh(&s).unwrap();
        let worst = back
            .positions
            .iter()
            .zip(&base.positions)
            .map(|(a, b)| (*a - *b).abs().max_element())
            .fold(0.0f32, f32::max);
        assert!(worst < tol, "static {compress:?}: {worst} m off");
        let normals = back.normals.unwrap();
        assert!(normals.iter().all(|n| (n.length() - 1.0).abs() < 0.02));
    }
    // Vertex data (the triangle indices are the same u32s in both): float 24 bytes per vertex for
    // the base and each frame (72); quantized 12 each (36), plus the shared zero positions (8) and
    // the turned frame's sparse remainder (7 bytes per entry: a u32 index, three int8).
    let indices = 12 * base.triangles.len();
    let (q, f) = (sizes[1] - indices, sizes[0] - indices);
    assert!(
        (q as f64) < 0.75 * f as f64,
        "quantized {q} vs float {f} bytes of vertex data"
    );
}

/// Smooth motion: odd frames are stored as the mean of their neighbours plus an int8 residual, at
/// a third of a full frame's bytes and a full frame's precision; jerky motion keeps full frames.
#[test]
fn smooth_animation_stores_in_between_frames_compactly_at_full_precision() {
    use npt_mesh::gltf::{sequence_to_gltf_bytes, Compression};
    let (base, lo, hi) = sample_body();
    let centre = (lo + hi) * 0.5;
    // 33 frames at 32 fps (key times exact in binary): a twist about the body's (Z) axis that
    // grows with height, and a sway; or the same shaking by 2 cm each way on alternate frames.
    let fps = 32.0f32;
    let times: Vec<f32> = (0..33).map(|k| k as f32 / fps).collect();
    let pose = |t: f32, jitter: Vec3| -> Vec<Vec3> {
        let a = 0.6 * (std::f32::consts::TAU * 0.75 * t).sin();
        base.positions
            .iter()
            .map(|p| {
                let h = (p.z - lo.z) / (hi.z - lo.z);
                centre
                    + Quat::from_rotation_z(a * h) * (*p - centre)
                    + Vec3::new(0.1 * (3.0 * t).sin(), 0.0, 0.0)
                    + jitter
            })
            .collect()
    };
    let smooth: Vec<Vec<Vec3>> = times.iter().map(|&t| pose(t, Vec3::ZERO)).collect();
    let jerky: Vec<Vec<Vec3>> = times
        .iter()
        .enumerate()
        .map(|(k, &t)| {
            let j = if k.is_multiple_of(2) { 0.02 } else { -0.02 };
            pose(t, Vec3::new(j, -j, 0.5 * j))
        })
        .collect();
    let dir = tmpdir();
    for (label, frames) in [("smooth", &smooth), ("jerky", &jerky)] {
        let encode = |c| sequence_to_gltf_bytes(&base, frames, &times, "clip", true, c).unwrap();
        let bytes = encode(Compression::Quantize);
        let sizes = [encode(Compression::None).len(), bytes.len()];
        let json = glb_json(&bytes);
        let names: Vec<String> = json["meshes"][0]["extras"]["targetNames"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_str().unwrap().to_string())
            .collect();
        let residuals = names.iter().filter(|n| n.ends_with("_residual")).count();
        let full = names
            .iter()
            .filter(|n| n.len() == "frame_00000".len())
            .count();
        let indices = 12 * base.triangles.len();
        let ratio = (sizes[1] - indices) as f64 / (sizes[0] - indices) as f64;
        if label == "smooth" {
            // 16 odd frames between two others; each one written as a mean is one fewer full frame.
            assert!(residuals >= 12, "{label}: {names:?}");
            assert_eq!(full + residuals, 33, "{label}: {names:?}");
            assert!(
                ratio <= 0.45,
                "{label}: quantized/float vertex data {ratio:.3}"
            );
            // STEP keys: every target's weight at each of the 33 frames (how they make each
            // frame is checked by reading the frames back below).
            let t = names.len();
            let weights = &json["accessors"][json["animations"][0]["samplers"][0]["output"]
                .as_u64()
                .unwrap() as usize];
            assert_eq!(weights["count"], 33 * t);
        } else {
            assert_eq!(residuals, 0, "{label}: {names:?}");
            assert_eq!(full, 33, "{label}: {names:?}");
        }
        let p = dir.path().join(format!("{label}.glb"));
        std::fs::write(&p, &bytes).unwrap();
        let seq = load_gltf_sequence(
            &p,
            &SequenceOptions {
                fps: Some(fps),
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(seq.len(), 33);
        // The int16 step: the node scale is the larger of the base's reach about its box centre
        // and the largest displacement component.
        let reach = base
            .positions
            .iter()
            .map(|p| (*p - centre).abs().max_element())
            .fold(0.0f32, f32::max);
        let scale = frames
            .iter()
            .flat_map(|f| {
                f.iter()
                    .zip(&base.positions)
                    .map(|(a, b)| (*a - *b).abs().max_element())
            })
            .fold(reach, f32::max);
        let tol = 0.5 * scale / 32767.0 + 2e-6;
        for (k, (got, want)) in seq.frames.iter().zip(frames.iter()).enumerate() {
            let worst = got
                .iter()
                .zip(want)
                .map(|(a, b)| (*a - *b).abs().max_element())
                .fold(0.0f32, f32::max);
            assert!(
                worst <= tol,
                "{label} frame {k}: {worst} m off (bound {tol})"
            );
        }
    }
}

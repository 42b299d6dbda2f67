//! Bad mesh files give a typed error that names the problem, never a panic.

use glam::Vec3;
use npt_mesh::{load_mesh, save_mesh, Mesh};
use std::path::{Path, PathBuf};

/// A fresh directory for one test, removed when the returned guard drops.
fn tmpdir() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("npt-mesh-tests-")
        .tempdir()
        .unwrap()
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn mesh_err(dir: &Path, name: &str, text: &str) -> String {
    let p = write(dir, name, text);
    let e = load_mesh(&p).unwrap_err().to_string();
    assert!(e.contains(name), "error should name the file: {e}");
    e
}

#[test]
fn bad_obj_files() {
    let tmp = tmpdir();
    let dir = tmp.path();
    assert!(mesh_err(dir, "empty.obj", "").contains("no vertices"));
    let e = mesh_err(
        dir,
        "nan.obj",
        "v 0 0 0\nv 1 0 0\nv 0 nan 0\nv 0 0 1\nf 1 2 3\n",
    );
    assert!(e.contains("non-finite") || e.contains("invalid"), "{e}");
    let e = mesh_err(
        dir,
        "range.obj",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 9\n",
    );
    assert!(!e.is_empty());
    let e = mesh_err(
        dir,
        "lines.obj",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nl 1 2\n",
    );
    assert!(e.contains("no triangles"), "{e}");
    let e = mesh_err(dir, "few.obj", "v 0 0 0\nf 1 1 1\n");
    assert!(e.contains("at least"), "{e}");
}

#[test]
fn unknown_extension() {
    let dir = tmpdir();
    let p = write(dir.path(), "mesh.stl", "solid");
    assert!(load_mesh(&p)
        .unwrap_err()
        .to_string()
        .contains("unsupported"));
}

fn tetra() -> Mesh {
    let mut m = Mesh::new(
        vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z, Vec3::splat(0.3)],
        vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 4]],
    )
    .unwrap();
    m.uvs = Some(
        (0..5)
            .map(|i| glam::Vec2::new(i as f32 * 0.1, 0.5))
            .collect(),
    );
    m
}

#[test]
fn obj_gltf_glb_round_trip() {
    let m = tetra();
    let dir = tmpdir();
    for ext in ["obj", "gltf", "glb"] {
        let p = dir.path().join(format!("rt.{ext}"));
        save_mesh(&m, &p).unwrap();
        let back = load_mesh(&p).unwrap();
        assert_eq!(back.positions, m.positions, "{ext}");
        assert_eq!(back.triangles, m.triangles, "{ext}");
        assert_eq!(back.uvs, m.uvs, "{ext}");
    }
}

#[test]
fn truncated_glb_and_missing_buffer() {
    let m = tetra();
    let tmp = tmpdir();
    let dir = tmp.path();
    let p = dir.join("whole.glb");
    save_mesh(&m, &p).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    for cut in [4, 20, bytes.len() / 2, bytes.len() - 3] {
        let q = dir.join("cut.glb");
        std::fs::write(&q, &bytes[..cut]).unwrap();
        let e = load_mesh(&q).unwrap_err().to_string();
        assert!(e.contains("cut.glb"), "{e}");
    }
    let gltf = r#"{"asset":{"version":"2.0"},"buffers":[{"byteLength":48,"uri":"missing.bin"}],
        "bufferViews":[{"buffer":0,"byteLength":48}],
        "accessors":[{"bufferView":0,"componentType":5126,"count":4,"type":"VEC3","min":[0,0,0],"max":[1,1,1]}],
        "meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],"nodes":[{"mesh":0}],"scenes":[{"nodes":[0]}]}"#;
    let e = mesh_err(dir, "nobuf.gltf", gltf);
    assert!(e.contains("buffer"), "{e}");
}

/// Inputs that once crashed a reader (found by `cargo fuzz`, see docs/FUZZING.md) now give errors.
#[test]
fn fuzz_regressions_give_errors_not_panics() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/fuzz");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        let bytes = std::fs::read(&p).unwrap();
        let fake = std::path::Path::new("/nonexistent-npt/input.glb");
        let r = match npt_mesh::extension_of(&p).as_str() {
            "obj" => npt_mesh::parse_obj(&bytes, fake).map(|_| ()),
            _ => npt_mesh::gltf::parse_gltf(&bytes, fake, None).map(|_| ()),
        };
        assert!(r.is_err(), "{} should be rejected", p.display());
        n += 1;
    }
    assert!(n > 0);
}

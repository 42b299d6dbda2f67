//! Issue-4 workflows end to end: an animated, skinned glTF onto a mesh of another topology (checked
//! by the Khronos validator), batches that survive bad inputs, skip what exists, and shard.

use glam::Vec3;
use npt_geom::metrics::mean_vertex_distance;
use npt_mesh::UpAxis;
use npt_mesh::{load_mesh, save_mesh, Image, Material, Surface};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

mod common;
use common::{npt, root, text, tmpdir};

/// The Khronos validator's report (installed by `.ci/run` / `cargo xtask ci` with npm).
fn validate(file: &Path) -> Value {
    let script = root().join("tools/gltf-validator/validate.mjs");
    let out = Command::new("node")
        .arg(&script)
        .arg(file)
        .output()
        .expect("node runs (install Node.js, then `npm ci --prefix tools/gltf-validator`)");
    let line = String::from_utf8_lossy(&out.stdout)
        .lines()
        .next()
        .unwrap_or("")
        .to_owned();
    serde_json::from_str(&line).unwrap_or_else(|_| {
        panic!(
            "no validator report for {}: {}{}",
            file.display(),
            line,
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

/// three.js's GLTFLoader on `file`, its animation played to `time`: what it built and world
/// positions/normals of `vertices` (tools/gltf-validator/three_load.mjs).
fn three_load(file: &Path, time: f32, vertices: &[usize]) -> Value {
    let script = root().join("tools/gltf-validator/three_load.mjs");
    let out = Command::new("node")
        .arg(&script)
        .arg(file)
        .arg(time.to_string())
        .args(vertices.iter().map(|v| v.to_string()))
        .output()
        .expect("node runs (`npm ci --prefix tools/gltf-validator`)");
    let line = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(line.lines().next().unwrap_or(""))
        .unwrap_or_else(|_| panic!("three.js: {line}{}", String::from_utf8_lossy(&out.stderr)))
}

/// 97 vertex indices spread over `n` vertices, first and last included (three.js checks).
fn spread(n: usize) -> Vec<usize> {
    (0..97).map(|k| k * (n - 1) / 96).collect()
}

/// A JSON `[x, y, z]` (three_load.mjs's points and normals).
fn vec(p: &Value) -> Vec3 {
    Vec3::new(
        p[0].as_f64().unwrap() as f32,
        p[1].as_f64().unwrap() as f32,
        p[2].as_f64().unwrap() as f32,
    )
}

/// The document's JSON, unvalidated (the gltf crate refuses `KHR_mesh_quantization` as required).
fn glb_json(path: &Path) -> Value {
    let g = gltf::Gltf::from_slice_without_validation(&std::fs::read(path).unwrap()).unwrap();
    serde_json::to_value(g.document.into_json()).unwrap()
}

/// three.js plays both files (float `exact`, int16 `quantized`; `n` vertices) as npt meant
/// them: at 1.25 s (`frame`, keys every 0.5 s) the same points (npt's float reading is the
/// reference) and the quantized file's normals within a few degrees of the float file's, over
/// vertices spread across the body.
fn three_js_plays_both(exact: &Path, quantized: &Path, n: usize, frame: &[Vec3]) {
    let picks = spread(n);
    let mut float_normals = Vec::new();
    for (file, typed) in [(exact, "Float32Array"), (quantized, "Int16Array")] {
        let t = three_load(file, 1.25, &picks);
        assert_eq!(t["vertices"], n, "{t}");
        assert_eq!(t["positionType"], typed, "{t}");
        assert!(t["positionTargets"].as_u64().unwrap() >= 5, "{t}");
        assert!(t["activeTargets"].as_u64().unwrap() >= 1, "{t}");
        for (k, &v) in picks.iter().enumerate() {
            let d = (vec(&t["points"][k]) - frame[v]).length();
            assert!(
                d < 2e-4,
                "{}: vertex {v} {d} m off in three.js",
                file.display()
            );
            let normal = vec(&t["normals"][k]);
            match float_normals.get(k) {
                None => float_normals.push(normal),
                Some(f) => assert!(normal.dot(*f) > 0.99, "vertex {v}: {normal} vs {f}"),
            }
        }
    }
}

#[test]
fn animated_skinned_source_onto_other_topology_gives_one_valid_animated_glb() {
    let tmp = tmpdir("anim");
    let dir = tmp.path();
    // The remeshed sample: the kit body with other vertices and triangles than the animation's
    // (6,177 vertices; a subdivided 55k-vertex identity took minutes of CI for the same checks).
    let id_path = root().join("assets/samples/identity_remeshed.obj");
    let identity = load_mesh(&id_path).unwrap();
    // The sample animation's first 2 s at 2 fps onto `id_path`, into a validated `name`.
    let transfer = |name: &str, extra: &[&str]| {
        let out = dir.join(name);
        let mut args = vec![
            "transfer",
            "--pose",
            "assets/samples/pose_animation.glb",
            "--identity",
            id_path.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--fps",
            "2",
            "--end",
            "2",
        ];
        args.extend_from_slice(extra);
        let o = npt(&args);
        assert!(o.status.success(), "{}", text(&o));
        let report = validate(&out);
        assert_eq!(report["numErrors"], 0, "validator: {report}");
        out
    };
    let out = transfer("animated.glb", &[]);

    let json = glb_json(&out);
    // One target per frame (0..2 s at 2 fps), and quantized, a normal-only one beside each frame
    // whose normal deltas int8 could not hold in one.
    let names: Vec<&str> = json["meshes"][0]["extras"]["targetNames"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_str)
        .collect();
    let frames_named: Vec<&&str> = names.iter().filter(|n| !n.ends_with("_normals")).collect();
    assert_eq!(frames_named.len(), 5, "{names:?}");
    let prim = &json["meshes"][0]["primitives"][0];
    assert_eq!(prim["targets"].as_array().map(Vec::len), Some(names.len()));
    let anim = &json["animations"][0];
    assert_eq!(anim["channels"][0]["target"]["path"], "weights");
    assert_eq!(anim["samplers"][0]["interpolation"], "STEP");
    let base = npt_mesh::load_gltf(&out, None).unwrap();
    let rest: Vec<Vec3> = base
        .positions
        .iter()
        .map(|&p| UpAxis::Y.to_network(p))
        .collect();
    // Animations are quantized by default: int16 steps of ~(extent + displacement) / 32767.
    assert_eq!(json["extensionsRequired"][0], "KHR_mesh_quantization");
    let off = mean_vertex_distance(&rest, &identity.positions).unwrap();
    assert!(off < 1e-4, "base mesh is the identity, to {off} m");
    assert_eq!(base.vertex_count(), identity.vertex_count());
    assert_eq!(base.triangles, identity.triangles);

    // `--compress none`: float32, exact, valid too, and bigger by about 2x.
    let exact = transfer("exact.glb", &["--compress", "none"]);
    assert!(glb_json(&exact).get("extensionsRequired").is_none());
    let rest_exact: Vec<Vec3> = npt_mesh::load_gltf(&exact, None)
        .unwrap()
        .positions
        .iter()
        .map(|&p| UpAxis::Y.to_network(p))
        .collect();
    assert!(mean_vertex_distance(&rest_exact, &identity.positions).unwrap() < 1e-6);
    let size = |p: &Path| std::fs::metadata(p).unwrap().len() as f64;
    let ratio = size(&exact) / size(&out);
    assert!(
        ratio > 1.5,
        "float {} vs quantized {} bytes",
        size(&exact),
        size(&out)
    );
    let exact_frames = npt_mesh::load_pose_sequence(
        &exact,
        &npt_mesh::SequenceOptions {
            fps: Some(2.0),
            ..Default::default()
        },
    )
    .unwrap();

    // Frame 2 (t = 1 s) is the second key pose exactly: the same transfer from a static OBJ of
    // that pose must agree, through the Y-up glTF path and the Z-up OBJ path alike.
    let frames = npt_mesh::load_pose_sequence(
        &out,
        &npt_mesh::SequenceOptions {
            fps: Some(2.0),
            ..Default::default()
        },
    )
    .unwrap();
    let pose_obj = dir.join("key1.obj");
    let o = npt(&[
        "kit",
        "pose",
        "--identity",
        "22",
        "--pose",
        "unseen:7",
        "-o",
        pose_obj.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let single = dir.join("single.obj");
    let o = npt(&[
        "transfer",
        "--pose",
        pose_obj.to_str().unwrap(),
        "--identity",
        id_path.to_str().unwrap(),
        "-o",
        single.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let single = load_mesh(&single).unwrap();
    // The glb is Y up (glTF); the OBJ identity and result are Z up.
    let z_up = |f: &[Vec3]| -> Vec<Vec3> { f.iter().map(|&p| UpAxis::Y.to_network(p)).collect() };
    let d = mean_vertex_distance(&z_up(&frames.frames[2]), &single.positions).unwrap();
    assert!(
        d < 2e-3,
        "animated frame vs static transfer differ by {d} m on average"
    );
    let moved = mean_vertex_distance(&z_up(&frames.frames[0]), &single.positions).unwrap();
    assert!(moved > 2e-2, "frame 0 is another pose ({moved} m)");
    for (q, e) in frames.frames.iter().zip(&exact_frames.frames) {
        let d = mean_vertex_distance(q, e).unwrap();
        assert!(d < 1e-4, "quantized frame {d} m from the float one");
    }
    three_js_plays_both(
        &exact,
        &out,
        identity.vertex_count(),
        &exact_frames.frames[2],
    );
    // Quantizing an OBJ is refused, not silently dropped.
    let o = npt(&[
        "transfer",
        "--pose",
        pose_obj.to_str().unwrap(),
        "--identity",
        id_path.to_str().unwrap(),
        "-o",
        dir.join("q.obj").to_str().unwrap(),
        "--compress",
        "quantize",
    ]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("--compress quantize needs .glb or .gltf"),
        "{}",
        text(&o)
    );
}

/// The sample animation's own 30 fps (smooth motion): in-between frames are stored as the mean of
/// their neighbours plus an int8 residual, so the quantized file is under 0.45x of float32, valid,
/// and plays in three.js (at an in-between frame) to the float file's points and normals.
#[test]
fn a_smooth_animation_quantizes_below_045x_and_plays_the_same_in_three_js() {
    let tmp = tmpdir("smooth");
    let dir = tmp.path();
    let transfer = |name: &str, compress: &str| {
        let out = dir.join(name);
        let o = npt(&[
            "transfer",
            "--pose",
            "assets/samples/pose_animation.glb",
            "--identity",
            "assets/samples/identity.obj",
            "-o",
            out.to_str().unwrap(),
            "--end",
            "1",
            "--compress",
            compress,
        ]);
        assert!(o.status.success(), "{}", text(&o));
        let report = validate(&out);
        assert_eq!(report["numErrors"], 0, "validator: {report}");
        assert_eq!(report["numWarnings"], 0, "validator: {report}");
        out
    };
    let (small, exact) = (transfer("q.glb", "quantize"), transfer("f.glb", "none"));
    let size = |p: &Path| std::fs::metadata(p).unwrap().len() as f64;
    let ratio = size(&small) / size(&exact);
    assert!(ratio <= 0.45, "quantized / float32 = {ratio:.3}");
    let names = glb_json(&small)["meshes"][0]["extras"]["targetNames"].clone();
    let in_between = names
        .as_array()
        .unwrap()
        .iter()
        .filter(|n| n.as_str().unwrap().ends_with("_residual"))
        .count();
    assert!(in_between >= 10, "{names}");
    let opts = npt_mesh::SequenceOptions {
        fps: Some(30.0),
        ..Default::default()
    };
    let (q, f) = (
        npt_mesh::load_pose_sequence(&small, &opts).unwrap(),
        npt_mesh::load_pose_sequence(&exact, &opts).unwrap(),
    );
    assert_eq!(q.frames.len(), f.frames.len());
    for (k, (a, b)) in q.frames.iter().zip(&f.frames).enumerate() {
        let worst = a
            .iter()
            .zip(b)
            .map(|(x, y)| (*x - *y).abs().max_element())
            .fold(0.0f32, f32::max);
        // Half an int16 step of (extent + displacement) / 32767: about 15 micrometres here.
        assert!(worst < 3e-5, "frame {k}: {worst} m from the float file");
    }
    // Frame 13 (odd, so stored as a mean plus residual), played by three.js in both files.
    let n = f.frames[0].len();
    let picks = spread(n);
    let (tq, tf) = (
        three_load(&small, 13.5 / 30.0, &picks),
        three_load(&exact, 13.5 / 30.0, &picks),
    );
    assert!(tq["activeTargets"].as_u64().unwrap() >= 3, "{tq}");
    for (k, &v) in picks.iter().enumerate() {
        let d = (vec(&tq["points"][k]) - f.frames[13][v]).length();
        assert!(d < 5e-5, "vertex {v} {d} m off in three.js");
        let dot = vec(&tq["normals"][k]).dot(vec(&tf["normals"][k]));
        assert!(dot > 0.999, "vertex {v}: normals {dot}");
    }
}

#[test]
fn batch_finishes_past_a_corrupt_file_reports_it_and_exits_nonzero() {
    let tmp = tmpdir("corrupt");
    let dir = tmp.path();
    let poses = dir.join("poses");
    std::fs::create_dir_all(&poses).unwrap();
    for (name, pose) in [("a", "seen:1"), ("b", "unseen:2")] {
        let p = poses.join(format!("{name}.obj"));
        let o = npt(&[
            "kit",
            "pose",
            "--identity",
            "30",
            "--pose",
            pose,
            "-o",
            p.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
    }
    let good = std::fs::read(root().join("assets/samples/pose_animation.glb")).unwrap();
    std::fs::write(poses.join("broken.glb"), &good[..good.len() / 3]).unwrap();
    std::fs::write(poses.join("notes.txt"), "not a mesh").unwrap();
    let out = dir.join("out");
    let run = |extra: &[&str]| {
        let mut args = vec![
            "batch",
            "--identity",
            "assets/samples/identity.obj",
            "--poses",
            poses.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--format",
            "obj",
        ];
        args.extend_from_slice(extra);
        npt(&args)
    };
    let o = run(&[]);
    assert!(
        !o.status.success(),
        "a failed item makes the exit status non-zero"
    );
    assert!(text(&o).contains("broken.glb"), "{}", text(&o));
    let summary: Value =
        serde_json::from_slice(&std::fs::read(out.join("npt-batch-summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["ok"], 2, "{summary:#}");
    assert_eq!(summary["failed"], 1);
    assert_eq!(summary["pending"], 0, "every item ran: {summary:#}");
    assert_eq!(summary["complete"], true);
    let items = summary["items"].as_array().unwrap();
    let bad = items.iter().find(|i| i["status"] == "failed").unwrap();
    assert!(bad["input"].as_str().unwrap().ends_with("broken.glb"));
    assert!(
        bad["error"].as_str().unwrap().contains("broken.glb"),
        "{bad}"
    );
    for name in ["a", "b"] {
        let m = load_mesh(&out.join(format!("{name}.obj"))).unwrap();
        assert_eq!(m.vertex_count(), 13718);
    }
    assert!(
        !out.join("broken.obj").exists(),
        "nothing is written for a failed item"
    );
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "no temporary files remain");

    // Second run: outputs are kept (skipped), unless --overwrite.
    let before = std::fs::metadata(out.join("a.obj"))
        .unwrap()
        .modified()
        .unwrap();
    let o = run(&[]);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("0 ok, 2 skipped, 1 failed"),
        "{}",
        text(&o)
    );
    assert_eq!(
        std::fs::metadata(out.join("a.obj"))
            .unwrap()
            .modified()
            .unwrap(),
        before
    );
    // A pattern takes mesh files only, as the folder does: notes.txt is not an item.
    let all = format!("{}/*", poses.display());
    let o = npt(&[
        "batch",
        "--identity",
        "assets/samples/identity.obj",
        "--poses",
        &all,
        "-o",
        out.to_str().unwrap(),
        "--format",
        "obj",
    ]);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("0 ok, 2 skipped, 1 failed"),
        "{}",
        text(&o)
    );
    let o = run(&["--overwrite"]);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("2 ok, 0 skipped, 1 failed"),
        "{}",
        text(&o)
    );
}

#[test]
fn shards_split_a_job_without_overlap() {
    let tmp = tmpdir("shards");
    let dir = tmp.path();
    let poses = dir.join("poses");
    std::fs::create_dir_all(&poses).unwrap();
    for k in 0..5 {
        let p = poses.join(format!("p{k}.obj"));
        let o = npt(&[
            "kit",
            "pose",
            "--identity",
            "31",
            "--pose",
            &format!("seen:{k}"),
            "-o",
            p.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
    }
    let out = dir.join("out");
    let mut seen = Vec::new();
    let mut figure_of_p3 = None;
    let mut written_figure_of_p3 = None;
    for shard in ["0/2", "1/2"] {
        let o = npt(&[
            "batch",
            "--identity",
            "assets/samples/identity.obj",
            "--poses",
            &format!("{}/p*.obj", poses.display()),
            "-o",
            out.to_str().unwrap(),
            "--shard",
            shard,
            "--format",
            "glb",
            // A fixed pose facing lets the sources share network batches, which this checks.
            "--pose-facing",
            "+z",
        ]);
        assert!(o.status.success(), "{}", text(&o));
        let name = format!("npt-batch-summary-shard-{}-of-2.json", &shard[..1]);
        let s: Value = serde_json::from_slice(&std::fs::read(out.join(name)).unwrap()).unwrap();
        let mut bytes = 0;
        for i in s["items"].as_array().unwrap() {
            assert_eq!(i["status"], "ok");
            seen.push(i["input"].as_str().unwrap().to_owned());
            let written = std::fs::metadata(i["outputs"][0].as_str().unwrap())
                .unwrap()
                .len();
            assert_eq!(i["bytes"], written, "the summary reports each item's size");
            bytes += written;
            if i["input"].as_str().unwrap().ends_with("p3.obj") {
                figure_of_p3 = i["raw_edge_distortion"].as_f64();
                written_figure_of_p3 = i["edge_distortion"].as_f64();
            }
        }
        assert_eq!(s["output_bytes"], bytes);
    }
    seen.sort();
    let want: Vec<String> = (0..5)
        .map(|k| format!("{}/p{k}.obj", poses.display()))
        .collect();
    assert_eq!(seen, want, "every item exactly once across shards");
    let report = validate(&out.join("p3.glb"));
    assert_eq!(report["numErrors"], 0, "validator: {report}");
    // Items ran through the network in batches; each result equals a transfer of that pose alone.
    let alone = dir.join("alone.glb");
    let o = npt(&[
        "transfer",
        "--pose",
        poses.join("p3.obj").to_str().unwrap(),
        "--identity",
        "assets/samples/identity.obj",
        "-o",
        alone.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let (a, b) = (
        load_mesh(&alone).unwrap(),
        load_mesh(&out.join("p3.glb")).unwrap(),
    );
    let d = mean_vertex_distance(&a.positions, &b.positions).unwrap();
    assert!(d < 1e-5, "batched and single transfers differ by {d}");
    // The written result's figure and, where the network's raw result was refined, the raw
    // one (the plausibility figure warnings judge, which the refined result would hide) are
    // the same for batched items as alone.
    let report = text(&o);
    let figure = |label: &str| -> Option<f64> {
        report
            .split(label)
            .nth(1)
            .and_then(|t| t.split(|c: char| !(c.is_ascii_digit() || c == '.')).next())
            .and_then(|t| t.parse().ok())
    };
    match (figure_of_p3, figure("(raw network ")) {
        (Some(batched), Some(alone)) => assert!(
            (batched - alone).abs() < 2e-3,
            "batched item's raw figure {batched}, the same transfer alone {alone}"
        ),
        (None, None) => {}
        (batched, alone) => panic!("raw figure batched {batched:?}, alone {alone:?}: {report}"),
    }
    let written = written_figure_of_p3.expect("p3's summary entry has an edge distortion");
    let alone_written =
        figure("edge distortion ").unwrap_or_else(|| panic!("no edge distortion in: {report}"));
    assert!(
        (written - alone_written).abs() < 2e-3,
        "batched item's written figure {written}, alone {alone_written}"
    );
}

#[test]
fn materials_and_textures_of_a_gltf_identity_reach_a_valid_output() {
    let tmp = tmpdir("materials");
    let dir = tmp.path();
    let mut id = load_mesh(&root().join("assets/samples/identity.obj")).unwrap();
    // Planar UVs and two materials (upper and lower half of the triangle list), one textured.
    id.uvs = Some(
        id.positions
            .iter()
            .map(|p| glam::Vec2::new(p.x + 0.5, p.z * 0.5))
            .collect(),
    );
    let half = (id.triangles.len() / 2) as u32;
    let mut s = Surface::default();
    s.materials.push(Material {
        name: Some("skin".into()),
        base_color_texture: Some(Image {
            bytes: include_bytes!("../../../tests/data/texture.png").to_vec(),
            mime_type: "image/png".into(),
        }),
        ..Material::default()
    });
    s.materials.push(Material {
        name: Some("suit".into()),
        base_color_factor: [0.1, 0.2, 0.8, 1.0],
        ..Material::default()
    });
    s.push_group(0, half, Some(0));
    s.push_group(half, id.triangles.len() as u32 - half, Some(1));
    id.surface = s;
    // glTF is Y up.
    id.positions = id
        .positions
        .iter()
        .map(|&p| UpAxis::Y.from_network(p))
        .collect();
    let id_path = dir.join("dressed.glb");
    save_mesh(&id, &id_path).unwrap();
    assert_eq!(validate(&id_path)["numErrors"], 0);
    let out = dir.join("posed.glb");
    let o = npt(&[
        "transfer",
        "--pose",
        "assets/samples/pose.obj",
        "--identity",
        id_path.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let report = validate(&out);
    assert_eq!(report["numErrors"], 0, "validator: {report}");
    let back = load_mesh(&out).unwrap();
    assert_eq!(back.surface.materials, id.surface.materials);
    assert_eq!(back.surface.groups, id.surface.groups);
    assert_eq!(back.uvs, id.uvs);
    assert_eq!(back.triangles, id.triangles);
}

#[test]
fn bad_inputs_are_clear_errors_naming_file_and_problem() {
    let tmp = tmpdir("bad");
    let dir = tmp.path();
    let good = std::fs::read(root().join("assets/samples/pose_animation.glb")).unwrap();
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("truncated.glb", good[..good.len() / 2].to_vec(), "truncated"),
        (
            "missing_buffer.gltf",
            br#"{"asset":{"version":"2.0"},"buffers":[{"byteLength":48,"uri":"gone.bin"}],
              "bufferViews":[{"buffer":0,"byteLength":48}],
              "accessors":[{"bufferView":0,"componentType":5126,"count":4,"type":"VEC3","min":[0,0,0],"max":[1,1,1]}],
              "meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],"nodes":[{"mesh":0}],"scenes":[{"nodes":[0]}]}"#
                .to_vec(),
            "buffer",
        ),
        ("lines.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nl 1 2\nl 3 4\n".to_vec(), "no triangles"),
        ("nan.obj", b"v 0 0 0\nv nan 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\n".to_vec(), "non-finite"),
        ("inf.obj", b"v 0 0 0\nv inf 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\n".to_vec(), "non-finite"),
        ("empty.obj", b"# nothing\n".to_vec(), "vertices"),
        ("range.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 9\n".to_vec(), "out of range"),
        ("one_vertex.obj", b"v 0 0 0\nf 1 1 1\n".to_vec(), "at least"),
    ];
    for (name, bytes, problem) in cases {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        for role in ["--pose", "--identity"] {
            let other = if role == "--pose" {
                "--identity"
            } else {
                "--pose"
            };
            let out = dir.join("out.obj");
            let o = npt(&[
                "transfer",
                role,
                p.to_str().unwrap(),
                other,
                "assets/samples/identity.obj",
                "-o",
                out.to_str().unwrap(),
            ]);
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(1), "{name} as {role}: {err}");
            assert!(!err.contains("panicked"), "{name}: {err}");
            assert!(
                err.contains(name),
                "{name} as {role}: error names the file: {err}"
            );
            assert!(
                err.to_lowercase().contains(problem),
                "{name} as {role}: says {problem:?}: {err}"
            );
            assert!(!out.exists(), "no output for bad input");
        }
    }
}

//! Bodies that face any of the four horizontal directions: `--facing auto` finds how each is turned,
//! so a turned pair gives the unturned pair's result (turned back with the identity).

mod common;
use common::{kit_pose, ok, tmpdir};
use glam::{Quat, Vec3};
use npt_geom::metrics::mean_vertex_distance;
use npt_mesh::{load_mesh, save_mesh};
use std::path::{Path, PathBuf};

/// Turns a mesh file's body by `degrees` about its up axis (Z for OBJ, Y for glTF).
fn turned(src: &Path, degrees: u32, dir: &Path) -> PathBuf {
    let mut m = load_mesh(src).unwrap();
    let ext = src.extension().unwrap().to_str().unwrap().to_owned();
    let q = up_turn(&ext, degrees);
    for p in &mut m.positions {
        *p = exact(q * *p);
    }
    let out = dir.join(format!(
        "{}-{degrees}.{ext}",
        src.file_stem().unwrap().to_str().unwrap()
    ));
    save_mesh(&m, &out).unwrap();
    out
}

fn up_turn(ext: &str, degrees: u32) -> Quat {
    let up = if ext == "obj" { Vec3::Z } else { Vec3::Y };
    Quat::from_axis_angle(up, (degrees as f32).to_radians())
}

/// Quarter turns by quaternion leave 1e-8 crumbs where a coordinate should be exactly another;
/// rounding to 1e-6 m keeps the test about facings, not float noise.
fn exact(p: Vec3) -> Vec3 {
    (p * 1e6).round() / 1e6
}

/// A transfer through the network: these bodies share the kit's topology, which would otherwise
/// take the vertex-order route (tested in `vertex_order_route_*`).
fn transfer(pose: &Path, identity: &Path, out: &Path, extra: &[&str]) -> String {
    let mut args = vec!["--correspondence", "none"];
    args.extend_from_slice(extra);
    ok(common::transfer(pose, identity, out, &args))
}

/// The plausibility figure of a network transfer's report: the raw network result's, which the
/// refinement (the written result's figure) would hide.
fn distortion(report: &str) -> f64 {
    let tail = report.split("(raw network ").nth(1).expect(report);
    tail.split(')').next().unwrap().parse().unwrap()
}

#[test]
fn turned_bodies_give_the_unturned_result_with_auto_facing() {
    let tmp = tmpdir("facing");
    let dir = tmp.path();
    for ext in ["obj", "glb"] {
        let pose = dir.join(format!("pose.{ext}"));
        let identity = dir.join(format!("identity.{ext}"));
        kit_pose(30, "unseen:5", &pose);
        kit_pose(31, "seen:9", &identity);
        let base_out = dir.join(format!("base-{ext}.obj"));
        let report = transfer(&pose, &identity, &base_out, &[]);
        assert!(report.contains("facing identity +z pose +z"), "{report}");
        let base = load_mesh(&base_out).unwrap().positions;
        // Every turn with every side once per file type, the sides rotated between the types
        // (OBJ: 90 pose, 180 identity, 270 both; glTF: 90 identity, 180 both, 270 pose), so both
        // up-axis conventions see each turn and each side: 6 transfers, not the full 18, to keep
        // CI's run short.
        let sides = ["pose", "identity", "both"];
        let shift = usize::from(ext == "glb");
        for (k, degrees) in [90, 180, 270].into_iter().enumerate() {
            for side in [sides[(k + shift) % 3]] {
                let p = if side == "identity" {
                    pose.clone()
                } else {
                    turned(&pose, degrees, dir)
                };
                let i = if side == "pose" {
                    identity.clone()
                } else {
                    turned(&identity, degrees, dir)
                };
                let out = dir.join(format!("r-{ext}-{degrees}-{side}.obj"));
                let report = transfer(&p, &i, &out, &[]);
                // The result is in the identity's frame: turn it back when the identity was turned.
                let mut got = load_mesh(&out).unwrap().positions;
                if side != "pose" {
                    // OBJ outputs keep the identity's own axes (Y up for a glTF identity), so
                    // the turn back is about the identity file's up axis.
                    let back = up_turn(ext, 360 - degrees);
                    for g in &mut got {
                        *g = back * *g;
                    }
                }
                let d = mean_vertex_distance(&got, &base).unwrap();
                assert!(
                    d < 1e-4,
                    "{ext}, {side} turned {degrees}: {d} m from the unturned result ({report})"
                );
            }
        }
    }
}

#[test]
fn a_forced_wrong_facing_is_visibly_worse_and_warned_about() {
    let tmp = tmpdir("facing-wrong");
    let dir = tmp.path();
    let pose = dir.join("pose.obj");
    let identity = dir.join("identity.obj");
    kit_pose(30, "unseen:5", &pose);
    kit_pose(31, "seen:9", &identity);
    let sideways = turned(&identity, 90, dir);
    let right = transfer(&pose, &sideways, &dir.join("right.obj"), &[]);
    assert!(right.contains("facing identity +x"), "{right}");
    let wrong = transfer(
        &pose,
        &sideways,
        &dir.join("wrong.obj"),
        &["--identity-facing", "+z"],
    );
    let (dr, dw) = (distortion(&right), distortion(&wrong));
    assert!(dw > 1.5 * dr, "wrong facing {dw} vs right {dr}");
    let (r, w) = (
        load_mesh(&dir.join("right.obj")).unwrap().positions,
        load_mesh(&dir.join("wrong.obj")).unwrap().positions,
    );
    let apart = mean_vertex_distance(&r, &w).unwrap();
    assert!(
        apart > 0.05,
        "the wrong facing moves the result by only {apart} m"
    );
    assert!(
        wrong.contains("looks implausible"),
        "a far-off result is warned about: {wrong}"
    );
    assert!(!right.contains("looks implausible"), "{right}");
}

#[test]
fn auto_keeps_the_convention_for_bodies_that_face_it() {
    // The margin must not turn bodies that already face the front: kit pairs over every pose set.
    let tmp = tmpdir("facing-keep");
    let dir = tmp.path();
    for (k, pose_ref) in [
        "seen:17",
        "unseen:40",
        "wide_unseen:3",
        "wide_unseen:77",
        "unseen:101",
        "seen:250",
    ]
    .iter()
    .enumerate()
    {
        let pose = dir.join(format!("pose{k}.obj"));
        let identity = dir.join(format!("identity{k}.obj"));
        kit_pose(16 + k as u32, pose_ref, &pose);
        kit_pose(30 + k as u32, "seen:5", &identity);
        let report = transfer(&pose, &identity, &dir.join(format!("r{k}.obj")), &[]);
        assert!(
            report.contains("facing identity +z pose +z"),
            "{pose_ref}: {report}"
        );
    }
}

#[test]
fn a_stylized_body_turned_sideways_is_found_by_its_shape() {
    // The stylized sample (head x1.6, arms and legs x0.8, remeshed): not kit-proportioned, in its
    // rest shape, so its feet say where it faces before any network runs.
    let tmp = tmpdir("facing-stylized");
    let dir = tmp.path();
    let root = common::root();
    let stylized = root.join("assets/samples/identity_stylized.obj");
    let pose = root.join("assets/samples/pose.obj");
    for (degrees, want) in [(90, "+x"), (180, "-z"), (270, "-x"), (0, "+z")] {
        let identity = if degrees == 0 {
            stylized.clone()
        } else {
            turned(&stylized, degrees, dir)
        };
        // The shape alone decides (no network call for the identity's facing)...
        let m = load_mesh(&identity).unwrap();
        let found =
            npt_geom::facing::facing_from_shape(&m.positions, &m.triangles, npt_mesh::UpAxis::Z)
                .expect("a standing body is decided by its shape");
        assert_eq!(found.facing.name(), want, "turned {degrees}: {found:?}");
        // ... and the transfer uses it.
        let report = transfer(&pose, &identity, &dir.join(format!("r{degrees}.obj")), &[]);
        assert!(
            report.contains(&format!("facing identity {want} ")),
            "turned {degrees}: {report}"
        );
    }
}

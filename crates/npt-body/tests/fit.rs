//! The body model and the fitter against the committed kit. Kept small (10 components) so that they
//! run in seconds in a debug build.

use std::path::PathBuf;
use std::sync::OnceLock;

use glam::DMat3;
use npt_body::fit::model_points;
use npt_body::model::{training_identities, TRAINING_SETS};
use npt_body::{fit_body, reskin, BodyModel, FitOptions, Kit, PoseRef, PoseSet};

fn kit() -> &'static Kit {
    static KIT: OnceLock<Kit> = OnceLock::new();
    KIT.get_or_init(|| {
        let path =
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/kit/anny_kit.safetensors");
        Kit::load(&path).expect("committed kit loads")
    })
}

fn model() -> &'static BodyModel {
    static MODEL: OnceLock<BodyModel> = OnceLock::new();
    MODEL.get_or_init(|| BodyModel::build(kit(), 10).expect("model builds"))
}

fn options() -> FitOptions {
    FitOptions {
        iterations: 20,
        ..FitOptions::default()
    }
}

fn angle(a: DMat3, b: DMat3) -> f64 {
    let m = a.transpose() * b;
    ((m.x_axis.x + m.y_axis.y + m.z_axis.z - 1.0) / 2.0)
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

#[test]
fn test_identities_never_feed_the_model() {
    let kit = kit();
    let test = kit.identity_set("test").expect("test set");
    let mut want: Vec<usize> = TRAINING_SETS
        .iter()
        .flat_map(|s| kit.identity_set(s).expect("set").to_vec())
        .collect();
    want.sort_unstable();
    want.dedup();
    assert_eq!(training_identities(kit).expect("ids"), want);
    let model = model();
    assert_eq!(model.identities(), want.as_slice());
    assert!(model.identities().iter().all(|i| !test.contains(i)));
    // The model's mean is the mean of exactly those identities: nothing else went in.
    let rests: Vec<Vec<glam::Vec3>> = want
        .iter()
        .map(|&i| kit.rest(i).expect("rest").positions)
        .collect();
    for v in (0..kit.vertex_count()).step_by(997) {
        let mean = rests.iter().map(|r| r[v].as_dvec3()).sum::<glam::DVec3>() / rests.len() as f64;
        let d = mean.distance(model.mean_shape()[v].as_dvec3());
        assert!(d < 1e-6, "vertex {v}: mean off by {d} m");
    }
    // The mean shape projects to zero coefficients.
    let beta = model.project(model.mean_shape());
    assert!(beta.iter().all(|b| b.abs() < 1e-6), "{beta:?}");
}

#[test]
fn fit_recovers_a_known_pose_of_an_unseen_body() {
    let kit = kit();
    let model = model();
    let identity = kit.identity_set("test").expect("test set")[0];
    let pose = PoseRef::new(PoseSet::Unseen, 3);
    let mesh = kit.posed(identity, pose).expect("posed");
    let corr: Vec<u32> = (0..mesh.positions.len() as u32).collect();
    let fit = fit_body(model, &mesh.positions, &corr, &options()).expect("fit");
    assert!(fit.rms < 0.006, "fit RMS {} mm", fit.rms * 1e3);
    // The whole template posed by the fit lies on the mesh, not only the sampled points.
    let posed = model_points(model, &fit).expect("posed");
    let mean: f64 = posed
        .iter()
        .zip(&mesh.positions)
        .map(|(a, b)| f64::from(a.distance(*b)))
        .sum::<f64>()
        / posed.len() as f64;
    assert!(mean < 0.006, "mean distance {} mm", mean * 1e3);
    // Bones that carry much skin get their true world orientation back (local rotations along a
    // chain such as the spine may trade turns with each other; their product may not).
    let (truth, _) = kit.pose_parameters(pose).expect("pose");
    let world = |local: &dyn Fn(usize) -> DMat3| {
        let mut g = vec![DMat3::IDENTITY; model.bone_count()];
        for c in 0..g.len() {
            g[c] = match model.parents()[c] {
                Some(p) => g[p] * local(c),
                None => local(c),
            };
        }
        g
    };
    let fitted = world(&|c| fit.rotations[c]);
    let wanted = world(&|c| npt_body::rotvec_to_matrix(truth[c]));
    let mut mass = vec![0.0f64; model.bone_count()];
    for v in 0..kit.vertex_count() {
        for (b, w) in model.influences(v) {
            mass[b] += w;
        }
    }
    let errors: Vec<(f64, usize)> = (0..model.bone_count())
        .filter(|&b| mass[b] > 100.0)
        .map(|b| (angle(fitted[b], wanted[b]), b))
        .collect();
    assert!(errors.len() >= 15, "{} bones checked", errors.len());
    let mean = errors.iter().map(|e| e.0).sum::<f64>() / errors.len() as f64;
    assert!(mean < 4.0, "mean world orientation error {mean:.2} degrees");
    // A twist about a limb's own axis barely moves its skin, so single bones may be off more.
    for (err, b) in errors {
        assert!(
            err < 12.0,
            "bone {b} ({}): {err:.2} degrees",
            kit.bone_labels()[b]
        );
    }
}

#[test]
fn reskinning_transfers_a_pose_between_two_bodies() {
    let kit = kit();
    let model = model();
    let pair = kit.benchmark()[0];
    let meshes = kit.pair_meshes(&pair).expect("pair");
    let corr: Vec<u32> = (0..kit.vertex_count() as u32).collect();
    let fi = fit_body(model, &meshes.identity.positions, &corr, &options()).expect("identity fit");
    let fp = fit_body(model, &meshes.pose.positions, &corr, &options()).expect("pose fit");
    let out = reskin(model, &meshes.identity.positions, &corr, &fi, &fp).expect("reskin");
    let pmd = npt_geom::metrics::pmd(&out, &meshes.ground_truth.positions).expect("sizes") * 1e4;
    assert!(pmd < 2.0, "PMD x1e-4 {pmd}");
    // Posing the identity back into its own pose gives the identity.
    let same = reskin(model, &meshes.identity.positions, &corr, &fi, &fi).expect("reskin");
    let d = same
        .iter()
        .zip(&meshes.identity.positions)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0f32, f32::max);
    assert!(d < 1e-4, "round trip moved a vertex {d} m");
}

#[test]
fn bad_input_is_an_error() {
    let model = model();
    let pts = vec![glam::Vec3::ZERO; 100];
    assert!(fit_body(model, &pts, &[0; 99], &options()).is_err());
    assert!(fit_body(model, &pts, &vec![u32::MAX; 100], &options()).is_err());
    let mut nan = pts.clone();
    nan[3].x = f32::NAN;
    assert!(fit_body(model, &nan, &[0; 100], &options()).is_err());
}

#[test]
fn rematching_pulls_a_shifted_correspondence_back() {
    use kiddo::immutable::float::kdtree::ImmutableKdTree;
    let kit = kit();
    let model = model();
    let identity = kit.identity_set("test").expect("test set")[1];
    let mesh = kit
        .posed(identity, PoseRef::new(PoseSet::Seen, 5))
        .expect("posed");
    let pts: Vec<[f32; 3]> = mesh.positions.iter().map(|p| p.to_array()).collect();
    let tree: ImmutableKdTree<f32, u32, 3, 32> = ImmutableKdTree::new_from_slice(&pts);
    // Every point matched to the vertex nearest to it moved by up to 1.5 cm per coordinate
    // (a fixed pseudo-random offset per point).
    let jitter = |i: usize, axis: u64| {
        let h = (i as u64 * 3 + axis)
            .wrapping_mul(0x9e37_79b9_7f4a_7c15)
            .rotate_left(29)
            .wrapping_mul(0xbf58_476d_1ce4_e5b9);
        ((h >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.03
    };
    let corr: Vec<u32> = mesh
        .positions
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let moved = *p + glam::Vec3::new(jitter(i, 0), jitter(i, 1), jitter(i, 2));
            tree.nearest_one::<kiddo::SquaredEuclidean>(&moved.to_array())
                .item
        })
        .collect();
    let error = |c: &[u32]| {
        c.iter()
            .enumerate()
            .map(|(i, &v)| f64::from(mesh.positions[v as usize].distance(mesh.positions[i])))
            .sum::<f64>()
            / c.len() as f64
    };
    let (fit, rematched) =
        npt_body::fit_body_rematched(model, &mesh.positions, &corr, &options(), 2).expect("fit");
    let (before, after) = (error(&corr), error(&rematched));
    assert!(
        after < 0.3 * before,
        "correspondence error {:.1} -> {:.1} mm",
        before * 1e3,
        after * 1e3
    );
    assert!(fit.rms < 0.006, "fit RMS {} mm", fit.rms * 1e3);
}

#[test]
fn the_pose_prior_learns_from_train_ext_poses_only() {
    let kit = kit();
    let prior = model().pose_prior();
    let n = kit.pose_set_len(PoseSet::TrainExt);
    assert!(n > 0);
    // Its means are exactly the train_ext poses' means; a benchmark pose set would move them.
    for bone in [1, 20, 48, 74, 98] {
        let mean = (0..n)
            .map(|k| {
                let (r, _) = kit
                    .pose_parameters(PoseRef::new(PoseSet::TrainExt, k))
                    .expect("pose");
                glam::Vec3::from_array(r[bone]).as_dvec3()
            })
            .sum::<glam::DVec3>()
            / n as f64;
        assert!(
            (mean - prior.mean[bone]).length() < 1e-9,
            "bone {bone}: {mean} vs {}",
            prior.mean[bone]
        );
    }
    for set in [PoseSet::Seen, PoseSet::Unseen, PoseSet::WideUnseen] {
        let m = kit.pose_set_len(set);
        let mean = (0..m)
            .map(|k| {
                let (r, _) = kit.pose_parameters(PoseRef::new(set, k)).expect("pose");
                glam::Vec3::from_array(r[48]).as_dvec3()
            })
            .sum::<glam::DVec3>()
            / m as f64;
        assert!((mean - prior.mean[48]).length() > 1e-9, "{set:?}");
    }
}

#[test]
fn a_body_in_another_vertex_order_fits_from_rough_canonical_coordinates() {
    use npt_body::fit::matching::rows_from_canonical;
    use npt_body::{fit_body_surface, SurfaceOptions, SurfaceStart};
    let kit = kit();
    let model = model();
    let identity = kit.identity_set("test").expect("test set")[2];
    let mesh = kit
        .posed(identity, PoseRef::new(PoseSet::Unseen, 3))
        .expect("posed");
    // The mesh in a scrambled order (a fixed stride through the vertices), and canonical
    // coordinates as a network gives them: each point's true template position, off by up to
    // 2 cm per coordinate.
    let n = mesh.positions.len();
    let order: Vec<usize> = (0..n).map(|i| (i * 7919) % n).collect();
    assert_eq!(
        order.iter().collect::<std::collections::HashSet<_>>().len(),
        n
    );
    let mut new_index = vec![0u32; n];
    for (new, &old) in order.iter().enumerate() {
        new_index[old] = new as u32;
    }
    let points: Vec<glam::Vec3> = order.iter().map(|&o| mesh.positions[o]).collect();
    let triangles: Vec<[u32; 3]> = mesh
        .triangles
        .iter()
        .map(|t| t.map(|i| new_index[i as usize]))
        .collect();
    let template = model.canonical_template();
    let off = |i: usize, axis: usize| {
        let h = ((i * 3 + axis) as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 40;
        (h as f32 / (1u64 << 24) as f32 - 0.5) * 0.04
    };
    let canonical: Vec<glam::Vec3> = order
        .iter()
        .enumerate()
        .map(|(i, &o)| template[o] + glam::Vec3::new(off(i, 0), off(i, 1), off(i, 2)))
        .collect();
    let (rows, distance) = rows_from_canonical(model, &canonical).expect("rows");
    // How far (on the posed mesh) each point's row is from its true vertex.
    let error = |rows: &[u32]| {
        rows.iter()
            .zip(&order)
            .map(|(&r, &o)| f64::from(mesh.positions[r as usize].distance(mesh.positions[o])))
            .sum::<f64>()
            / n as f64
    };
    let start = SurfaceStart::Rows {
        rows: &rows,
        distance: Some(&distance),
        canonical: Some(&canonical),
    };
    let fit = |rounds| {
        let surface = SurfaceOptions {
            rounds,
            ..SurfaceOptions::default()
        };
        fit_body_surface(model, &points, &triangles, start, &options(), &surface).expect("fit")
    };
    let (first, rounds) = (fit(0), fit(SurfaceOptions::default().rounds));
    let (before, after) = (error(&rows), error(&rounds.rows));
    assert!(
        after < 0.5 * before && after < 0.015,
        "row error {:.1} -> {:.1} mm",
        before * 1e3,
        after * 1e3
    );
    assert!(
        rounds.fit.rms < 0.006 && rounds.fit.rms < first.fit.rms,
        "residual {:.1} -> {:.1} mm",
        first.fit.rms * 1e3,
        rounds.fit.rms * 1e3
    );
    // The fitted model lies on the mesh: every point's row, posed, is near the point.
    let posed = model_points(model, &rounds.fit).expect("posed");
    let gap = points
        .iter()
        .zip(&rounds.rows)
        .map(|(p, &r)| f64::from(p.distance(posed[r as usize])))
        .sum::<f64>()
        / n as f64;
    assert!(gap < 0.006, "mean gap {:.1} mm", gap * 1e3);
}

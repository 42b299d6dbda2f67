//! The body model built into the binaries (`assets/weights/npt-body.safetensors`): it is the model
//! the shipped kit gives (so it cannot go stale silently: `cargo xtask body-model` writes it
//! again), it fits as that model does, and only training data fed it (no `test` identity, no
//! `seen` / `unseen` / `wide_unseen` pose), as its metadata records and its contents show.

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};
use std::time::Instant;

use npt_body::model::{training_identities, TRAINING_SETS};
use npt_body::{fit_body, BodyModel, FitOptions, Kit, ModelFileInfo, PoseRef, PoseSet};
use npt_runtime::fit_route::{body_model, COMPONENTS};
use npt_runtime::{load_body_model, BodyModelSource, EMBEDDED_BODY_MODEL};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn kit() -> &'static Kit {
    static KIT: OnceLock<Kit> = OnceLock::new();
    KIT.get_or_init(|| Kit::load(&root().join("assets/kit/anny_kit.safetensors")).expect("kit"))
}

fn shipped() -> Arc<BodyModel> {
    load_body_model(&EMBEDDED_BODY_MODEL.path()).expect("the built-in body model loads")
}

const STALE: &str = "assets/weights/npt-body.safetensors is not the model the shipped kit gives: \
                     run `cargo xtask body-model`";

#[test]
fn the_built_in_model_is_the_one_the_shipped_kit_gives() {
    let t = Instant::now();
    let model = shipped();
    eprintln!(
        "built-in body model parsed in {:.1} ms",
        t.elapsed().as_secs_f64() * 1e3
    );
    let built = body_model(kit()).expect("builds");
    let d = model
        .max_difference(&built)
        .unwrap_or_else(|e| panic!("{STALE} ({e})"));
    // The same arithmetic on the same kit gives 0 on one machine; other CPUs may round the
    // eigen-decomposition differently in the last bits.
    assert!(d < 1e-6, "{STALE} (largest difference {d:e})");
    // The copy in the binary is the file in the checkout.
    let file = std::fs::read(root().join("assets/weights/npt-body.safetensors")).expect("file");
    assert!(
        file == EMBEDDED_BODY_MODEL.bytes,
        "{STALE} (the embedded copy differs)"
    );
    let info = ModelFileInfo::read(EMBEDDED_BODY_MODEL.bytes).expect("metadata");
    assert_eq!(info.components, COMPONENTS);
    assert_eq!(info.components_dtype, "F32");
    assert_eq!(info.provenance.command, "cargo xtask body-model");
    // Loaded once per process: the fit route's callers share it.
    assert!(Arc::ptr_eq(&model, &shipped()));
}

#[test]
fn only_training_identities_and_poses_fed_the_built_in_model() {
    let kit = kit();
    let model = shipped();
    let info = ModelFileInfo::read(EMBEDDED_BODY_MODEL.bytes).expect("metadata");
    assert_eq!(info.check_training_sets(), Ok(()));
    // The sets it names are training sets, and each lists exactly the kit's identities of it.
    let test = kit.identity_set("test").expect("test set");
    let mut named = Vec::new();
    for (set, ids) in &info.provenance.identity_sets {
        assert!(TRAINING_SETS.contains(&set.as_str()), "{set}");
        let mut all = kit.identity_set(set).expect("set").to_vec();
        all.sort_unstable();
        assert_eq!(ids, &all, "{set}");
        named.extend(ids.iter().copied());
    }
    named.sort_unstable();
    assert_eq!(model.identities(), named.as_slice());
    assert_eq!(model.identities(), training_identities(kit).expect("ids"));
    assert!(model.identities().iter().all(|i| !test.contains(i)));
    // What the identities' rest shapes give: the mean of exactly those bodies.
    let n = model.identities().len() as f64;
    for v in (0..kit.vertex_count()).step_by(1999) {
        let mean = model
            .identities()
            .iter()
            .map(|&i| kit.rest(i).expect("rest").positions[v].as_dvec3())
            .sum::<glam::DVec3>()
            / n;
        assert!(
            mean.distance(model.mean_shape()[v].as_dvec3()) < 1e-6,
            "vertex {v}"
        );
    }
    // The pose prior's means are the train_ext poses', which a benchmark pose set would move.
    assert_eq!(info.provenance.pose_prior_sets, ["train_ext"]);
    let mean_of = |set: PoseSet, bone: usize| {
        let len = kit.pose_set_len(set);
        (0..len)
            .map(|k| {
                let (r, _) = kit.pose_parameters(PoseRef::new(set, k)).expect("pose");
                glam::Vec3::from_array(r[bone]).as_dvec3()
            })
            .sum::<glam::DVec3>()
            / len as f64
    };
    let prior = model.pose_prior();
    for bone in [1, 20, 48, 74, 98] {
        let want = mean_of(PoseSet::TrainExt, bone);
        assert!((want - prior.mean[bone]).length() < 1e-9, "bone {bone}");
    }
    for set in [PoseSet::Seen, PoseSet::Unseen, PoseSet::WideUnseen] {
        assert!(
            (mean_of(set, 48) - prior.mean[48]).length() > 1e-9,
            "{set:?}"
        );
    }
}

#[test]
fn the_built_in_model_fits_as_the_kit_built_one() {
    let kit = kit();
    let model = shipped();
    let built = body_model(kit).expect("builds");
    let identity = kit.identity_set("test").expect("test set")[2];
    let mesh = kit
        .posed(identity, PoseRef::new(PoseSet::WideUnseen, 4))
        .expect("posed");
    let corr: Vec<u32> = (0..mesh.positions.len() as u32).collect();
    let options = FitOptions::default();
    let a = fit_body(&model, &mesh.positions, &corr, &options).expect("fit");
    let b = fit_body(&built, &mesh.positions, &corr, &options).expect("fit");
    assert!(a.rms < 0.005, "fit RMS {} mm", a.rms * 1e3);
    let pa = model.posed(&a.shape, &a.rotations, a.root).expect("posed");
    let pb = built.posed(&b.shape, &b.rotations, b.root).expect("posed");
    let d = pa
        .iter()
        .zip(&pb)
        .map(|(x, y)| x.distance(*y))
        .fold(0.0f32, f32::max);
    assert!(d < 1e-5, "the two models' fits differ by up to {d} m");
}

#[test]
fn body_model_sources_load_and_a_broken_file_is_an_error() {
    assert!(BodyModelSource::None.load().expect("nothing").is_none());
    let embedded = BodyModelSource::embedded()
        .load()
        .expect("loads")
        .expect("a model");
    assert_eq!(embedded.shape_count(), COMPONENTS);
    // A network's weights, built in too, are not a body model.
    let weights = npt_runtime::EMBEDDED_WEIGHTS.path();
    assert!(load_body_model(&weights).is_err());
    let missing = std::env::temp_dir().join("npt-no-such-body-model.safetensors");
    let Err(err) = load_body_model(&missing) else {
        panic!("a missing file loaded");
    };
    assert!(err.to_string().contains("npt-no-such-body-model"), "{err}");
}

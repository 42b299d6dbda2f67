//! An installed `npt`: the built binary copied out of the build tree and run from an empty folder,
//! with none of the variables that name files and no `CARGO_MANIFEST_DIR`, so nothing can resolve
//! through the checkout. Its models must come from the copies built into it, and the body kit
//! from the places an installed binary looks in (`npt_runtime::locate_kit`).

mod common;

use common::{root, text};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tempfile::TempDir;

/// The binary copied into a folder of its own, an empty working folder, and an empty data
/// folder standing in for the user's (`$XDG_DATA_HOME`), all removed on drop.
struct Installed {
    bin: TempDir,
    work: TempDir,
    data: TempDir,
}

impl Installed {
    fn new(name: &str) -> Self {
        let dir = |what: &str| common::tmpdir(&format!("install-{name}-{what}"));
        let me = Self {
            bin: dir("bin"),
            work: dir("work"),
            data: dir("data"),
        };
        // A copy, not a link: the executable's own path must be outside the build tree.
        std::fs::copy(env!("CARGO_BIN_EXE_npt"), me.exe()).unwrap();
        me
    }

    fn exe(&self) -> PathBuf {
        self.bin
            .path()
            .join(format!("npt{}", std::env::consts::EXE_SUFFIX))
    }

    /// The copy run in the working folder; `env` adds variables.
    fn run(&self, args: &[&str], env: &[(&str, &Path)]) -> Output {
        let mut cmd = Command::new(self.exe());
        cmd.args(args).current_dir(self.work.path());
        for var in [
            "NPT_WEIGHTS",
            "NPT_CORR_WEIGHTS",
            "NPT_BODY_MODEL",
            "NPT_KIT",
            "NPT_HOME",
            "CARGO_MANIFEST_DIR",
        ] {
            cmd.env_remove(var);
        }
        cmd.env("NPT_BACKEND", "cpu")
            .env("XDG_DATA_HOME", self.data.path());
        for (k, v) in env {
            cmd.env(k, v);
        }
        cmd.output().unwrap()
    }

    fn ok(&self, args: &[&str], env: &[(&str, &Path)]) -> String {
        let o = self.run(args, env);
        assert!(o.status.success(), "npt {args:?}: {}", text(&o));
        text(&o)
    }

    fn info(&self, env: &[(&str, &Path)]) -> serde_json::Value {
        serde_json::from_str(&self.ok(&["info", "--json"], env)).unwrap()
    }
}

fn kit() -> PathBuf {
    root().join("assets/kit/anny_kit.safetensors")
}

/// `link` names the kit (a symbolic link where the system has them: the kit is 22 MB).
fn place_kit(link: &Path) {
    std::fs::create_dir_all(link.parent().unwrap()).unwrap();
    #[cfg(unix)]
    std::os::unix::fs::symlink(kit(), link).unwrap();
    #[cfg(not(unix))]
    std::fs::copy(kit(), link).unwrap();
}

/// Poses kit body 25 in unseen pose 7 into `pose.obj` (needs the kit).
const KIT_POSE: [&str; 8] = [
    "kit",
    "pose",
    "--identity",
    "25",
    "--pose",
    "unseen:7",
    "-o",
    "pose.obj",
];

#[test]
fn without_a_kit_the_error_names_every_place_and_how_to_get_it() {
    let inst = Installed::new("nokit");
    let o = inst.run(&KIT_POSE, &[]);
    assert!(!o.status.success());
    let msg = text(&o);
    let bin = inst.bin.path().canonicalize().unwrap();
    for needle in [
        "cannot find the body kit anny_kit.safetensors".to_string(),
        "$NPT_KIT (not set)".into(),
        "$NPT_HOME (not set)".into(),
        format!(
            "{} (beside the executable)",
            bin.join("anny_kit.safetensors").display()
        ),
        format!(
            "{} (the data folder)",
            inst.data.path().join("npt/anny_kit.safetensors").display()
        ),
        "assets/kit/anny_kit.safetensors (the current folder)".into(),
        "set NPT_KIT to its path".into(),
    ] {
        assert!(msg.contains(&needle), "{needle:?} missing from: {msg}");
    }
    assert!(
        !msg.contains("source tree"),
        "a copied binary must not look in its build's checkout: {msg}"
    );
    assert!(!inst.work.path().join("pose.obj").exists());
    // `npt info` reports the same, and still names the built-in models.
    let info = inst.ok(&["info"], &[]);
    assert!(info.contains("body kit:               not found"), "{info}");
    assert!(
        info.contains("model:                  embedded copy of npt-mid-maxpool.safetensors"),
        "{info}"
    );
    assert!(
        info.contains("correspondence network: embedded copy of npt-corr.safetensors"),
        "{info}"
    );
    assert!(
        info.contains("body model:             embedded copy of npt-body.safetensors (20 shape"),
        "{info}"
    );
}

/// Without any kit, two bodies of the kit's template still go by the body model's fit: the
/// model is built into the binary.
#[test]
fn a_copied_binary_fits_kit_bodies_with_its_built_in_body_model_and_no_kit() {
    let inst = Installed::new("fit");
    for name in ["pose.obj", "identity.obj"] {
        std::fs::copy(
            root().join("assets/samples").join(name),
            inst.work.path().join(name),
        )
        .unwrap();
    }
    let report = inst.ok(
        &[
            "transfer",
            "--pose",
            "pose.obj",
            "--identity",
            "identity.obj",
            "-o",
            "result.obj",
            "--correspondence",
            "fit",
        ],
        &[],
    );
    assert!(report.contains("body model fitted"), "{report}");
    let result = npt_mesh::load_mesh(&inst.work.path().join("result.obj")).unwrap();
    assert!(result.positions.iter().all(|p| p.is_finite()));
    let info: serde_json::Value =
        serde_json::from_str(&inst.ok(&["info", "--json", "embedded:npt-body.safetensors"], &[]))
            .unwrap();
    assert_eq!(info["components"], 20);
    assert_eq!(info["only_training_data"], true);
    assert_eq!(info["command"], "cargo xtask body-model");
    // A named body-model file that is not one is an error, not a quiet step down.
    let bad = inst.run(
        &[
            "transfer",
            "--pose",
            "pose.obj",
            "--identity",
            "identity.obj",
            "-o",
            "bad.obj",
            "--body-model",
            "identity.obj",
        ],
        &[],
    );
    assert!(!bad.status.success());
    assert!(
        text(&bad).contains("cannot load the body model"),
        "{}",
        text(&bad)
    );
    assert!(!inst.work.path().join("bad.obj").exists());
}

#[test]
fn the_kit_is_found_in_each_place_an_installed_binary_looks() {
    let inst = Installed::new("places");
    let home = common::tmpdir("install-places-home");
    let kit_file = |v: &serde_json::Value| v["kit"]["file"].as_str().map(PathBuf::from);

    // The data folder, then beside the executable (which comes first), then $NPT_HOME (first of
    // all the folders), then $NPT_KIT (a file, before any folder).
    let in_data = inst.data.path().join("npt/anny_kit.safetensors");
    place_kit(&in_data);
    assert_eq!(kit_file(&inst.info(&[])), Some(in_data));
    let beside = inst.bin.path().join("anny_kit.safetensors");
    place_kit(&beside);
    assert_eq!(
        kit_file(&inst.info(&[])),
        Some(
            inst.bin
                .path()
                .canonicalize()
                .unwrap()
                .join("anny_kit.safetensors")
        )
    );
    let in_home = home.path().join("anny_kit.safetensors");
    place_kit(&in_home);
    assert_eq!(
        kit_file(&inst.info(&[("NPT_HOME", home.path())])),
        Some(in_home.clone())
    );
    let info = inst.info(&[("NPT_HOME", home.path()), ("NPT_KIT", &kit())]);
    assert_eq!(kit_file(&info), Some(kit()));

    // The models: built in unless named.
    assert_eq!(
        info["model"]["file"], "embedded:npt-mid-maxpool.safetensors",
        "{info}"
    );
    assert_eq!(info["model"]["embedded"], true);
    assert_eq!(
        info["correspondence_network"]["file"],
        "embedded:npt-corr.safetensors"
    );
    assert!(info["correspondence_network"]["error"].is_null(), "{info}");
    let tiny = root().join("assets/weights/npt-tiny-maxpool.safetensors");
    let named = inst.info(&[("NPT_WEIGHTS", &tiny)]);
    assert_eq!(named["model"]["file"], tiny.to_str().unwrap());
    assert_eq!(named["model"]["embedded"], false);
}

#[test]
fn a_copied_binary_poses_a_kit_body_and_transfers_with_its_built_in_model() {
    let inst = Installed::new("transfer");
    let home = common::tmpdir("install-transfer-home");
    place_kit(&home.path().join("anny_kit.safetensors"));
    let env = [("NPT_HOME", home.path())];
    let report = inst.ok(&KIT_POSE, &env);
    assert!(report.contains("wrote pose.obj"), "{report}");
    assert!(inst.work.path().join("pose.obj").is_file());

    // A mesh that shares nothing with the kit's, so the network runs (the shipped sample).
    let identity = inst.work.path().join("identity.obj");
    std::fs::copy(
        root().join("assets/samples/identity_remeshed.obj"),
        &identity,
    )
    .unwrap();
    let report = inst.ok(
        &[
            "transfer",
            "--pose",
            "pose.obj",
            "--identity",
            "identity.obj",
            "-o",
            "result.obj",
            "--facing",
            "+z",
            "--no-refine",
        ],
        &[],
    );
    assert!(
        report.contains("embedded copy of npt-mid-maxpool.safetensors"),
        "the report names the built-in model: {report}"
    );
    let result = npt_mesh::load_mesh(&inst.work.path().join("result.obj")).unwrap();
    let rest = npt_mesh::load_mesh(&identity).unwrap();
    assert_eq!(result.positions.len(), rest.positions.len());
    assert!(result.positions.iter().all(|p| p.is_finite()));
}

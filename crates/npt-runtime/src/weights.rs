//! Which weights to load when none is given: the shipped files, built into the binary.

use crate::RuntimeError;
use npt_core::tensors::TensorFile;
use npt_core::weights::WeightsError;
use npt_core::{Variant, Weights};
use std::ffi::OsString;
use std::path::{Path, PathBuf};

/// The shipped model the tools use by default (the best one in `assets/weights/`).
pub const DEFAULT_WEIGHTS: &str = "npt-mid-maxpool.safetensors";

/// Edge-length distortion of a result against its identity mesh above which the apps warn that the
/// result is implausible. The shipped model scores 0.27-0.30 on the kit benchmark (`npt eval`,
/// `*_edge_distortion`, `docs/eval_mid_maxpool.json`; the ground truth 0.02-0.04, the previous tiny
/// model 0.27-0.28); a kit identity given the wrong facing scores above it (asserted in
/// `crates/npt-cli/tests/facing.rs`), and an earlier session measured 1.58 on a sideways
/// character. 1.5x the benchmark's worst set.
pub const DISTORTION_WARNING: f64 = 0.45;

/// The sentence the apps show when a result's edge distortion is above [`DISTORTION_WARNING`].
pub fn distortion_warning(edge_distortion: f64) -> Option<String> {
    (edge_distortion > DISTORTION_WARNING).then(|| {
        format!(
            "the result looks implausible: edge-length distortion {edge_distortion:.2} against the \
             identity mesh (the shipped model scores about 0.3 on its benchmark; warning above \
             {DISTORTION_WARNING}). Likely causes: a wrong facing or up axis (--facing, --up; \
             the viewer's facing and up controls), \
             a mesh that is not one human body, or one far from the training bodies' proportions"
        )
    })
}

/// The shipped correspondence network (`npt_train.corr_train`), in `assets/weights/` beside the
/// pose-transfer model.
pub const DEFAULT_CORR_WEIGHTS: &str = "npt-corr.safetensors";

/// A shipped weights file built into the binary, so an installed `npt` needs no source tree.
/// Paths name it as `embedded:NAME` ([`Embedded::path`]): the apps pass weights around as paths
/// (reports, JSON, `--weights`), and that name is what they show.
#[derive(Debug)]
pub struct Embedded {
    /// The file name in `assets/weights/`.
    pub name: &'static str,
    pub bytes: &'static [u8],
}

/// What a path starts with when it names an [`Embedded`] copy.
pub const EMBEDDED_PREFIX: &str = "embedded:";

/// The default pose-transfer model ([`DEFAULT_WEIGHTS`]), as built.
pub static EMBEDDED_WEIGHTS: Embedded = Embedded {
    name: DEFAULT_WEIGHTS,
    bytes: include_bytes!("../../../assets/weights/npt-mid-maxpool.safetensors"),
};

/// The default correspondence network ([`DEFAULT_CORR_WEIGHTS`]), as built.
pub static EMBEDDED_CORR_WEIGHTS: Embedded = Embedded {
    name: DEFAULT_CORR_WEIGHTS,
    bytes: include_bytes!("../../../assets/weights/npt-corr.safetensors"),
};

/// The body model the fit route uses by default (`npt_runtime::body_model`), in
/// `assets/weights/` beside the networks.
pub const DEFAULT_BODY_MODEL: &str = "npt-body.safetensors";

/// The default body model ([`DEFAULT_BODY_MODEL`], written by `cargo xtask body-model`), as built.
pub static EMBEDDED_BODY_MODEL: Embedded = Embedded {
    name: DEFAULT_BODY_MODEL,
    bytes: include_bytes!("../../../assets/weights/npt-body.safetensors"),
};

impl Embedded {
    /// `embedded:NAME`, the path that names this copy.
    pub fn path(&self) -> PathBuf {
        PathBuf::from(format!("{EMBEDDED_PREFIX}{}", self.name))
    }
}

/// The embedded copy `path` names (`embedded:npt-mid-maxpool.safetensors`), if any. Exact
/// names only: anything else is a file.
pub fn embedded(path: &Path) -> Option<&'static Embedded> {
    let name = path.to_str()?.strip_prefix(EMBEDDED_PREFIX)?;
    [
        &EMBEDDED_WEIGHTS,
        &EMBEDDED_CORR_WEIGHTS,
        &EMBEDDED_BODY_MODEL,
    ]
    .into_iter()
    .find(|e| e.name == name)
}

/// How the apps name a weights location to a person: the file's path, or "embedded copy of NAME".
pub fn describe_weights(path: &Path) -> String {
    match embedded(path) {
        Some(e) => format!("embedded copy of {}", e.name),
        None => path.display().to_string(),
    }
}

/// The model to load: `explicit`, else `$NPT_WEIGHTS`, else the copy of [`DEFAULT_WEIGHTS`]
/// built into the binary ([`EMBEDDED_WEIGHTS`], named `embedded:npt-mid-maxpool.safetensors`).
/// A file in `./assets/weights/` does not take its place: the binary's model stays the one it was
/// built with wherever it runs (cargo rebuilds it when the file in the checkout changes), and
/// another model is always named.
pub fn resolve_weights(explicit: Option<&Path>) -> PathBuf {
    resolve(explicit, std::env::var_os("NPT_WEIGHTS"), &EMBEDDED_WEIGHTS)
}

/// The correspondence network's file: `explicit`, else `$NPT_CORR_WEIGHTS`, else the embedded
/// copy of [`DEFAULT_CORR_WEIGHTS`] ([`EMBEDDED_CORR_WEIGHTS`]), as [`resolve_weights`] does.
pub fn resolve_corr_weights(explicit: Option<&Path>) -> PathBuf {
    resolve(
        explicit,
        std::env::var_os("NPT_CORR_WEIGHTS"),
        &EMBEDDED_CORR_WEIGHTS,
    )
}

fn resolve(explicit: Option<&Path>, var: Option<OsString>, default: &Embedded) -> PathBuf {
    if let Some(p) = explicit {
        return p.to_path_buf();
    }
    match var.filter(|p| !p.is_empty()) {
        Some(p) => PathBuf::from(p),
        None => default.path(),
    }
}

/// Reads the weights tensors at `path`: the embedded copy it names, or the file.
pub(crate) fn read_tensors(path: &Path) -> Result<TensorFile, WeightsError> {
    Ok(match embedded(path) {
        Some(e) => TensorFile::from_bytes(e.bytes)?,
        None => TensorFile::read(path)?,
    })
}

pub struct LoadedWeights {
    pub weights: Weights,
    /// The file, or the embedded copy's `embedded:NAME` ([`describe_weights`] names it).
    pub path: PathBuf,
    /// Set when the file had no architecture metadata and the variant was assumed: the apps show it.
    pub note: Option<String>,
}

pub fn load_weights(
    explicit: Option<&Path>,
    variant: Option<Variant>,
) -> Result<LoadedWeights, RuntimeError> {
    let path = resolve_weights(explicit);
    let weights = read_tensors(&path)
        .and_then(|file| Weights::from_file(file, variant))
        .map_err(|source| RuntimeError::Weights {
            path: path.clone(),
            source,
        })?;
    let note = (!weights.config_from_metadata && variant.is_none()).then(|| {
        format!(
            "{} has no architecture metadata; assuming the {} variant (override with --variant)",
            describe_weights(&path),
            weights.config().variant
        )
    });
    Ok(LoadedWeights {
        weights,
        path,
        note,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_named_file_then_the_variable_then_the_embedded_copy() {
        let var = || Some(OsString::from("from-env.safetensors"));
        let named = Path::new("named.safetensors");
        assert_eq!(
            resolve(Some(named), var(), &EMBEDDED_WEIGHTS),
            PathBuf::from("named.safetensors")
        );
        assert_eq!(
            resolve(None, var(), &EMBEDDED_WEIGHTS),
            PathBuf::from("from-env.safetensors")
        );
        for unset in [None, Some(OsString::new())] {
            assert_eq!(
                resolve(None, unset, &EMBEDDED_CORR_WEIGHTS),
                PathBuf::from("embedded:npt-corr.safetensors")
            );
        }
    }

    #[test]
    fn embedded_names_are_exact() {
        let e = |s: &str| embedded(Path::new(s)).map(|e| e.name);
        assert_eq!(
            e("embedded:npt-mid-maxpool.safetensors"),
            Some(DEFAULT_WEIGHTS)
        );
        assert_eq!(
            e("embedded:npt-corr.safetensors"),
            Some(DEFAULT_CORR_WEIGHTS)
        );
        for other in [
            "npt-mid-maxpool.safetensors",
            "assets/weights/npt-mid-maxpool.safetensors",
            "embedded:npt-tiny-maxpool.safetensors",
            "embedded:",
        ] {
            assert_eq!(e(other), None, "{other}");
        }
        assert_eq!(
            describe_weights(&EMBEDDED_WEIGHTS.path()),
            "embedded copy of npt-mid-maxpool.safetensors"
        );
        assert_eq!(
            describe_weights(Path::new("a/b.safetensors")),
            "a/b.safetensors"
        );
    }

    #[test]
    fn the_embedded_copies_load() {
        let loaded = load_weights(Some(&EMBEDDED_WEIGHTS.path()), None).unwrap();
        assert!(loaded.weights.config_from_metadata && loaded.note.is_none());
        assert_eq!(loaded.path, EMBEDDED_WEIGHTS.path());
        let corr = crate::load_corr_weights(&EMBEDDED_CORR_WEIGHTS.path()).unwrap();
        assert!(corr.config_from_metadata);
        // Each is the network it is named for: the other loader refuses it.
        assert!(crate::load_corr_weights(&EMBEDDED_WEIGHTS.path()).is_err());
        assert!(load_weights(Some(&EMBEDDED_CORR_WEIGHTS.path()), None).is_err());
    }
}

//! Which weights file to load when none is given.

use crate::RuntimeError;
use npt_core::{Variant, Weights};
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

/// `explicit`, else `$NPT_WEIGHTS`, else the default model in `./assets/weights/`, else the one in
/// the source tree this binary was built from.
pub fn resolve_weights(explicit: Option<&Path>) -> PathBuf {
    resolve(explicit, "NPT_WEIGHTS", DEFAULT_WEIGHTS)
}

/// The correspondence network's file: `explicit`, else `$NPT_CORR_WEIGHTS`, else
/// [`DEFAULT_CORR_WEIGHTS`] where [`resolve_weights`] looks.
pub fn resolve_corr_weights(explicit: Option<&Path>) -> PathBuf {
    resolve(explicit, "NPT_CORR_WEIGHTS", DEFAULT_CORR_WEIGHTS)
}

fn resolve(explicit: Option<&Path>, var: &str, default: &str) -> PathBuf {
    if let Some(p) = explicit {
        return p.to_path_buf();
    }
    if let Some(p) = std::env::var_os(var).filter(|p| !p.is_empty()) {
        return PathBuf::from(p);
    }
    let local = Path::new("assets/weights").join(default);
    if local.exists() {
        return local;
    }
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/weights")
        .join(default)
}

pub struct LoadedWeights {
    pub weights: Weights,
    pub path: PathBuf,
    /// Set when the file had no architecture metadata and the variant was assumed: the apps show it.
    pub note: Option<String>,
}

pub fn load_weights(
    explicit: Option<&Path>,
    variant: Option<Variant>,
) -> Result<LoadedWeights, RuntimeError> {
    let path = resolve_weights(explicit);
    let weights = Weights::load(&path, variant).map_err(|source| RuntimeError::Weights {
        path: path.clone(),
        source,
    })?;
    let note = (!weights.config_from_metadata && variant.is_none()).then(|| {
        format!(
            "{} has no architecture metadata; assuming the {} variant (override with --variant)",
            path.display(),
            weights.config().variant
        )
    });
    Ok(LoadedWeights {
        weights,
        path,
        note,
    })
}

//! Which weights file to load when none is given.

use crate::RuntimeError;
use npt_core::{Variant, Weights};
use std::path::{Path, PathBuf};

/// The shipped model the tools use by default (the best one in `assets/weights/`).
pub const DEFAULT_WEIGHTS: &str = "npt-tiny-maxpool.safetensors";

/// `explicit`, else `$NPT_WEIGHTS`, else the default model in `./assets/weights/`, else the one in
/// the source tree this binary was built from.
pub fn resolve_weights(explicit: Option<&Path>) -> PathBuf {
    if let Some(p) = explicit {
        return p.to_path_buf();
    }
    if let Some(p) = std::env::var_os("NPT_WEIGHTS").filter(|p| !p.is_empty()) {
        return PathBuf::from(p);
    }
    let local = Path::new("assets/weights").join(DEFAULT_WEIGHTS);
    if local.exists() {
        return local;
    }
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/weights")
        .join(DEFAULT_WEIGHTS)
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

//! Which weights file to load when none is given.

use anyhow::{Context, Result};
use npt_core::{Variant, Weights};
use std::path::{Path, PathBuf};

/// The shipped model the tools use by default (the best one in `assets/weights/`).
pub const DEFAULT_WEIGHTS: &str = "npt-tiny-maxpool.safetensors";

/// `--weights`, else `$NPT_WEIGHTS`, else the default model in the repository's `assets/weights/`.
pub fn resolve(explicit: Option<&Path>) -> PathBuf {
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

pub fn load(explicit: Option<&Path>, variant: Option<Variant>) -> Result<(Weights, PathBuf)> {
    let path = resolve(explicit);
    let w = Weights::load(&path, variant)
        .with_context(|| format!("cannot load weights {}", path.display()))?;
    if !w.config_from_metadata && variant.is_none() {
        eprintln!(
            "note: {} has no architecture metadata; assuming the {} variant (override with --variant)",
            path.display(),
            w.config().variant
        );
    }
    Ok((w, path))
}

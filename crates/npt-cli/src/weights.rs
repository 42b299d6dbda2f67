//! Loads `--weights` (or the shipped default) and prints the runtime's note when the variant was assumed.

use anyhow::Result;
use npt_core::{Variant, Weights};
use std::path::{Path, PathBuf};

pub fn load(explicit: Option<&Path>, variant: Option<Variant>) -> Result<(Weights, PathBuf)> {
    let loaded = npt_runtime::load_weights(explicit, variant)?;
    if let Some(note) = &loaded.note {
        eprintln!("note: {note}");
    }
    Ok((loaded.weights, loaded.path))
}

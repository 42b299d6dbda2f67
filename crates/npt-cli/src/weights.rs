//! Loads `--weights` (or the shipped default) and prints the runtime's note when the variant was assumed.

use anyhow::Result;
use npt_core::{Variant, Weights};
use std::path::{Path, PathBuf};

/// `--weights` and `--variant`, for every command that runs the network.
#[derive(clap::Args, Debug, Clone)]
pub struct ModelArgs {
    /// Weights file (safetensors); default: the shipped model (assets/weights/npt-mid-maxpool.safetensors,
    /// built into the binary).
    #[arg(long, env = "NPT_WEIGHTS")]
    pub weights: Option<PathBuf>,
    /// Override the network variant of the weights (instance-norm or maxpool).
    #[arg(long)]
    pub variant: Option<Variant>,
}

impl ModelArgs {
    pub fn load(&self) -> Result<(Weights, PathBuf)> {
        load(self.weights.as_deref(), self.variant)
    }
}

pub fn load(explicit: Option<&Path>, variant: Option<Variant>) -> Result<(Weights, PathBuf)> {
    let loaded = npt_runtime::load_weights(explicit, variant)?;
    if let Some(note) = &loaded.note {
        eprintln!("note: {note}");
    }
    Ok((loaded.weights, loaded.path))
}

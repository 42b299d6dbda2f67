//! `--backend auto|gpu|cpu|reference` and `--adapter`, shared by every command.

use anyhow::Result;
use npt_core::corr::{CorrBackend, CorrNetwork};
use npt_core::{Backend, Network};
use npt_runtime::BackendKind;

#[derive(clap::Args, Debug, Clone)]
pub struct BackendArgs {
    /// What runs the network.
    #[arg(long, value_enum, env = "NPT_BACKEND", default_value = "auto")]
    pub backend: BackendKind,
    /// Force a GPU adapter by a substring of its name, backend or type (e.g. "llvmpipe", "nvidia").
    #[arg(long, env = "NPT_ADAPTER")]
    pub adapter: Option<String>,
}

/// Opens the chosen backend; with `auto`, a GPU failure mid-job is announced on stderr and the
/// job continues on the CPU.
pub fn open(args: &BackendArgs, network: &Network) -> Result<Box<dyn Backend + Send>> {
    Ok(npt_runtime::open_backend(
        args.backend,
        args.adapter.as_deref(),
        network,
        Some(Box::new(crate::warnings::warn)),
    )?)
}

/// Opens the correspondence network on the same choice of engine (and the same fallback).
pub fn open_corr(args: &BackendArgs, network: &CorrNetwork) -> Result<Box<dyn CorrBackend + Send>> {
    Ok(npt_runtime::open_corr_backend(
        args.backend,
        args.adapter.as_deref(),
        network,
        Some(Box::new(crate::warnings::warn)),
    )?)
}

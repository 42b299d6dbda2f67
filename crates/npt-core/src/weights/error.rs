//! What can be wrong with a weights file, and the metadata keys it is read by.

use crate::corr::kind::NetworkKind;
use crate::tensors::TensorError;

/// Metadata key holding the architecture as JSON (see [`ModelConfig`]).
pub const CONFIG_KEY: &str = "config";
/// Metadata key holding free-form provenance as a JSON object (data, steps, hardware, PMD...).
pub const PROVENANCE_KEY: &str = "provenance";

#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    /// Reading the file, or a tensor the architecture needs.
    #[error(transparent)]
    File(#[from] TensorError),
    #[error("metadata: {0}")]
    Metadata(String),
    #[error("cannot infer the architecture: {0}")]
    Infer(String),
    /// The file holds another kind of network than the one asked for (see [`NetworkKind`]).
    #[error("the weights file holds {found}, not {expected}")]
    WrongNetwork {
        expected: NetworkKind,
        found: NetworkKind,
    },
}

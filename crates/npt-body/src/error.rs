//! Errors of reading and posing a kit.

use std::path::PathBuf;

use crate::benchmark::PoseSet;
use npt_core::tensors::TensorError;

#[derive(Debug, thiserror::Error)]
pub enum KitError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A truncated or corrupt file, a missing tensor, one of the wrong dtype or shape.
    #[error("kit file: {0}")]
    File(#[from] TensorError),
    #[error("kit metadata: {0}")]
    Metadata(String),
    /// Well-formed tensors whose contents are inconsistent (an index out of range, a bad bone order).
    #[error("kit tensor `{name}`: {message}")]
    Invalid { name: String, message: String },
    #[error("identity {index} is out of range (the kit has {count})")]
    IdentityOutOfRange { index: usize, count: usize },
    #[error("pose {index} is out of range for pose set `{}` ({len} poses)", set.as_str())]
    PoseOutOfRange {
        set: PoseSet,
        index: usize,
        len: usize,
    },
    /// A custom pose with the wrong number of bone rotations.
    #[error("a pose needs {expected} bone rotations, got {found}")]
    PoseLength { expected: usize, found: usize },
}

impl KitError {
    pub(crate) fn invalid(name: &str, message: impl Into<String>) -> Self {
        Self::Invalid {
            name: name.to_string(),
            message: message.into(),
        }
    }
}

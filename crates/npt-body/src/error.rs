//! Errors of reading and posing a kit.

use std::path::PathBuf;

use crate::benchmark::PoseSet;

#[derive(Debug, thiserror::Error)]
pub enum KitError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file ends before the data its header declares.
    #[error("kit file is truncated: {0}")]
    Truncated(String),
    /// Not a safetensors file, or one whose header is corrupt.
    #[error("kit file is not valid safetensors: {0}")]
    Format(String),
    #[error("kit metadata: {0}")]
    Metadata(String),
    #[error("kit has no tensor `{0}`")]
    MissingTensor(String),
    /// A tensor of the wrong dtype or shape.
    #[error("kit tensor `{name}`: expected {expected}, found {found}")]
    Tensor {
        name: String,
        expected: String,
        found: String,
    },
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

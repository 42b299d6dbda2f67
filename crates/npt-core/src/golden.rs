//! Golden vectors exported by the PyTorch reference (`python -m npt_train.export_golden`): weights,
//! inputs in normalized space, and PyTorch's outputs. Shared by every backend's parity tests.

use crate::tensors::{TensorError, TensorFile};
use crate::weights::{Weights, WeightsError};
use glam::Vec3;
use std::path::{Path, PathBuf};

pub const CASES: &[&str] = &[
    "instance_norm",
    "maxpool",
    "instance_norm_diffcount",
    "maxpool_diffcount",
    // A tiny model after a few steps of `npt_train.train`, on kit meshes (`python -m npt_train.smoke`).
    "trained_smoke",
];

pub struct GoldenCase {
    pub name: String,
    pub weights: Weights,
    pub identity: Vec<Vec3>,
    pub poses: Vec<Vec<Vec3>>,
    pub outputs: Vec<Vec<Vec3>>,
    pub resample_seed: u64,
}

/// `tests/data` of the workspace.
pub fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data")
}

pub(crate) fn points(file: &TensorFile, name: &str) -> Result<Vec<Vec<Vec3>>, WeightsError> {
    let t = file.get(name)?;
    let (b, v) = match t.shape[..] {
        [v, 3] => (1, v),
        [b, v, 3] => (b, v),
        _ => {
            return Err(TensorError::Mismatch {
                name: name.into(),
                expected: "[V, 3] or [B, V, 3]".into(),
                found: format!("{:?}", t.shape),
            }
            .into())
        }
    };
    Ok((0..b)
        .map(|i| {
            (0..v)
                .map(|j| Vec3::from_slice(&t.data[(i * v + j) * 3..(i * v + j) * 3 + 3]))
                .collect()
        })
        .collect())
}

impl GoldenCase {
    pub fn load(name: &str) -> Result<Self, WeightsError> {
        let file = TensorFile::read(&data_dir().join(format!("golden_{name}.safetensors")))?;
        let identity = points(&file, "golden.identity")?.remove(0);
        let poses = points(&file, "golden.pose")?;
        let outputs = points(&file, "golden.output")?;
        let resample_seed = file
            .metadata
            .get("golden.resample_seed")
            .and_then(|s| s.parse().ok())
            .unwrap_or(crate::resample::DEFAULT_SEED);
        let weights = Weights::from_file(file, None)?;
        Ok(Self {
            name: name.into(),
            weights,
            identity,
            poses,
            outputs,
            resample_seed,
        })
    }
}

//! Golden vectors of the correspondence network, exported by the PyTorch module
//! (`python -m npt_train.export_corr_golden`): weights, meshes of awkward vertex counts in the
//! network frame, and PyTorch's output for each mesh run on its own. Shared by every engine's parity
//! tests (`crate::testing::corr_parity`).

use super::weights::CorrWeights;
use crate::golden::{data_dir, points};
use crate::tensors::{TensorError, TensorFile};
use crate::weights::WeightsError;
use glam::Vec3;

/// `tests/data/golden_<name>.safetensors` files every corr engine is checked against.
pub const CORR_CASES: &[&str] = &[
    // corr-v1, widths [17, 40, 67, 70, 33, 65, 19] (remainders for every tile and SIMD width),
    // meshes of 4, 37 and 1001 vertices.
    "corr_awkward",
    // corr-v2, the same widths and vertex counts, its own seed.
    "corr_v2_awkward",
];

/// Metadata key: how many meshes the file holds (`golden.mesh.<k>`, `golden.output.<k>`).
pub const MESHES_KEY: &str = "golden.meshes";

pub struct CorrGoldenCase {
    pub name: String,
    pub weights: CorrWeights,
    pub meshes: Vec<Vec<Vec3>>,
    pub outputs: Vec<Vec<Vec3>>,
}

impl CorrGoldenCase {
    pub fn load(name: &str) -> Result<Self, WeightsError> {
        let file = TensorFile::read(&data_dir().join(format!("golden_{name}.safetensors")))?;
        let count: usize = file
            .metadata
            .get(MESHES_KEY)
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| WeightsError::Metadata(format!("`{MESHES_KEY}` is missing")))?;
        let mut meshes = Vec::with_capacity(count);
        let mut outputs = Vec::with_capacity(count);
        for k in 0..count {
            let mesh = points(&file, &format!("golden.mesh.{k}"))?.remove(0);
            let out = points(&file, &format!("golden.output.{k}"))?.remove(0);
            if out.len() != mesh.len() {
                return Err(TensorError::Mismatch {
                    name: format!("golden.output.{k}"),
                    expected: format!("{} vertices", mesh.len()),
                    found: format!("{}", out.len()),
                }
                .into());
            }
            meshes.push(mesh);
            outputs.push(out);
        }
        Ok(Self {
            name: name.into(),
            weights: CorrWeights::from_file(file)?,
            meshes,
            outputs,
        })
    }
}

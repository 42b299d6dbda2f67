//! A loaded correspondence network: safetensors weights ([`crate::tensors`]) under `CorrNet`'s
//! state_dict names (`conv1.weight` ... `conv8.bias`, and `global4` / `global6` in corr-v2), the
//! architecture from the metadata config (`npt_train.corr_train.save_corr_weights` writes it) or
//! inferred from the tensors.

use super::config::{CorrArchitecture, CorrConfig};
use super::detect::network_kind;
use super::kind::NetworkKind;
use super::network::CorrNetwork;
use crate::tensors::{Tensor, TensorFile};
use crate::weights::{
    conv_from, provenance_of, serialize_convs, unexpected_tensors, WeightsError, CONFIG_KEY,
};
use std::collections::BTreeMap;
use std::path::Path;

/// A loaded correspondence network and what its file says about itself.
#[derive(Debug, Clone)]
pub struct CorrWeights {
    pub network: CorrNetwork,
    /// True when the architecture came from metadata, false when inferred from shapes.
    pub config_from_metadata: bool,
    /// Tensors in the file that the architecture does not use (sorted).
    pub unexpected: Vec<String>,
    pub metadata: BTreeMap<String, String>,
}

impl CorrWeights {
    pub fn load(path: &Path) -> Result<Self, WeightsError> {
        Self::from_file(TensorFile::read(path)?)
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<Self, WeightsError> {
        Self::from_file(TensorFile::from_bytes(bytes)?)
    }

    /// Checks that the file holds a correspondence network (an NPT file is
    /// [`WeightsError::WrongNetwork`]), then every tensor's name, shape and values.
    pub fn from_file(file: TensorFile) -> Result<Self, WeightsError> {
        let found = network_kind(&file)?;
        if found != NetworkKind::Corr {
            return Err(WeightsError::WrongNetwork {
                expected: NetworkKind::Corr,
                found,
            });
        }
        let (config, from_meta) = config_of(&file)?;
        let network =
            CorrNetwork::build(config, |name, inp, out| conv_from(&file, name, inp, out))?;
        Ok(Self {
            network,
            config_from_metadata: from_meta,
            unexpected: unexpected_tensors(&file, config.tensor_shapes()),
            metadata: file.metadata,
        })
    }

    pub fn config(&self) -> &CorrConfig {
        &self.network.config
    }

    pub fn provenance(&self) -> serde_json::Value {
        provenance_of(&self.metadata)
    }
}

/// The architecture: from the metadata when present, else inferred as `npt_train.corr_train.
/// config_of_state` does: corr-v2 when `global4.weight` is present, the widths from the outputs of
/// `conv1..conv7`.
fn config_of(file: &TensorFile) -> Result<(CorrConfig, bool), WeightsError> {
    if let Some(json) = file.metadata.get(CONFIG_KEY) {
        let c = CorrConfig::from_json(json)
            .map_err(|e| WeightsError::Metadata(format!("`{CONFIG_KEY}` is not valid: {e}")))?;
        return Ok((c, true));
    }
    let mut widths = [0; 7];
    for (k, w) in widths.iter_mut().enumerate() {
        let name = format!("conv{}.weight", k + 1);
        *w =
            file.get(&name)?.shape.first().copied().ok_or_else(|| {
                WeightsError::Infer(format!("tensor `{name}` has an empty shape"))
            })?;
    }
    let architecture = if file.tensors.contains_key("global4.weight")
        || file.non_float.contains_key("global4.weight")
    {
        CorrArchitecture::V2
    } else {
        CorrArchitecture::V1
    };
    let c = CorrConfig {
        architecture,
        widths,
    };
    c.check().map_err(WeightsError::Infer)?;
    Ok((c, false))
}

/// Serializes a correspondence network as safetensors (f32, PyTorch names and shapes) with its config
/// and provenance, plus `extra` tensors.
pub fn corr_to_safetensors(
    network: &CorrNetwork,
    provenance: &serde_json::Value,
    extra: &[(String, Tensor)],
) -> Result<Vec<u8>, WeightsError> {
    serialize_convs(
        network.named_convs(),
        network.config.to_json(),
        provenance,
        extra,
    )
}

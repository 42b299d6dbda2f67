//! A loaded model: safetensors weights ([`crate::tensors`]) with the reference implementation's
//! PyTorch parameter names, the architecture from metadata or inferred from shapes.

use crate::config::{ModelConfig, Variant};
use crate::corr::detect::network_kind;
use crate::corr::kind::NetworkKind;
use crate::network::{Conv, Network};
use crate::tensors::{Tensor, TensorFile};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

mod error;

pub use error::{WeightsError, CONFIG_KEY, PROVENANCE_KEY};

/// What the weights file holds beyond its tensors: the architecture and provenance.
trait WeightsFile {
    fn config(&self, default_variant: Variant) -> Result<(ModelConfig, bool), WeightsError>;
    fn unexpected(&self, config: &ModelConfig) -> Vec<String>;
}

impl WeightsFile for TensorFile {
    /// The architecture: from the metadata when present, else inferred from the tensor shapes (the
    /// variant cannot be seen in shapes; `default_variant` decides).
    fn config(&self, default_variant: Variant) -> Result<(ModelConfig, bool), WeightsError> {
        if let Some(json) = self.metadata.get(CONFIG_KEY) {
            let c = ModelConfig::from_json(json)
                .map_err(|e| WeightsError::Metadata(format!("`{CONFIG_KEY}` is not valid: {e}")))?;
            c.check().map_err(WeightsError::Metadata)?;
            return Ok((c, true));
        }
        let out = |name: &str| -> Result<usize, WeightsError> {
            let t = self.get(name)?;
            t.shape
                .first()
                .copied()
                .ok_or_else(|| WeightsError::Infer(format!("tensor `{name}` has an empty shape")))
        };
        let c = ModelConfig {
            variant: default_variant,
            encoder_widths: [
                out("encoder.conv1.weight")?,
                out("encoder.conv2.weight")?,
                out("encoder.conv3.weight")?,
            ],
            decoder_widths: [
                out("decoder.conv1.weight")?,
                out("decoder.conv2.weight")?,
                out("decoder.conv3.weight")?,
            ],
        };
        c.check().map_err(WeightsError::Infer)?;
        Ok((c, false))
    }

    /// Names present in the file that the architecture does not use.
    fn unexpected(&self, config: &ModelConfig) -> Vec<String> {
        unexpected_tensors(self, config.tensor_shapes())
    }
}

/// Names present in `file` that are not among `known` (name, shape) pairs, sorted.
pub(crate) fn unexpected_tensors(
    file: &TensorFile,
    known: Vec<(String, Vec<usize>)>,
) -> Vec<String> {
    let known: std::collections::HashSet<String> = known.into_iter().map(|(n, _)| n).collect();
    let mut v: Vec<String> = file
        .tensors
        .keys()
        .chain(file.non_float.keys())
        .filter(|k| !known.contains(*k))
        .cloned()
        .collect();
    v.sort();
    v
}

/// The [`PROVENANCE_KEY`] metadata as JSON (an empty object when absent or not JSON).
pub(crate) fn provenance_of(metadata: &BTreeMap<String, String>) -> serde_json::Value {
    metadata
        .get(PROVENANCE_KEY)
        .and_then(|s| serde_json::from_str(s).ok())
        .unwrap_or_else(|| serde_json::json!({}))
}

/// A loaded model: the network and what the file says about itself.
#[derive(Debug, Clone)]
pub struct Weights {
    pub network: Network,
    /// True when the architecture came from metadata, false when inferred from shapes.
    pub config_from_metadata: bool,
    /// Tensors in the file that the architecture does not use (sorted).
    pub unexpected: Vec<String>,
    pub metadata: BTreeMap<String, String>,
}

/// The network from a tensor file, checking every name and shape.
fn network_from(config: ModelConfig, file: &TensorFile) -> Result<Network, WeightsError> {
    config.check().map_err(WeightsError::Metadata)?;
    Network::build(config, |name, inp, out| conv_from(file, name, inp, out))
}

/// The convolution `name` (`name.weight` `[out, inp, 1]`, `name.bias` `[out]`), shapes and values checked.
pub(crate) fn conv_from(
    file: &TensorFile,
    name: &str,
    inp: usize,
    out: usize,
) -> Result<Conv, WeightsError> {
    let w = file.expect(&format!("{name}.weight"), &[out, inp, 1])?;
    let b = file.expect(&format!("{name}.bias"), &[out])?;
    Ok(Conv {
        inp,
        out,
        weight: w.data.clone(),
        bias: b.data.clone(),
    })
}

impl Weights {
    /// Loads a weights file. `variant` overrides the file's variant (needed for files without metadata,
    /// whose variant cannot be inferred; they default to maxpool, what the reference trains).
    pub fn load(path: &Path, variant: Option<Variant>) -> Result<Self, WeightsError> {
        Self::from_file(TensorFile::read(path)?, variant)
    }

    pub fn from_bytes(bytes: &[u8], variant: Option<Variant>) -> Result<Self, WeightsError> {
        Self::from_file(TensorFile::from_bytes(bytes)?, variant)
    }

    pub fn from_file(file: TensorFile, variant: Option<Variant>) -> Result<Self, WeightsError> {
        let found = network_kind(&file)?;
        if found != NetworkKind::Npt {
            return Err(WeightsError::WrongNetwork {
                expected: NetworkKind::Npt,
                found,
            });
        }
        let (mut config, from_meta) = file.config(variant.unwrap_or(Variant::MaxPool))?;
        if let Some(v) = variant {
            config.variant = v;
        }
        let network = network_from(config, &file)?;
        Ok(Self {
            network,
            config_from_metadata: from_meta,
            unexpected: file.unexpected(&config),
            metadata: file.metadata,
        })
    }

    pub fn config(&self) -> &ModelConfig {
        &self.network.config
    }

    pub fn provenance(&self) -> serde_json::Value {
        provenance_of(&self.metadata)
    }
}

/// Serializes a network as safetensors (f32, PyTorch names and shapes) with config and provenance.
pub fn to_safetensors(
    network: &Network,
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

/// Named convolutions as `name.weight` `[out, in, 1]` and `name.bias` `[out]`, plus `extra`, with the
/// config and provenance metadata.
pub(crate) fn serialize_convs(
    convs: Vec<(String, &Conv)>,
    config_json: String,
    provenance: &serde_json::Value,
    extra: &[(String, Tensor)],
) -> Result<Vec<u8>, WeightsError> {
    let mut tensors: Vec<(String, Tensor)> = Vec::new();
    for (name, conv) in convs {
        tensors.push((
            format!("{name}.weight"),
            Tensor {
                shape: vec![conv.out, conv.inp, 1],
                data: conv.weight.clone(),
            },
        ));
        tensors.push((
            format!("{name}.bias"),
            Tensor {
                shape: vec![conv.out],
                data: conv.bias.clone(),
            },
        ));
    }
    tensors.extend(extra.iter().cloned());
    let mut meta = HashMap::new();
    meta.insert(CONFIG_KEY.to_string(), config_json);
    meta.insert(PROVENANCE_KEY.to_string(), provenance.to_string());
    Ok(TensorFile::serialize(&tensors, meta)?)
}

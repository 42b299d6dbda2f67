//! Safetensors weights with the reference implementation's PyTorch parameter names.

use crate::config::{ModelConfig, Variant};
use crate::network::Network;
use safetensors::{Dtype, SafeTensors};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// Metadata key holding the architecture as JSON (see [`ModelConfig`]).
pub const CONFIG_KEY: &str = "config";
/// Metadata key holding free-form provenance as a JSON object (data, steps, hardware, PMD...).
pub const PROVENANCE_KEY: &str = "provenance";

#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    #[error("cannot read or write {path}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("not a valid safetensors file (truncated or corrupt?): {0}")]
    Format(String),
    #[error("tensor `{name}` is missing")]
    MissingTensor { name: String },
    #[error("tensor `{name}` has shape {found:?}, expected {expected:?}")]
    Shape {
        name: String,
        expected: Vec<usize>,
        found: Vec<usize>,
    },
    #[error("tensor `{name}` has unsupported dtype {dtype} (expected F32, F16, BF16 or F64)")]
    Dtype { name: String, dtype: String },
    #[error("tensor `{name}` contains NaN or infinite values")]
    NonFinite { name: String },
    #[error("metadata: {0}")]
    Metadata(String),
    #[error("cannot infer the architecture: {0}")]
    Infer(String),
}

/// One tensor converted to f32, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// The raw contents of a weights file: every tensor, and the metadata strings.
#[derive(Debug, Clone, Default)]
pub struct TensorFile {
    pub tensors: HashMap<String, Tensor>,
    pub metadata: BTreeMap<String, String>,
}

impl TensorFile {
    pub fn read(path: &Path) -> Result<Self, WeightsError> {
        let bytes = std::fs::read(path).map_err(|source| WeightsError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(&bytes)
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<Self, WeightsError> {
        let st =
            SafeTensors::deserialize(bytes).map_err(|e| WeightsError::Format(e.to_string()))?;
        let (_, meta) =
            SafeTensors::read_metadata(bytes).map_err(|e| WeightsError::Format(e.to_string()))?;
        let metadata = meta
            .metadata()
            .clone()
            .unwrap_or_default()
            .into_iter()
            .collect();
        let mut tensors = HashMap::new();
        for (name, view) in st.iter() {
            let data = to_f32(view.dtype(), view.data()).ok_or_else(|| WeightsError::Dtype {
                name: name.to_string(),
                dtype: format!("{:?}", view.dtype()),
            })?;
            tensors.insert(
                name.to_string(),
                Tensor {
                    shape: view.shape().to_vec(),
                    data,
                },
            );
        }
        Ok(Self { tensors, metadata })
    }

    /// Takes a tensor by name, checking its shape.
    pub fn expect(&self, name: &str, shape: &[usize]) -> Result<&Tensor, WeightsError> {
        let t = self
            .tensors
            .get(name)
            .ok_or_else(|| WeightsError::MissingTensor { name: name.into() })?;
        if t.shape != shape {
            return Err(WeightsError::Shape {
                name: name.into(),
                expected: shape.to_vec(),
                found: t.shape.clone(),
            });
        }
        if t.data.iter().any(|x| !x.is_finite()) {
            return Err(WeightsError::NonFinite { name: name.into() });
        }
        Ok(t)
    }

    /// The architecture: from the metadata when present, else inferred from the tensor shapes (the
    /// variant cannot be seen in shapes; `default_variant` decides).
    pub fn config(&self, default_variant: Variant) -> Result<(ModelConfig, bool), WeightsError> {
        if let Some(json) = self.metadata.get(CONFIG_KEY) {
            let c = ModelConfig::from_json(json)
                .map_err(|e| WeightsError::Metadata(format!("`{CONFIG_KEY}` is not valid: {e}")))?;
            c.check().map_err(WeightsError::Metadata)?;
            return Ok((c, true));
        }
        let out = |name: &str| -> Result<usize, WeightsError> {
            let t = self
                .tensors
                .get(name)
                .ok_or_else(|| WeightsError::MissingTensor { name: name.into() })?;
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

    /// Provenance metadata parsed as JSON (an empty object when absent or unparsable).
    pub fn provenance(&self) -> serde_json::Value {
        self.metadata
            .get(PROVENANCE_KEY)
            .and_then(|s| serde_json::from_str(s).ok())
            .unwrap_or_else(|| serde_json::json!({}))
    }

    /// Names present in the file that the architecture does not use.
    pub fn unexpected(&self, config: &ModelConfig) -> Vec<String> {
        let known: std::collections::HashSet<String> =
            config.tensor_shapes().into_iter().map(|(n, _)| n).collect();
        let mut v: Vec<String> = self
            .tensors
            .keys()
            .filter(|k| !known.contains(*k))
            .cloned()
            .collect();
        v.sort();
        v
    }
}

fn to_f32(dtype: Dtype, bytes: &[u8]) -> Option<Vec<f32>> {
    Some(match dtype {
        Dtype::F32 => bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect(),
        Dtype::F64 => bytes
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().unwrap_or([0; 8])) as f32)
            .collect(),
        Dtype::F16 => bytes
            .chunks_exact(2)
            .map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32())
            .collect(),
        Dtype::BF16 => bytes
            .chunks_exact(2)
            .map(|b| half::bf16::from_le_bytes([b[0], b[1]]).to_f32())
            .collect(),
        _ => return None,
    })
}

/// A loaded model: the network and what the file says about itself.
#[derive(Debug, Clone)]
pub struct Weights {
    pub network: Network,
    /// True when the architecture came from metadata, false when inferred from shapes.
    pub config_from_metadata: bool,
    pub metadata: BTreeMap<String, String>,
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
        let (mut config, from_meta) = file.config(variant.unwrap_or(Variant::MaxPool))?;
        if let Some(v) = variant {
            config.variant = v;
        }
        let network = Network::from_tensors(config, &file)?;
        Ok(Self {
            network,
            config_from_metadata: from_meta,
            metadata: file.metadata,
        })
    }

    pub fn config(&self) -> &ModelConfig {
        &self.network.config
    }

    pub fn provenance(&self) -> serde_json::Value {
        self.metadata
            .get(PROVENANCE_KEY)
            .and_then(|s| serde_json::from_str(s).ok())
            .unwrap_or_else(|| serde_json::json!({}))
    }
}

/// Serializes a network as safetensors (f32, PyTorch names and shapes) with config and provenance.
pub fn to_safetensors(
    network: &Network,
    provenance: &serde_json::Value,
    extra: &[(String, Tensor)],
) -> Result<Vec<u8>, WeightsError> {
    let mut owned: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    for (name, conv) in network.named_convs() {
        owned.push((
            format!("{name}.weight"),
            vec![conv.out, conv.inp, 1],
            bytemuck::cast_slice(&conv.weight).to_vec(),
        ));
        owned.push((
            format!("{name}.bias"),
            vec![conv.out],
            bytemuck::cast_slice(&conv.bias).to_vec(),
        ));
    }
    for (name, t) in extra {
        owned.push((
            name.clone(),
            t.shape.clone(),
            bytemuck::cast_slice(&t.data).to_vec(),
        ));
    }
    let views = owned
        .iter()
        .map(|(n, s, d)| {
            safetensors::tensor::TensorView::new(Dtype::F32, s.clone(), d)
                .map(|v| (n.clone(), v))
                .map_err(|e| WeightsError::Format(e.to_string()))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut meta = HashMap::new();
    meta.insert(CONFIG_KEY.to_string(), network.config.to_json());
    meta.insert(PROVENANCE_KEY.to_string(), provenance.to_string());
    safetensors::serialize(views, Some(meta)).map_err(|e| WeightsError::Format(e.to_string()))
}

//! The safetensors file format, for every file npt reads: weights and the body kit. One reader:
//! a length check that names a truncation with its sizes, dtype- and shape-checked typed views,
//! and an owned all-float form ([`TensorFile`]) for weights, converting F16/BF16/F64 to f32.

use safetensors::{Dtype, SafeTensors};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum TensorError {
    #[error("cannot read {path}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file ends before the data its header declares.
    #[error("the file is truncated: {0}")]
    Truncated(String),
    /// Not a safetensors file, or one whose header is corrupt.
    #[error("not a valid safetensors file: {0}")]
    Format(String),
    #[error("tensor `{0}` is missing")]
    Missing(String),
    /// A tensor of the wrong dtype or shape.
    #[error("tensor `{name}`: expected {expected}, found {found}")]
    Mismatch {
        name: String,
        expected: String,
        found: String,
    },
    #[error("tensor `{name}` has unsupported dtype {dtype} (expected F32, F16, BF16 or F64)")]
    Dtype { name: String, dtype: String },
    #[error("tensor `{0}` contains NaN or infinite values")]
    NonFinite(String),
}

/// One expected dimension: a fixed size, or any.
pub type Dim = Option<usize>;

/// A parsed file borrowing its bytes: typed reads of single tensors.
pub struct Safetensors<'a> {
    st: SafeTensors<'a>,
    pub metadata: BTreeMap<String, String>,
}

impl<'a> Safetensors<'a> {
    /// Parses the buffer; a file cut short is [`TensorError::Truncated`] with the sizes involved.
    pub fn parse(bytes: &'a [u8]) -> Result<Self, TensorError> {
        check_length(bytes)?;
        let (_, meta) =
            SafeTensors::read_metadata(bytes).map_err(|e| TensorError::Format(e.to_string()))?;
        let metadata = meta
            .metadata()
            .clone()
            .unwrap_or_default()
            .into_iter()
            .collect();
        let st = SafeTensors::deserialize(bytes).map_err(|e| TensorError::Format(e.to_string()))?;
        Ok(Self { st, metadata })
    }

    pub fn names(&self) -> Vec<String> {
        self.st.names().into_iter().map(str::to_string).collect()
    }

    /// The dtype of tensor `name` ("F32", "F16", ...), if the file has it.
    pub fn dtype(&self, name: &str) -> Option<String> {
        self.st
            .tensor(name)
            .ok()
            .map(|v| format!("{:?}", v.dtype()))
    }

    fn view(
        &self,
        name: &str,
        dtype: Dtype,
        shape: &[Dim],
    ) -> Result<(Vec<usize>, &'a [u8]), TensorError> {
        let view = self
            .st
            .tensor(name)
            .map_err(|_| TensorError::Missing(name.to_string()))?;
        let found = view.shape().to_vec();
        let shape_ok = found.len() == shape.len()
            && found
                .iter()
                .zip(shape)
                .all(|(f, e)| e.is_none_or(|e| e == *f));
        if view.dtype() != dtype || !shape_ok {
            return Err(TensorError::Mismatch {
                name: name.to_string(),
                expected: describe(dtype, shape),
                found: format!("{:?} {:?}", view.dtype(), found),
            });
        }
        Ok((found, view.data()))
    }

    /// An F32 tensor of `shape` (exactly that dtype): its shape and values.
    pub fn f32(&self, name: &str, shape: &[Dim]) -> Result<(Vec<usize>, Vec<f32>), TensorError> {
        let (s, data) = self.view(name, Dtype::F32, shape)?;
        Ok((s, words(data).map(f32::from_le_bytes).collect()))
    }

    /// An F64 tensor of `shape` (exactly that dtype): its shape and values.
    pub fn f64(&self, name: &str, shape: &[Dim]) -> Result<(Vec<usize>, Vec<f64>), TensorError> {
        let (s, data) = self.view(name, Dtype::F64, shape)?;
        Ok((
            s,
            data.chunks_exact(8)
                .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
                .collect(),
        ))
    }

    /// A float tensor of `shape` stored as F32 or F16 (a file may halve a large tensor), as f32.
    pub fn f32_or_f16(
        &self,
        name: &str,
        shape: &[Dim],
    ) -> Result<(Vec<usize>, Vec<f32>), TensorError> {
        match self.view(name, Dtype::F16, shape) {
            Ok((s, data)) => Ok((
                s,
                data.chunks_exact(2)
                    .map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32())
                    .collect(),
            )),
            Err(TensorError::Mismatch { .. }) => self.f32(name, shape),
            Err(e) => Err(e),
        }
    }

    pub fn i32(&self, name: &str, shape: &[Dim]) -> Result<(Vec<usize>, Vec<i32>), TensorError> {
        let (s, data) = self.view(name, Dtype::I32, shape)?;
        Ok((s, words(data).map(i32::from_le_bytes).collect()))
    }

    pub fn i16(&self, name: &str, shape: &[Dim]) -> Result<(Vec<usize>, Vec<i16>), TensorError> {
        let (s, data) = self.view(name, Dtype::I16, shape)?;
        Ok((
            s,
            data.chunks_exact(2)
                .map(|c| i16::from_le_bytes([c[0], c[1]]))
                .collect(),
        ))
    }

    /// Any float tensor as f32, whatever its shape.
    pub fn floats(&self, name: &str) -> Result<Tensor, TensorError> {
        let view = self
            .st
            .tensor(name)
            .map_err(|_| TensorError::Missing(name.to_string()))?;
        let data = to_f32(view.dtype(), view.data()).ok_or_else(|| TensorError::Dtype {
            name: name.to_string(),
            dtype: format!("{:?}", view.dtype()),
        })?;
        Ok(Tensor {
            shape: view.shape().to_vec(),
            data,
        })
    }
}

fn words(data: &[u8]) -> impl Iterator<Item = [u8; 4]> + '_ {
    data.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]])
}

fn describe(dtype: Dtype, shape: &[Dim]) -> String {
    let dims: Vec<String> = shape
        .iter()
        .map(|d| d.map_or_else(|| "_".to_string(), |v| v.to_string()))
        .collect();
    format!("{dtype:?} [{}]", dims.join(", "))
}

/// Compares the file length with what the header declares (8-byte length, JSON header, data).
fn check_length(bytes: &[u8]) -> Result<(), TensorError> {
    let len = bytes.len();
    if len < 8 {
        return Err(TensorError::Truncated(format!(
            "{len} bytes, less than the 8-byte header length"
        )));
    }
    let mut n = [0u8; 8];
    n.copy_from_slice(&bytes[..8]);
    let header_end = 8u64.saturating_add(u64::from_le_bytes(n));
    if header_end > len as u64 {
        return Err(TensorError::Truncated(format!(
            "{len} bytes, but the header alone declares {header_end}"
        )));
    }
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..header_end as usize])
        .map_err(|e| TensorError::Format(format!("header is not JSON: {e}")))?;
    let data_end = header
        .as_object()
        .into_iter()
        .flat_map(|o| o.values())
        .filter_map(|t| t.get("data_offsets")?.get(1)?.as_u64())
        .max()
        .unwrap_or(0);
    let expected = header_end.saturating_add(data_end);
    if (len as u64) < expected {
        return Err(TensorError::Truncated(format!(
            "{len} bytes, but the header declares {expected} (tensor data cut short)"
        )));
    }
    Ok(())
}

fn to_f32(dtype: Dtype, bytes: &[u8]) -> Option<Vec<f32>> {
    Some(match dtype {
        Dtype::F32 => words(bytes).map(f32::from_le_bytes).collect(),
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

/// One tensor converted to f32, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// A whole file, owned: every float tensor as f32, and the metadata strings.
#[derive(Debug, Clone, Default)]
pub struct TensorFile {
    pub tensors: HashMap<String, Tensor>,
    /// Tensors that are not floats (name -> dtype), kept apart: a saved PyTorch state dict may
    /// carry integer counters beside the weights. Asking for one by name is a dtype error.
    pub non_float: BTreeMap<String, String>,
    pub metadata: BTreeMap<String, String>,
}

impl TensorFile {
    pub fn read(path: &Path) -> Result<Self, TensorError> {
        let bytes = std::fs::read(path).map_err(|source| TensorError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(&bytes)
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<Self, TensorError> {
        let file = Safetensors::parse(bytes)?;
        let mut tensors = HashMap::new();
        let mut non_float = BTreeMap::new();
        for name in file.names() {
            match file.floats(&name) {
                Ok(t) => {
                    tensors.insert(name, t);
                }
                Err(TensorError::Dtype { dtype, .. }) => {
                    non_float.insert(name, dtype);
                }
                Err(e) => return Err(e),
            }
        }
        Ok(Self {
            tensors,
            non_float,
            metadata: file.metadata,
        })
    }

    /// A float tensor by name: a dtype error for a non-float one, missing when absent.
    pub fn get(&self, name: &str) -> Result<&Tensor, TensorError> {
        self.tensors
            .get(name)
            .ok_or_else(|| match self.non_float.get(name) {
                Some(dtype) => TensorError::Dtype {
                    name: name.into(),
                    dtype: dtype.clone(),
                },
                None => TensorError::Missing(name.into()),
            })
    }

    /// A tensor by name, checking its shape and that every value is finite.
    pub fn expect(&self, name: &str, shape: &[usize]) -> Result<&Tensor, TensorError> {
        let t = self.get(name)?;
        if t.shape != shape {
            return Err(TensorError::Mismatch {
                name: name.into(),
                expected: format!("{shape:?}"),
                found: format!("{:?}", t.shape),
            });
        }
        if t.data.iter().any(|x| !x.is_finite()) {
            return Err(TensorError::NonFinite(name.into()));
        }
        Ok(t)
    }

    /// Serializes `tensors` (f32) with `metadata` strings.
    pub fn serialize(
        tensors: &[(String, Tensor)],
        metadata: HashMap<String, String>,
    ) -> Result<Vec<u8>, TensorError> {
        let bytes: Vec<(&str, &Tensor, &[u8])> = tensors
            .iter()
            .map(|(n, t)| (n.as_str(), t, bytemuck::cast_slice::<f32, u8>(&t.data)))
            .collect();
        let views = bytes
            .iter()
            .map(|(n, t, d)| {
                safetensors::tensor::TensorView::new(Dtype::F32, t.shape.clone(), d)
                    .map(|v| (n.to_string(), v))
                    .map_err(|e| TensorError::Format(e.to_string()))
            })
            .collect::<Result<Vec<_>, _>>()?;
        safetensors::serialize(views, Some(metadata))
            .map_err(|e| TensorError::Format(e.to_string()))
    }
}

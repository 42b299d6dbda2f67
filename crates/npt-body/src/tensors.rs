//! Typed, shape-checked reads from the kit's safetensors buffer.

use std::collections::HashMap;

use safetensors::{Dtype, SafeTensors};

use crate::error::KitError;

pub(crate) struct Tensors<'a> {
    st: SafeTensors<'a>,
}

/// One expected dimension: a fixed size, or any.
pub(crate) type Dim = Option<usize>;

impl<'a> Tensors<'a> {
    /// Parses the buffer; a file cut short is reported as [`KitError::Truncated`] with the sizes involved.
    pub fn parse(bytes: &'a [u8]) -> Result<(Self, HashMap<String, String>), KitError> {
        check_length(bytes)?;
        let (_, meta) =
            SafeTensors::read_metadata(bytes).map_err(|e| KitError::Format(e.to_string()))?;
        let metadata = meta.metadata().clone().unwrap_or_default();
        let st = SafeTensors::deserialize(bytes).map_err(|e| KitError::Format(e.to_string()))?;
        Ok((Self { st }, metadata))
    }

    fn view(
        &self,
        name: &str,
        dtype: Dtype,
        shape: &[Dim],
    ) -> Result<(Vec<usize>, &'a [u8]), KitError> {
        let view = self
            .st
            .tensor(name)
            .map_err(|_| KitError::MissingTensor(name.to_string()))?;
        let found = view.shape().to_vec();
        let shape_ok = found.len() == shape.len()
            && found
                .iter()
                .zip(shape)
                .all(|(f, e)| e.is_none_or(|e| e == *f));
        if view.dtype() != dtype || !shape_ok {
            return Err(KitError::Tensor {
                name: name.to_string(),
                expected: describe(dtype, shape),
                found: format!("{:?} {:?}", view.dtype(), found),
            });
        }
        Ok((found, view.data()))
    }

    pub fn f32(&self, name: &str, shape: &[Dim]) -> Result<(Vec<usize>, Vec<f32>), KitError> {
        let (s, data) = self.view(name, Dtype::F32, shape)?;
        Ok((
            s,
            data.chunks_exact(4)
                .map(|c| f32::from_le_bytes(word(c)))
                .collect(),
        ))
    }

    pub fn i32(&self, name: &str, shape: &[Dim]) -> Result<(Vec<usize>, Vec<i32>), KitError> {
        let (s, data) = self.view(name, Dtype::I32, shape)?;
        Ok((
            s,
            data.chunks_exact(4)
                .map(|c| i32::from_le_bytes(word(c)))
                .collect(),
        ))
    }

    pub fn i16(&self, name: &str, shape: &[Dim]) -> Result<(Vec<usize>, Vec<i16>), KitError> {
        let (s, data) = self.view(name, Dtype::I16, shape)?;
        Ok((
            s,
            data.chunks_exact(2)
                .map(|c| i16::from_le_bytes([c[0], c[1]]))
                .collect(),
        ))
    }
}

fn word(c: &[u8]) -> [u8; 4] {
    [c[0], c[1], c[2], c[3]]
}

fn describe(dtype: Dtype, shape: &[Dim]) -> String {
    let dims: Vec<String> = shape
        .iter()
        .map(|d| d.map_or_else(|| "_".to_string(), |v| v.to_string()))
        .collect();
    format!("{dtype:?} [{}]", dims.join(", "))
}

/// Compares the file length with what the header declares (8-byte length, JSON header, data).
fn check_length(bytes: &[u8]) -> Result<(), KitError> {
    let len = bytes.len();
    if len < 8 {
        return Err(KitError::Truncated(format!(
            "{len} bytes, less than the 8-byte header length"
        )));
    }
    let mut n = [0u8; 8];
    n.copy_from_slice(&bytes[..8]);
    let header_len = u64::from_le_bytes(n);
    let header_end = 8u64.saturating_add(header_len);
    if header_end > len as u64 {
        return Err(KitError::Truncated(format!(
            "{len} bytes, but the header alone declares {header_end}"
        )));
    }
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..header_end as usize])
        .map_err(|e| KitError::Format(format!("header is not JSON: {e}")))?;
    let data_end = header
        .as_object()
        .into_iter()
        .flat_map(|o| o.values())
        .filter_map(|t| t.get("data_offsets")?.get(1)?.as_u64())
        .max()
        .unwrap_or(0);
    let expected = header_end.saturating_add(data_end);
    if (len as u64) < expected {
        return Err(KitError::Truncated(format!(
            "{len} bytes, but the header declares {expected} (tensor data cut short)"
        )));
    }
    Ok(())
}

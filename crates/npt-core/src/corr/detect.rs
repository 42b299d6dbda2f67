//! Which kind of network a weights file holds, read from its metadata or tensor names.

use super::config::CorrArchitecture;
use super::kind::NetworkKind;
use crate::tensors::TensorFile;
use crate::weights::{WeightsError, CONFIG_KEY};

/// The kind of network in `file`: from the metadata config when present (an `architecture` key
/// means a correspondence network, and one this build does not know is a metadata error), else
/// from the tensor names (`encoder.conv1.weight` for NPT, `conv1.weight` for corr). A file that
/// shows neither is taken as NPT, whose loader then names the missing tensor.
pub fn network_kind(file: &TensorFile) -> Result<NetworkKind, WeightsError> {
    if let Some(text) = file.metadata.get(CONFIG_KEY) {
        let json: Option<serde_json::Value> = serde_json::from_str(text).ok();
        return match json.as_ref().and_then(|j| j.get("architecture")) {
            None => Ok(NetworkKind::Npt),
            Some(a) if a.as_str().and_then(CorrArchitecture::from_name).is_some() => {
                Ok(NetworkKind::Corr)
            }
            Some(a) => Err(WeightsError::Metadata(format!(
                "`{CONFIG_KEY}` names the architecture {a}, which this build does not know \
                 (it reads {} and NPT configs)",
                CorrArchitecture::names()
            ))),
        };
    }
    let has = |n: &str| file.tensors.contains_key(n) || file.non_float.contains_key(n);
    Ok(if !has("encoder.conv1.weight") && has("conv1.weight") {
        NetworkKind::Corr
    } else {
        NetworkKind::Npt
    })
}

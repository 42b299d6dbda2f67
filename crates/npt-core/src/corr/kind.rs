//! Which kind of network a weights file holds: the pose-transfer network (NPT, [`crate::Weights`]) or
//! the correspondence network ([`super::CorrWeights`]). Each loader refuses the other's files with
//! [`crate::WeightsError::WrongNetwork`], so a file given in the wrong place is named for what it is.

use super::config::CorrArchitecture;
use crate::tensors::TensorFile;
use crate::weights::{WeightsError, CONFIG_KEY};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NetworkKind {
    /// Neural Pose Transfer: its config has a `variant` and no `architecture`.
    Npt,
    /// The correspondence network: its config's `architecture` is `corr-v1` or `corr-v2`.
    Corr,
}

impl std::fmt::Display for NetworkKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            NetworkKind::Npt => "a pose-transfer (NPT) network",
            NetworkKind::Corr => "a correspondence network (corr-v1/corr-v2)",
        })
    }
}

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

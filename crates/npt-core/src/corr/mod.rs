//! The correspondence network (architecture `corr-v1`, `training/npt_train/corr_model.py`): every
//! vertex of a human mesh to a canonical body coordinate, by per-vertex 1x1 convolutions,
//! InstanceNorm (no affine), ReLU, max-pool over vertices and concatenation with the pooled vector:
//!
//! ```text
//! f1 = relu(IN(conv1 x)); f2 = relu(IN(conv2 f1)); f3 = relu(IN(conv3 f2)); g1 = max_v f3
//! f4 = relu(IN(conv4 [f2, g1])); f5 = relu(IN(conv5 f4)); g2 = max_v f5
//! f6 = relu(IN(conv6 [f4, g2])); f7 = relu(IN(conv7 f6)); out = conv8 f7
//! ```
//!
//! - [`config`]: the seven widths and the metadata JSON;
//! - [`network`] / [`weights`]: the typed parameters and their file (a weights file of the other
//!   network is refused, see [`kind`]);
//! - [`reference`]: the f64 forward pass, the oracle of the fast engines;
//! - [`backend`]: the interface every engine implements.
//!
//! What the fast engines use: InstanceNorm removes any per-channel constant, and `g1`, `g2` are the
//! same at every vertex, so `W[:, global] g + b` in `conv4` and `conv6` cancels exactly; `conv3`
//! and `conv5`, which only feed the pooled vectors, cancel with them (see
//! [`CorrConfig::live_macs_per_vertex`]). The reference still computes them.

pub mod backend;
pub mod config;
#[cfg(any(test, feature = "testing"))]
pub mod golden;
pub mod kind;
pub mod network;
pub mod reference;
pub mod weights;

pub use backend::{check_meshes, CorrBackend};
pub use config::{CorrConfig, ARCHITECTURE};
pub use kind::{network_kind, NetworkKind};
pub use network::CorrNetwork;
pub use reference::{canonical_one, CorrReference};
pub use weights::{corr_to_safetensors, CorrWeights};

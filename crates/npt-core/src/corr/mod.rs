//! The correspondence network (`training/npt_train/corr_model.py`): every vertex of a human mesh to
//! a canonical body coordinate, by per-vertex 1x1 convolutions, InstanceNorm (no affine), ReLU and
//! max-pool over vertices, in one of two architectures ([`CorrArchitecture`]):
//!
//! ```text
//! f1 = relu(IN(conv1 x)); f2 = relu(IN(conv2 f1)); f3 = relu(IN(conv3 f2)); g1 = max_v f3
//! corr-v1: f4 = relu(IN(conv4 [f2, g1]));         corr-v2: f4 = relu(IN(conv4 f2) + global4 g1)
//! f5 = relu(IN(conv5 f4)); g2 = max_v f5
//! corr-v1: f6 = relu(IN(conv6 [f4, g2]));         corr-v2: f6 = relu(IN(conv6 f4) + global6 g2)
//! f7 = relu(IN(conv7 f6)); out = conv8 f7
//! ```
//!
//! - [`config`]: the architecture, the seven widths and the metadata JSON;
//! - [`network`] / [`weights`]: the typed parameters and their file (a weights file of the other
//!   network is refused, see [`kind`]);
//! - [`reference`]: the f64 forward pass, the oracle of the fast engines;
//! - [`backend`]: the interface every engine implements.
//!
//! What the fast engines use: InstanceNorm removes any per-channel constant, so the biases of
//! `conv1..conv7` cancel. In corr-v1, `g1`, `g2` are the same at every vertex, so `W[:, global] g + b`
//! in `conv4` and `conv6` cancels exactly too, and `conv3` and `conv5`, which only feed the pooled
//! vectors, cancel with them (see [`CorrConfig::live_macs_per_vertex`]). In corr-v2 they are live,
//! and the bias `global4 g1` after the norm (likewise `global6 g2`) does not cancel. The reference
//! computes everything as written.

pub mod backend;
pub mod config;
pub mod detect;
#[cfg(any(test, feature = "testing"))]
pub mod golden;
pub mod kind;
pub mod network;
pub mod reference;
pub mod weights;

pub use backend::{check_meshes, CorrBackend};
pub use config::{CorrArchitecture, CorrConfig, DEFAULT_WIDTHS};
pub use detect::network_kind;
pub use kind::NetworkKind;
pub use network::CorrNetwork;
pub use reference::{canonical_one, CorrReference};
pub use weights::{corr_to_safetensors, CorrWeights};

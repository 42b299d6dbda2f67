//! npt-core: the networks of Neural Pose Transfer and what they need, on no GPU (meshes and their
//! files are `npt-mesh`; geometry that is neither file nor network is `npt-geom`).
//!
//! - [`config`]: the two reference variants and their widths;
//! - [`tensors`]: the safetensors format (weights and the body kit);
//! - [`weights`] / [`network`]: a loaded model with PyTorch names, typed parameters;
//! - [`reference`]: the plain CPU forward pass, the oracle for the fast backends;
//! - [`backend`], [`transfer`]: the interface every backend implements, and its use on meshes
//!   (placement into the network's frame);
//! - [`facing`]: the facing search by the network's plausibility;
//! - [`correspondence`]: vertex-order and learned correspondences between two meshes;
//! - [`resample`]: the network's pairing of pose features when vertex counts differ.
//! - [`corr`]: the correspondence network (corr-v1, corr-v2): config, weights, f64 reference, engine trait.

pub mod backend;
pub mod config;
pub mod corr;
pub mod correspondence;
pub mod facing;
#[cfg(any(test, feature = "testing"))]
pub mod golden;
pub mod network;
pub mod reference;
pub mod resample;
pub mod tensors;
#[cfg(any(test, feature = "testing"))]
pub mod testing;
pub mod transfer;
pub mod weights;

pub use backend::{Backend, BackendError};
pub use config::{ModelConfig, Variant};
pub use corr::{CorrBackend, CorrConfig, CorrNetwork, CorrWeights};
pub use network::Network;
pub use weights::{Weights, WeightsError};

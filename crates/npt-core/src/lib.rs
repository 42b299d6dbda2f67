//! npt-core: everything about Neural Pose Transfer that needs no GPU.
//!
//! - [`config`]: the two reference variants and their widths;
//! - [`tensors`]: the safetensors format (weights and the body kit);
//! - [`weights`] / [`network`]: a loaded model with PyTorch names, typed parameters;
//! - [`mesh`]: the mesh type, OBJ and glTF I/O;
//! - [`normalize`], [`metrics`]: the reference's centring and PMD;
//! - [`reference`]: the plain CPU forward pass, the oracle for the fast backends;
//! - [`backend`], [`transfer`]: the interface every backend implements, and its use on meshes.
//! - [`corr`]: the correspondence network (corr-v1, corr-v2): config, weights, f64 reference, engine trait.

pub mod backend;
pub mod config;
pub mod corr;
pub mod correspondence;
pub mod facing;
#[cfg(any(test, feature = "testing"))]
pub mod golden;
pub mod mesh;
pub mod metrics;
pub mod network;
pub mod normalize;
pub mod perturb;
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
pub use mesh::{Mesh, MeshError};
pub use network::Network;
pub use weights::{Weights, WeightsError};

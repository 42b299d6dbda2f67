//! What the npt front ends (CLI, viewer) share: which backend runs the network, and which weights
//! file is loaded when the user names none. One copy, so the apps cannot drift apart.

mod backend;
mod weights;

pub use backend::{open_backend, BackendKind, RuntimeError};
pub use weights::{load_weights, resolve_weights, LoadedWeights, DEFAULT_WEIGHTS};

//! What the npt front ends (CLI, viewer) share: which backend runs the network, and which weights
//! file is loaded when the user names none. One copy, so the apps cannot drift apart.

mod backend;
mod fallback;
mod weights;

pub use backend::{adapters, open_backend, Adapter, BackendKind, RuntimeError};
pub use fallback::{FallbackToCpu, Notice};
pub use weights::{
    distortion_warning, load_weights, resolve_weights, LoadedWeights, DEFAULT_WEIGHTS,
    DISTORTION_WARNING,
};

//! What the npt front ends (CLI, viewer) share: which backend runs the network, which weights
//! file is loaded when the user names none, the same choice for the correspondence network
//! ([`open_corr_backend`]), and the transfer pipeline itself ([`pipeline`]: routes, facings,
//! refinement). One copy, so the apps cannot drift apart.

mod backend;
mod corr;
mod fallback;
pub mod pipeline;
mod weights;

pub use backend::{adapters, open_backend, Adapter, BackendKind, RuntimeError};
pub use corr::{load_corr_weights, open_corr_backend};
pub use fallback::{FallbackToCpu, Notice};
pub use pipeline::{Engines, Pipeline, PipelineError, Route, Settings, StageTimes, Transferred};
pub use weights::{
    distortion_warning, load_weights, resolve_corr_weights, resolve_weights, LoadedWeights,
    DEFAULT_CORR_WEIGHTS, DEFAULT_WEIGHTS, DISTORTION_WARNING,
};

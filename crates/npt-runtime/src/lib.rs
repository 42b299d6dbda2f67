//! What the npt front ends (CLI, viewer) share: which backend runs the network, which weights
//! are loaded when the user names none (copies built into the binary: [`EMBEDDED_WEIGHTS`],
//! [`EMBEDDED_CORR_WEIGHTS`]), the same choice for the correspondence network
//! ([`open_corr_backend`]), the body model the fit route uses ([`EMBEDDED_BODY_MODEL`] unless
//! one is named: [`BodyModelSource`]), where the body kit is looked for ([`locate_kit`]), and the transfer
//! pipeline itself ([`pipeline`]: routes, facings, refinement). One copy, so the apps cannot
//! drift apart.

mod backend;
mod body_model;
mod corr;
mod error;
pub mod facing;
mod fallback;
pub mod fit_route;
mod kit;
pub mod pipeline;
pub mod rigged;
mod weights;

pub use backend::{adapters, open_backend, Adapter, BackendKind};
pub use body_model::{load_body_model, resolve_body_model, BodyModelError, BodyModelSource};
pub use corr::{load_corr_weights, open_corr_backend};
pub use error::RuntimeError;
pub use fallback::{FallbackToCpu, Notice};
pub use kit::{locate_kit, KitNotFound, KitPlace, KIT_FILE_NAME, KIT_IN_CHECKOUT};
pub use pipeline::{
    Engines, FitFigures, Pipeline, PipelineError, Route, Settings, StageTimes, Transferred,
};
pub use weights::{
    describe_weights, distortion_warning, embedded, load_weights, resolve_corr_weights,
    resolve_weights, Embedded, LoadedWeights, DEFAULT_BODY_MODEL, DEFAULT_CORR_WEIGHTS,
    DEFAULT_WEIGHTS, DISTORTION_WARNING, EMBEDDED_BODY_MODEL, EMBEDDED_CORR_WEIGHTS,
    EMBEDDED_PREFIX, EMBEDDED_WEIGHTS,
};

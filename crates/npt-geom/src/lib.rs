//! npt-geom: geometry on meshes that is neither a file format nor a network.
//!
//! - [`metrics`]: PMD, per-vertex error, edge-length distortion, surface fits (what `npt eval`,
//!   the pipeline's plausibility figures and the tests measure);
//! - [`perturb`]: the evaluation protocol's vertex shuffles and the paper's pose noise;
//! - [`facing`]: which way a body faces ([`facing::Facing`]) and what its geometry says about it.

pub mod facing;
pub mod metrics;
pub mod perturb;

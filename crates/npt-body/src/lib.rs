//! npt-body: the open Anny body kit (`assets/kit/anny_kit.safetensors`, made by
//! `python -m npt_train.kit.export`): identities, pose sets and the benchmark manifest, posed with Anny's
//! forward kinematics and linear blend skinning; a body model made from the kit's training identities
//! (`model`) and a fitter that finds a mesh's shape and pose in it and re-skins one body into another's
//! pose (`fit`; measured in `docs/FIT.md`); the model as a file of its own (`model::file`), and the
//! re-skinned identity as a skeleton for rigged output (`rig`).
//!
//! ```no_run
//! use npt_body::{Kit, PoseRef, PoseSet};
//! let kit = Kit::load(std::path::Path::new("assets/kit/anny_kit.safetensors"))?;
//! let test = kit.identity_set("test").unwrap_or_default();
//! let mesh = kit.posed(test[0], PoseRef::new(PoseSet::Unseen, 3))?;
//! for pair in kit.benchmark() {
//!     let (identity, pose) = pair.ground_truth();
//!     let _gt = kit.posed(identity, pose)?;
//! }
//! # Ok::<(), npt_body::KitError>(())
//! ```

mod benchmark;
mod error;
pub mod fit;
mod gltf_export;
mod kit;
mod manifest;
pub mod model;
mod rig;
mod scoring;
mod skinning;
pub mod stylize;

pub use benchmark::{BenchmarkPair, BenchmarkSet, PoseKind, PoseRef, PoseSet};
pub use error::KitError;
pub use fit::{
    fit_body, fit_body_rematched, fit_body_surface, reskin, BodyFit, FitError, FitOptions,
    SurfaceFit, SurfaceOptions, SurfaceStart,
};
pub use gltf_export::Keyframe;
pub use kit::{CheckMesh, Kit, FORMAT, FORMAT_VERSION, IDENTITY_SETS};
pub use model::file::{ModelFileError, ModelFileInfo, Provenance};
pub use model::{BodyModel, ModelError};
pub use rig::{BodyRig, Frame};
pub use scoring::{PairMeshes, Score, SetScores, SizeMismatch};
pub use skinning::rotvec_to_matrix;
pub use stylize::Proportions;

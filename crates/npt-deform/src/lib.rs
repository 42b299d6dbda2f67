//! npt-deform: deformation solvers on the identity's surface, sharing one prefactored sparse
//! Cholesky.
//!
//! - [`refine`]: the network's result refined onto the identity's surface (as-rigid-as-possible
//!   with a data term, Sorkine & Alexa 2007), what `npt transfer` writes by default;
//! - [`rotation`]: rotation transfer, the identity turned as a corresponding pose mesh turns
//!   (per-vertex rotations from the correspondence, one ARAP-style solve);
//! - [`learned`]: rotation transfer through the correspondence network's canonical coordinates,
//!   for meshes that share no topology;
//! - [`dt`]: Deformation Transfer (Sumner & Popović 2004), the benchmark's baseline;
//! - [`factor`]: the sparse symmetric positive definite system all three solve ([`SpdSystem`]).
//!
//! Each solver's matrix depends only on the identity (its rest shape, its triangles, the data
//! weights), so it is factored once when the solver is built and every frame is a few
//! triangular solves; solvers are `Sync` and run many frames in parallel (`*_many`).

pub mod dt;
pub mod error;
pub mod factor;
pub mod learned;
pub mod polar;
pub mod refine;
pub mod rotation;
mod surface;

pub use dt::DeformationTransfer;
pub use error::{DeformError, DtError, FactorError, Input, MeshRole};
pub use factor::SpdSystem;
pub use learned::{LearnedError, LearnedTransfer, PoseMatch};
pub use refine::Refiner;
pub use rotation::{RotationOptions, RotationTransfer};

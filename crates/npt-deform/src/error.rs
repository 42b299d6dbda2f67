//! Typed errors: [`DeformError`] for the refinement and the rotation transfer, [`DtError`] for the
//! deformation transfer (which names the mesh of a problem by its role), [`FactorError`] for the
//! shared sparse system both wrap.

use std::fmt;

/// Which of the three input meshes a problem was found in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MeshRole {
    /// S0: the source in its reference pose.
    SourceReference,
    /// S1: the source deformed.
    SourceDeformed,
    /// T0: the target in its reference pose.
    TargetReference,
}

impl fmt::Display for MeshRole {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::SourceReference => "source reference mesh",
            Self::SourceDeformed => "source deformed mesh",
            Self::TargetReference => "target reference mesh",
        })
    }
}

#[derive(Debug, thiserror::Error)]
pub enum DtError {
    #[error("the topology has no triangles")]
    NoTriangles,

    #[error("the target reference mesh has no vertices")]
    NoVertices,

    #[error(
        "triangle {triangle} uses vertex {index}, but the meshes have {vertex_count} vertices"
    )]
    IndexOutOfRange {
        triangle: usize,
        index: u32,
        vertex_count: usize,
    },

    #[error("the {mesh} has {got} vertices, the target reference mesh {expected}")]
    VertexCount {
        mesh: MeshRole,
        expected: usize,
        got: usize,
    },

    #[error("vertex {vertex} of the {mesh} is not finite")]
    NonFinite { mesh: MeshRole, vertex: usize },

    #[error(
        "triangle {triangle} is degenerate in the {mesh} \
         (quality {quality:.3e}, tolerance {tolerance:.3e})"
    )]
    Degenerate {
        mesh: MeshRole,
        triangle: usize,
        quality: f64,
        tolerance: f64,
    },

    #[error("every triangle was skipped as degenerate")]
    AllDegenerate,

    #[error("degenerate tolerance must be in (0, 1), got {0}")]
    InvalidTolerance(f64),

    #[error("the normal equations: {0}")]
    Factor(#[from] FactorError),
}

/// A failure of the shared sparse system ([`crate::factor::SpdSystem`]).
#[derive(Debug, thiserror::Error)]
pub enum FactorError {
    #[error("assembling the sparse matrix failed: {0}")]
    Assembly(#[from] faer::sparse::CreationError),

    #[error("sparse Cholesky factorization failed: {0}")]
    Factorization(#[from] faer::sparse::linalg::LltError),

    #[error("{what} has {got} rows, the system {expected}")]
    Size {
        what: &'static str,
        expected: usize,
        got: usize,
    },
}

/// Which input of a refinement or rotation transfer a problem was found in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Input {
    /// The identity mesh (the surface the solvers keep).
    Identity,
    /// The network's result handed to [`crate::refine::Refiner::refine`].
    Result,
    /// The per-vertex targets of [`crate::rotation::RotationTransfer`].
    Targets,
    /// The fallback targets of [`crate::rotation::RotationTransfer::transfer_with_fallback`].
    Fallback,
    /// The per-vertex confidences of a rotation transfer.
    Confidence,
}

impl fmt::Display for Input {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Identity => "identity",
            Self::Result => "result",
            Self::Targets => "target list",
            Self::Fallback => "fallback target list",
            Self::Confidence => "confidence list",
        })
    }
}

/// Errors of the refinement and the rotation transfer. Bad user data is always one of these,
/// never a panic.
#[derive(Debug, thiserror::Error)]
pub enum DeformError {
    #[error("the identity mesh has no triangles to work on")]
    NoTriangles,

    #[error("the {input} has {got} vertices but the identity {expected}")]
    VertexCount {
        input: Input,
        got: usize,
        expected: usize,
    },

    #[error("vertex {vertex} of the {input} is not finite")]
    NonFinite { input: Input, vertex: usize },

    #[error("confidence {value} of vertex {vertex} is not in [0, 1]")]
    Confidence { vertex: usize, value: f32 },

    #[error("the solver needs a positive smoothing length, got {0}")]
    Smoothing(f64),

    #[error("rotation neighbourhoods of 1 to {max} rings are supported, got {got}")]
    Rings { got: usize, max: usize },

    #[error("the confidence threshold must be in [0, 1], got {0}")]
    ConfidenceThreshold(f32),

    #[error(transparent)]
    Factor(#[from] FactorError),
}

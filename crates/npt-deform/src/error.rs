//! Typed errors of the deformation transfer.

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

    #[error("assembling the sparse normal matrix failed: {0}")]
    Assembly(#[from] faer::sparse::CreationError),

    #[error("sparse Cholesky factorization failed: {0}")]
    Factorization(#[from] faer::sparse::linalg::LltError),
}

//! Typed errors of the engine. Each names its culprit (which face, which vertex, which limit) so
//! that the service can turn it into a precise problem report.

use thiserror::Error;

/// Why a mesh was rejected before any geometry was computed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MeshError {
    /// The mesh has no vertices or no faces.
    #[error("the mesh is empty: it has {vertices} vertices and {faces} faces")]
    Empty { vertices: usize, faces: usize },
    /// A face refers to a vertex that does not exist.
    #[error(
        "face {face} refers to vertex {index}, but the mesh has only {vertex_count} vertices (valid indices are 0..{vertex_count})"
    )]
    IndexOutOfRange {
        face: usize,
        index: u64,
        vertex_count: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("vertex {vertex} has a non-finite coordinate {value} on axis {axis}")]
    NonFiniteCoordinate {
        vertex: usize,
        axis: usize,
        value: f64,
    },
    /// A face uses the same vertex twice.
    #[error("face {face} uses vertex {vertex} more than once")]
    RepeatedVertex { face: usize, vertex: u32 },
    /// The mesh is larger than the engine's index type or a configured limit allows.
    #[error("the mesh has {count} {what}, more than the limit of {limit}")]
    TooLarge {
        what: &'static str,
        count: usize,
        limit: usize,
    },
    /// Vertex rows of differing or unsupported dimension.
    #[error("{0}")]
    Dimension(String),
}

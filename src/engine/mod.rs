//! The geometry engine: pure computation on plain arrays. It knows nothing of HTTP, async
//! runtimes, serialisation, files or sockets; the CLI and the service call it.
//!
//! - [`mesh`]: validated triangle meshes, their topology, welding;
//! - [`geometry`]: canonical per-triangle quantities (cotangents, angles, area shares);
//! - [`operators`]: the paper's per-vertex operators and the sparse `L` and `M`;
//! - [`estimators`]: neighbourhood curvature estimators beside the paper's operator
//!   (Rusinkiewicz, jets, corrected curvature measures);
//! - [`analysis`]: the whole curvature pipeline for one mesh;
//! - [`nd`]: section 7, complexes in R^n (2- and 3-manifolds), grids and field flows;
//! - [`shapes`]: analytic test surfaces.
//!
//! Bytes in and out (every file format) are [`crate::formats`]'s.

pub mod analysis;
pub mod error;
pub mod estimators;
pub mod geometry;
pub mod linalg;
pub mod memory;
pub mod mesh;
pub mod nd;
pub mod operators;
pub mod options;
pub mod parallel;
pub mod shapes;
mod simd;
pub mod smoothing;
pub mod status;
pub mod vector;

pub use analysis::{AnalysisParams, CurvatureAnalysis, analyze_curvature};
pub use error::MeshError;
pub use mesh::{SurfaceMesh, TriMesh};
pub use status::VertexStatus;

#[cfg(test)]
mod tests;

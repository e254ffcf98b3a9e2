//! Section 7 of Meyer et al. 2002: the operators on complexes in R^n and the flows that
//! denoise fields with them. Pure computation on flat arrays; no I/O, HTTP or serialisation.
//!
//! - [`complex`]: [`Complex<K>`] (`TriangleComplex`, `TetComplex`), validated points in R^n
//!   with a run-time `n` and triangle or tetrahedron cells; [`Cells`] and [`AnyComplex`] for
//!   readers that find either;
//! - [`topology`]: connectivity (the mesh [`Topology`](crate::engine::mesh::Topology) for
//!   triangles, [`TetTopology`] for tetrahedra) behind [`VertexAdjacency`];
//! - [`cell`]: what each cell contributes to `L` and `M`, from dot products (appendices B, C);
//! - [`operator`]: the sparse stiffness `L` (PSD convention) and lumped mass `M`;
//! - [`surface`]: per-vertex `A_mixed`, mean curvature normal `K` in R^n, `|K|`, angle defect
//!   and Gaussian curvature of 2-manifolds (section 7.1);
//! - [`volume`]: barycentric volumes and the Beltrami operator of 3-manifolds (section 7.2);
//! - [`summary`]: a complex's totals (measure, Euler characteristic, Gauss-Bonnet);
//! - [`grid`]: images `H x W x C` and volumes `D x H x W x C` as complexes in R^(2+C), R^(3+C);
//! - [`flow`]: isotropic and edge-stopping Beltrami flows, implicit (section 7.3);
//! - [`edge_stopping`]: the anisotropic flow's per-cell conductance.
//!
//! Why a run-time dimension instead of [`SurfaceMesh<N>`](crate::engine::mesh::SurfaceMesh):
//! see ARCHITECTURE.md ("nD complexes").

pub mod cell;
pub mod complex;
pub mod edge_stopping;
pub mod error;
pub mod flow;
pub mod grid;
pub mod operator;
pub mod summary;
pub mod surface;
pub mod topology;
pub mod volume;

pub use cell::{CellTerms, Simplicial};
pub use complex::{AnyComplex, Cells, Complex, ComplexLimits, TetComplex, TriangleComplex};
pub use edge_stopping::{EdgeIndicator, EdgeStopping, EdgeThreshold, StoppingFunction};
pub use error::{ComplexError, FieldError, InvalidParameter};
pub use flow::{
    FlowControl, FlowMethod, FlowOutcome, FlowParams, FlowReport, LinearSolver, NoControl,
    OperatorUpdate, SolverUsed, field_flow,
};
pub use grid::{
    GridComplex, GridConnectivity, GridParams, ImageComplex, ValueScale, VolumeComplex,
};
pub use operator::{stiffness_and_masses, stiffness_pattern};
pub use summary::{ComplexSummary, surface_summary, volume_summary};
pub use surface::{SurfaceCurvatures, surface_curvatures};
pub use topology::{TetTopology, TetTopologyCounts, VertexAdjacency};
pub use volume::{VolumeCurvatures, volume_curvatures};

#[cfg(test)]
mod tests;

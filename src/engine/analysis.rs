//! The whole curvature analysis of one triangle mesh: weld, build topology, run the per-vertex
//! pass, total up. This is what the CLI and the service call.

use crate::engine::error::MeshError;
use crate::engine::mesh::weld::weld;
use crate::engine::mesh::{Topology, TriMesh, WeldMode, Welded};
use crate::engine::operators::curvature::{CurvatureParams, VertexCurvatures, vertex_curvatures};
use crate::engine::operators::summary::{MeshSummary, mesh_summary};

/// Options of [`analyze_curvature`].
#[derive(Debug, Clone, Copy, Default)]
pub struct AnalysisParams {
    pub weld: WeldMode,
    pub curvature: CurvatureParams,
}

/// Everything computed for one mesh. Per-vertex arrays are indexed by *welded* vertex; use
/// [`CurvatureAnalysis::welded_vertex`] to read them in the input's vertex order.
#[derive(Debug, Clone)]
pub struct CurvatureAnalysis {
    pub welded: Welded<3>,
    pub topology: Topology,
    pub vertices: VertexCurvatures,
    pub summary: MeshSummary,
}

impl CurvatureAnalysis {
    /// Number of vertices of the input mesh.
    pub fn input_vertex_count(&self) -> usize {
        self.welded.input_vertex_count()
    }

    /// The welded vertex holding the values of input vertex `v`.
    #[inline]
    pub fn welded_vertex(&self, v: usize) -> usize {
        self.welded.welded_vertex(v)
    }
}

/// Welds `mesh` by `params.weld` and computes every per-vertex quantity and the summary.
pub fn analyze_curvature(
    mesh: TriMesh,
    params: &AnalysisParams,
) -> Result<CurvatureAnalysis, MeshError> {
    let welded = weld(mesh, params.weld)?;
    let topology = Topology::new(&welded.mesh);
    let vertices = vertex_curvatures(&welded.mesh, &topology, &params.curvature);
    let summary = mesh_summary(
        &welded.mesh,
        &topology,
        &vertices,
        params.curvature.ring.degenerate_tolerance,
    );
    Ok(CurvatureAnalysis {
        welded,
        topology,
        vertices,
        summary,
    })
}

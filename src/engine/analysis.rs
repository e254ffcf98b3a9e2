//! The whole curvature analysis of one triangle mesh: weld, build topology, run the per-vertex
//! pass, total up. This is what the CLI and the service call.

use crate::engine::error::MeshError;
use crate::engine::estimators::{EstimatorParams, EstimatorSummary, apply_estimator};
use crate::engine::mesh::scale::PowerOfTwo;
use crate::engine::mesh::weld::weld;
use crate::engine::mesh::{Topology, TriMesh, WeldMode, Welded};
use crate::engine::operators::curvature::{CurvatureParams, VertexCurvatures, vertex_curvatures};
use crate::engine::operators::summary::{MeshSummary, mesh_summary};

/// Options of [`analyze_curvature`].
#[derive(Debug, Clone, Copy, Default)]
pub struct AnalysisParams {
    pub weld: WeldMode,
    pub curvature: CurvatureParams,
    /// The estimator of `H`, `K`, `k1`, `k2` and the directions (default: the paper's).
    pub estimator: EstimatorParams,
}

/// Everything computed for one mesh. Per-vertex arrays are indexed by *welded* vertex; use
/// [`CurvatureAnalysis::welded_vertex`] to read them in the input's vertex order.
#[derive(Debug, Clone)]
pub struct CurvatureAnalysis {
    pub welded: Welded<3>,
    pub topology: Topology,
    pub vertices: VertexCurvatures,
    pub summary: MeshSummary,
    /// What the neighbourhood estimator did; `None` for the paper's operator.
    pub estimator: Option<EstimatorSummary>,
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
    let compute = |mesh: &TriMesh| {
        let mut vertices = vertex_curvatures(mesh, &topology, &params.curvature);
        let summary = mesh_summary(
            mesh,
            &topology,
            &vertices,
            params.curvature.ring.degenerate_tolerance,
        );
        // After the summary: its totals are the paper's angle defects and areas.
        let estimator = apply_estimator(mesh, &topology, &mut vertices, &params.estimator);
        (vertices, summary, estimator)
    };
    // A mesh of extreme extent is computed at a normal size and its results scaled back.
    let (vertices, summary, estimator) = match PowerOfTwo::normalizing(welded.mesh.positions()) {
        None => compute(&welded.mesh),
        Some(scale) => {
            let (mut vertices, mut summary, mut estimator) = compute(&scale.scaled(&welded.mesh));
            unscale(&mut vertices, &mut summary, scale);
            if let Some(e) = &mut estimator {
                e.mean_edge_length = scale.inverse().apply_power(e.mean_edge_length, 1);
            }
            (vertices, summary, estimator)
        }
    };
    Ok(CurvatureAnalysis {
        welded,
        topology,
        vertices,
        summary,
        estimator,
    })
}

/// Results computed on a mesh scaled by `scale`, brought back to the mesh's own units: a
/// quantity of dimension length^k is multiplied by `scale^-k`. Angles, unit vectors and the
/// integrated Gaussian curvature are dimensionless.
fn unscale(vertices: &mut VertexCurvatures, summary: &mut MeshSummary, scale: PowerOfTwo) {
    let back = scale.inverse();
    let per_length = |x: &mut f64| *x = back.apply_power(*x, -1);
    for a in &mut vertices.areas {
        *a = back.apply_power(*a, 2);
    }
    for k in vertices.mean_curvature_normals.iter_mut().flatten() {
        per_length(k);
    }
    for x in vertices
        .mean_curvatures
        .iter_mut()
        .chain(&mut vertices.k1)
        .chain(&mut vertices.k2)
    {
        per_length(x);
    }
    for g in &mut vertices.gaussian_curvatures {
        *g = back.apply_power(*g, -2);
    }
    summary.total_area = back.apply_power(summary.total_area, 2);
    summary.mean_edge_length = back.apply_power(summary.mean_edge_length, 1);
}

//! Per-mesh totals: area, topology, total curvature and the Gauss-Bonnet check.

use std::f64::consts::TAU;

use rayon::prelude::*;

use crate::engine::geometry::TriangleGeometry;
use crate::engine::mesh::{Topology, TopologyCounts, TriMesh, VertexKind};
use crate::engine::operators::curvature::VertexCurvatures;

/// Totals over the analysed (welded) mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshSummary {
    pub topology: TopologyCounts,
    /// `V - E + F` over the used vertices.
    pub euler_characteristic: i64,
    /// Sum of face areas, mesh units squared.
    pub total_area: f64,
    /// Faces left out of the operators by the degeneracy test.
    pub degenerate_faces: usize,
    /// Sum of the interior vertices' angle defects `2 pi - sum theta` (radians): the total
    /// Gaussian curvature.
    pub total_gaussian_curvature: f64,
    /// Sum of the boundary vertices' turning angles `pi - sum theta` (radians): the total
    /// geodesic curvature of the boundary.
    pub total_boundary_turning: f64,
    /// `total_gaussian_curvature + total_boundary_turning - 2 pi chi` (radians), which the
    /// discrete Gauss-Bonnet theorem makes 0 up to rounding on a manifold mesh; `None` on a
    /// non-manifold mesh, where the theorem does not apply.
    pub gauss_bonnet_residual: Option<f64>,
    /// Mean length of the face edges, mesh units.
    pub mean_edge_length: f64,
}

/// Faces per parallel task of the totals.
const FACE_CHUNK: usize = 4096;

/// Computes the totals from the mesh, its topology and the per-vertex results.
pub fn mesh_summary(
    mesh: &TriMesh,
    topology: &Topology,
    vertices: &VertexCurvatures,
    degenerate_tolerance: f64,
) -> MeshSummary {
    let positions = mesh.positions();
    // Partial sums over fixed chunks of faces, added in order: the same bits whatever the
    // thread count or scheduling (a plain parallel reduce splits adaptively).
    let partials: Vec<(f64, usize, f64)> = mesh
        .faces()
        .par_chunks(FACE_CHUNK)
        .map(|chunk| {
            let mut sums = (0.0, 0, 0.0);
            for f in chunk {
                let p = f.map(|i| &positions[i as usize]);
                let tri = TriangleGeometry::new(p, degenerate_tolerance);
                let lengths: f64 = tri.edge_len2.iter().map(|l| l.sqrt()).sum();
                sums.0 += tri.area();
                sums.1 += tri.degenerate as usize;
                sums.2 += lengths;
            }
            sums
        })
        .collect();
    let (total_area, degenerate_faces, edge_length_sum) = partials
        .iter()
        .fold((0.0, 0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1, a.2 + b.2));
    let totals = GaussBonnet::new(topology, &vertices.angle_defects);
    MeshSummary {
        topology: totals.counts,
        euler_characteristic: totals.euler_characteristic,
        total_area,
        degenerate_faces,
        total_gaussian_curvature: totals.gaussian,
        total_boundary_turning: totals.turning,
        gauss_bonnet_residual: totals.residual,
        mean_edge_length: edge_length_sum / (3 * mesh.face_count()) as f64,
    }
}

/// The discrete Gauss-Bonnet totals of a triangulated surface (a mesh in R^3 or a triangle
/// complex in R^n) from its per-vertex angle defects.
pub(crate) struct GaussBonnet {
    /// The topology's counts (components included).
    pub counts: TopologyCounts,
    /// `V - E + F` over the used vertices.
    pub euler_characteristic: i64,
    /// Sum of the interior vertices' angle defects (radians).
    pub gaussian: f64,
    /// Sum of the boundary vertices' turning angles (radians).
    pub turning: f64,
    /// `gaussian + turning - 2 pi chi` on a manifold, `None` otherwise.
    pub residual: Option<f64>,
}

impl GaussBonnet {
    /// Sums `angle_defects` by vertex kind, in vertex order.
    pub(crate) fn new(topology: &Topology, angle_defects: &[f64]) -> Self {
        let (mut gaussian, mut turning) = (0.0, 0.0);
        for (v, kind) in topology.vertex_kinds().iter().enumerate() {
            match kind {
                VertexKind::Interior => gaussian += angle_defects[v],
                VertexKind::Boundary => turning += angle_defects[v],
                _ => {}
            }
        }
        let counts = topology.counts();
        let chi = counts.euler_characteristic();
        let manifold = counts.non_manifold_edges == 0 && counts.non_manifold_vertices == 0;
        Self {
            counts,
            euler_characteristic: chi,
            gaussian,
            turning,
            residual: manifold.then_some(gaussian + turning - TAU * chi as f64),
        }
    }
}

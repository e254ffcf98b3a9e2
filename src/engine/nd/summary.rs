//! Totals of a complex in R^n, the nD counterpart of the 3D meshes' summary
//! ([`crate::engine::operators::summary`]): measure, Euler characteristic, total Gaussian
//! curvature and boundary turning with the Gauss-Bonnet residual (triangles), mean edge length.
//!
//! The counts of cells, edges, faces and vertex kinds come from the complex's connectivity
//! ([`crate::engine::mesh::TopologyCounts`] for triangles, [`super::TetTopologyCounts`] for
//! tetrahedra); this module adds what needs the coordinates or the per-vertex results.

use rayon::prelude::*;

use crate::engine::mesh::Topology;
use crate::engine::operators::ring::RingParams;
use crate::engine::operators::summary::GaussBonnet;

use super::cell::Simplicial;
use super::complex::{Complex, TetComplex, TriangleComplex};
use super::surface::SurfaceCurvatures;
use super::topology::TetTopology;

/// Cells per parallel task of the totals (fixed chunks added in order: the same bits whatever
/// the thread count).
const CELL_CHUNK: usize = 4096;

/// Totals of one complex.
#[derive(Debug, Clone, PartialEq)]
pub struct ComplexSummary {
    /// Sum of the non-degenerate cells' areas (triangles, coordinate units squared) or volumes
    /// (tetrahedra, cubed).
    pub total_measure: f64,
    /// Cells left out of the operators by the degeneracy test.
    pub degenerate_cells: usize,
    /// [`Complex::mean_edge_length`], coordinate units.
    pub mean_edge_length: f64,
    /// `V - E + F` (triangles) or `V - E + F - T` (tetrahedra) over the used vertices.
    pub euler_characteristic: i64,
    /// Triangles: the sum of the interior vertices' angle defects `2 pi - sum theta`
    /// (radians); `None` for tetrahedra, which have no angle defect.
    pub total_gaussian_curvature: Option<f64>,
    /// Triangles: the sum of the boundary vertices' turning angles `pi - sum theta` (radians).
    pub total_boundary_turning: Option<f64>,
    /// Triangles: `total_gaussian_curvature + total_boundary_turning - 2 pi chi` (radians), 0
    /// up to rounding on a manifold complex by the discrete Gauss-Bonnet theorem; `None` on a
    /// non-manifold complex and for tetrahedra.
    pub gauss_bonnet_residual: Option<f64>,
}

/// `(total measure, degenerate cells)` of `complex`.
fn measure_and_degenerate<const K: usize>(complex: &Complex<K>, params: &RingParams) -> (f64, usize)
where
    Complex<K>: Simplicial<K>,
{
    let cells = complex.cell_count();
    let partial: Vec<(f64, usize)> = (0..cells.div_ceil(CELL_CHUNK))
        .into_par_iter()
        .map(|chunk| {
            let mut sums = (0.0, 0);
            for c in chunk * CELL_CHUNK..((chunk + 1) * CELL_CHUNK).min(cells) {
                let t = complex.cell_terms(c, params);
                if t.degenerate {
                    sums.1 += 1;
                } else {
                    sums.0 += t.measure;
                }
            }
            sums
        })
        .collect();
    partial.iter().fold((0.0, 0), |a, b| (a.0 + b.0, a.1 + b.1))
}

/// The totals of a triangle complex from its topology and per-vertex results
/// ([`super::surface_curvatures`] with the same `params`).
pub fn surface_summary(
    complex: &TriangleComplex,
    topology: &Topology,
    curvatures: &SurfaceCurvatures,
    params: &RingParams,
) -> ComplexSummary {
    let (total_measure, degenerate_cells) = measure_and_degenerate(complex, params);
    let totals = GaussBonnet::new(topology, &curvatures.angle_defects);
    ComplexSummary {
        total_measure,
        degenerate_cells,
        mean_edge_length: complex.mean_edge_length(),
        euler_characteristic: totals.euler_characteristic,
        total_gaussian_curvature: Some(totals.gaussian),
        total_boundary_turning: Some(totals.turning),
        gauss_bonnet_residual: totals.residual,
    }
}

/// The totals of a tetrahedral complex from its topology.
pub fn volume_summary(
    complex: &TetComplex,
    topology: &TetTopology,
    params: &RingParams,
) -> ComplexSummary {
    let (total_measure, degenerate_cells) = measure_and_degenerate(complex, params);
    let c = &topology.counts;
    ComplexSummary {
        total_measure,
        degenerate_cells,
        mean_edge_length: complex.mean_edge_length(),
        euler_characteristic: c.used_vertices as i64 - c.edges as i64 + c.faces as i64
            - c.cells as i64,
        total_gaussian_curvature: None,
        total_boundary_turning: None,
        gauss_bonnet_residual: None,
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::TAU;

    use super::*;
    use crate::engine::nd::{ComplexLimits, surface_curvatures};
    use crate::engine::shapes;

    /// A sphere in R^4: chi = 2, the angle defects add up to 4 pi, the area is about 4 pi.
    #[test]
    fn sphere_in_r4_satisfies_gauss_bonnet() {
        let (positions, faces) = shapes::octahedron_sphere(3).into_parts();
        let coordinates: Vec<f64> = positions
            .iter()
            .flat_map(|p| [p[0], p[1], p[2], 0.0])
            .collect();
        let c = TriangleComplex::new(4, coordinates, faces, &ComplexLimits::default()).unwrap();
        let topology = c.topology();
        let params = RingParams::default();
        let s = surface_summary(
            &c,
            &topology,
            &surface_curvatures(&c, &topology, &params),
            &params,
        );
        assert_eq!(s.euler_characteristic, 2);
        assert_eq!(s.degenerate_cells, 0);
        assert!((s.total_gaussian_curvature.unwrap() - 2.0 * TAU).abs() < 1e-9);
        assert!(s.gauss_bonnet_residual.unwrap().abs() < 1e-9);
        assert!((s.total_measure - 2.0 * TAU).abs() < 0.05 * 2.0 * TAU);
        let (mesh_positions, mesh_faces) = shapes::octahedron_sphere(3).into_parts();
        let mesh = crate::engine::TriMesh::new(mesh_positions, mesh_faces).unwrap();
        assert!((s.mean_edge_length - mesh.mean_edge_length()).abs() < 1e-12);
    }

    /// Six tetrahedra of a cube (a 3-ball): chi = 1, volume 1.
    #[test]
    fn kuhn_cube_is_a_ball() {
        use crate::engine::nd::{GridParams, VolumeComplex};
        let grid = VolumeComplex::volume(&[0.0; 8], [2, 2, 2], 1, &GridParams::default()).unwrap();
        let c = grid.complex();
        let s = volume_summary(c, &c.topology(), &RingParams::default());
        assert_eq!(s.euler_characteristic, 1);
        assert!((s.total_measure - 1.0).abs() < 1e-12);
        assert_eq!(s.total_gaussian_curvature, None);
    }
}

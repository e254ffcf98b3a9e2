//! The Beltrami operator of a tetrahedralised 3-manifold in R^n (section 7.2 and appendix C of
//! Meyer et al. 2002).
//!
//! The gradient of the 1-ring volume with respect to vertex `i` is `(L x)_i`, with
//! `L_ij = -sum over the tetrahedra on edge ij of (l_kl / 6) cot(theta_kl)` (`kl` the opposite
//! edge, `theta_kl` its dihedral angle), computed from Gram matrices in any dimension
//! ([`super::cell`]). Dividing by the vertex's volume gives the 3-manifold's mean curvature
//! normal `K_i = (L x)_i / V_i`, a vector in R^n pointing where the volume shrinks fastest
//! (zero for a flat piece of 3-space).
//!
//! **Mass**: `V_i` is the barycentric volume, a quarter of each incident tetrahedron. Unlike
//! circumcentric (Voronoi) duals, which turn negative on non-Delaunay tetrahedra and have no
//! "mixed" rule as simple as Fig. 4's, it is always positive and tiles the complex exactly;
//! on the Kuhn grids of [`super::grid`] it is exactly one cube's volume per interior vertex.
//!
//! Undefined values are NaN with a [`VertexStatus`] flag: `boundary` (the 1-ring volume's
//! gradient then also measures the boundary surface), `non_manifold`, `isolated`, and
//! `degenerate` for a vertex touching a tetrahedron of (nearly) zero volume.

use crate::engine::mesh::VertexKind;
use crate::engine::operators::ring::RingParams;
use crate::engine::status::VertexStatus;

use super::cell::tet_terms;
use super::complex::TetComplex;
use super::operator::{add_weighted_difference, divide_rows, per_vertex_rows};
use super::topology::{TetTopology, VertexAdjacency};

/// Per-vertex results for a tetrahedral complex, struct of arrays in vertex order.
#[derive(Debug, Clone, Default)]
pub struct VolumeCurvatures {
    /// The ambient dimension `n`: the row length of `mean_curvature_normals`.
    pub dimension: usize,
    /// Barycentric vertex volumes `V_i`, coordinate units cubed.
    pub volumes: Vec<f64>,
    /// `K_i = (L x)_i / V_i`, `#V x n` row-major, 1 / coordinate units. NaN on boundary,
    /// non-manifold, degenerate and isolated vertices.
    pub mean_curvature_normals: Vec<f64>,
    /// `|K_i|` (NaN where `K_i` is).
    pub mean_curvature_norms: Vec<f64>,
    pub status: Vec<VertexStatus>,
}

#[derive(Debug, Clone, Copy, Default)]
struct Record {
    volume: f64,
    status: VertexStatus,
}

/// Computes the per-vertex volumes and Beltrami operator of `complex` (parallel over vertices);
/// `params.degenerate_tolerance` is used, `params.area` is not (the mass is barycentric).
pub fn volume_curvatures(
    complex: &TetComplex,
    topology: &TetTopology,
    params: &RingParams,
) -> VolumeCurvatures {
    let n = complex.dimension();
    let cells = complex.cells();
    let (records, mut normals) = per_vertex_rows(complex.vertex_count(), n, |v, lx| {
        let mut status = topology.vertex_status()[v];
        if topology.vertex_kind(v) == VertexKind::Isolated {
            return Record {
                volume: 0.0,
                status,
            };
        }
        let x = complex.point(v);
        let (mut volume, mut touches_degenerate) = (0.0, false);
        for &corner in topology.corners(v) {
            let (cell, a) = (&cells[corner as usize / 4], corner as usize % 4);
            let terms = tet_terms(
                cell.map(|i| complex.point(i as usize)),
                params.degenerate_tolerance,
            );
            if terms.degenerate {
                touches_degenerate = true;
                continue;
            }
            volume += terms.masses[a];
            for b in (0..4).filter(|&b| b != a) {
                add_weighted_difference(
                    lx,
                    terms.weights[a][b],
                    x,
                    complex.point(cell[b] as usize),
                );
            }
        }
        if touches_degenerate || !(volume > 0.0) {
            status.insert(VertexStatus::DEGENERATE);
        }
        Record { volume, status }
    });
    let norms = divide_rows(&mut normals, n, |v| {
        let r = &records[v];
        (!r.status.intersects(VertexStatus::LAPLACIAN_UNDEFINED)).then_some(r.volume)
    });
    VolumeCurvatures {
        dimension: n,
        volumes: records.iter().map(|r| r.volume).collect(),
        mean_curvature_normals: normals,
        mean_curvature_norms: norms,
        status: records.iter().map(|r| r.status).collect(),
    }
}

//! Per-vertex operators of a triangulated 2-manifold in R^n (section 7.1 of Meyer et al. 2002).
//!
//! For each vertex `i`, from its 1-ring of triangles and cotangents taken from dot products
//! (appendix B):
//! - `A_i`: the vertex area, `A_mixed` by default (section 3.4, Fig. 4);
//! - `K_i = (L x)_i / A_i = 1 / (2 A_i) sum_j (cot a_ij + cot b_ij) (x_i - x_j)` (eq. 8), the
//!   mean curvature normal, a vector in R^n (the Beltrami operator applied to the embedding),
//!   and its length `|K_i|` (for n = 3, `2 |H|`);
//! - the angle defect `2 pi - sum theta_j` and `K_G = (2 pi - sum theta_j) / A_i` (eq. 9), which
//!   is intrinsic: it does not depend on the embedding.
//!
//! For `n = 3` these are the 3D path's values ([`crate::engine::operators::curvature`]) to
//! rounding: the same canonical triangle metric and cotangents, summed in the same order. There
//! is no normal in R^n, hence no signed `H`, no `k1, k2` and no `folded` status.
//!
//! Undefined values are NaN with a [`VertexStatus`] flag that says why, by the 3D path's
//! policy (ARCHITECTURE.md): `boundary`, `non_manifold` and `isolated` from the topology, and
//! `degenerate` for a vertex touching a zero-area triangle.

use std::f64::consts::{PI, TAU};

use crate::engine::mesh::{Topology, VertexKind};
use crate::engine::operators::ring::{AngleSum, RingParams};
use crate::engine::status::VertexStatus;

use super::cell::triangle_metric;
use super::complex::TriangleComplex;
use super::operator::{add_weighted_difference, divide_rows, per_vertex_rows};

/// Per-vertex results for a triangle complex, struct of arrays in vertex order. NaN marks an
/// undefined value; `status` always explains it.
#[derive(Debug, Clone, Default)]
pub struct SurfaceCurvatures {
    /// The ambient dimension `n`: the row length of `mean_curvature_normals`.
    pub dimension: usize,
    /// `A_i` of the requested kind, coordinate units squared.
    pub areas: Vec<f64>,
    /// `K_i` of eq. (8), `#V x n` row-major, 1 / coordinate units. Undefined (NaN) on
    /// boundary, non-manifold, degenerate and isolated vertices.
    pub mean_curvature_normals: Vec<f64>,
    /// `|K_i|`, 1 / coordinate units (NaN where `K_i` is).
    pub mean_curvature_norms: Vec<f64>,
    /// `K_G` of eq. (9), 1 / coordinate units squared; defined on interior vertices with a
    /// positive area.
    pub gaussian_curvatures: Vec<f64>,
    /// Integrated Gaussian curvature `2 pi - sum theta` (radians); on boundary vertices the
    /// boundary's turning angle `pi - sum theta`, so the sum over all vertices is `2 pi chi`.
    pub angle_defects: Vec<f64>,
    pub status: Vec<VertexStatus>,
}

#[derive(Debug, Clone, Copy, Default)]
struct Record {
    area: f64,
    angle_defect: f64,
    gaussian: f64,
    status: VertexStatus,
}

/// Computes every per-vertex quantity of `complex` (parallel over vertices). `topology` is
/// `Topology::from_faces(complex.cells(), complex.vertex_count())` (or
/// [`super::Simplicial::topology`]).
pub fn surface_curvatures(
    complex: &TriangleComplex,
    topology: &Topology,
    params: &RingParams,
) -> SurfaceCurvatures {
    let n = complex.dimension();
    let cells = complex.cells();
    let (records, mut normals) = per_vertex_rows(complex.vertex_count(), n, |v, lx| {
        let mut status = topology.vertex_status()[v];
        let kind = topology.vertex_kind(v);
        if kind == VertexKind::Isolated {
            return Record {
                area: 0.0,
                angle_defect: f64::NAN,
                gaussian: f64::NAN,
                status,
            };
        }
        let x = complex.point(v);
        let (mut area, mut touches_degenerate) = (0.0, false);
        let mut turn = AngleSum::default();
        for &corner in topology.corners(v) {
            let (face, k) = (&cells[corner as usize / 3], corner as usize % 3);
            let tri = triangle_metric(
                face.map(|i| complex.point(i as usize)),
                params.degenerate_tolerance,
            );
            turn.add_corner(
                tri.corner_dots[k],
                tri.double_area,
                tri.cot(k),
                tri.degenerate,
            );
            if tri.degenerate {
                touches_degenerate = true;
                continue;
            }
            let (k1, k2) = ((k + 1) % 3, (k + 2) % 3);
            area += tri.corner_area(k, params.area);
            // Edge (k, k1) is opposite corner k2, edge (k, k2) opposite corner k1 (the order of
            // the 3D path's ring sums).
            add_weighted_difference(lx, 0.5 * tri.cot(k2), x, complex.point(face[k1] as usize));
            add_weighted_difference(lx, 0.5 * tri.cot(k1), x, complex.point(face[k2] as usize));
        }
        if touches_degenerate || !(area > 0.0) {
            status.insert(VertexStatus::DEGENERATE);
        }
        let angle_sum = turn.total();
        let angle_defect = match kind {
            VertexKind::Interior => TAU - angle_sum,
            VertexKind::Boundary => PI - angle_sum,
            _ => f64::NAN,
        };
        let gaussian = if kind == VertexKind::Interior && area > 0.0 {
            angle_defect / area
        } else {
            f64::NAN
        };
        Record {
            area,
            angle_defect,
            gaussian,
            status,
        }
    });
    let norms = divide_rows(&mut normals, n, |v| {
        let r = &records[v];
        (!r.status.intersects(VertexStatus::LAPLACIAN_UNDEFINED)).then_some(r.area)
    });
    SurfaceCurvatures {
        dimension: n,
        areas: records.iter().map(|r| r.area).collect(),
        mean_curvature_normals: normals,
        mean_curvature_norms: norms,
        gaussian_curvatures: records.iter().map(|r| r.gaussian).collect(),
        angle_defects: records.iter().map(|r| r.angle_defect).collect(),
        status: records.iter().map(|r| r.status).collect(),
    }
}

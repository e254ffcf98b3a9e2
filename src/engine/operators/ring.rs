//! Per-vertex 1-ring sums, in any embedding dimension.
//!
//! For vertex `i` and each incident face, the canonical [`TriangleGeometry`] gives the angle at
//! `i`, `i`'s area share and the two cotangents opposite `i`'s edges. Summing over the fan
//! yields the three integrals all operators are built from:
//!
//! - the vertex area `A_i` (mixed, Voronoi or barycentric);
//! - `(L x)_i = 1/2 sum_j (cot a_ij + cot b_ij) (x_i - x_j)`, the integrated mean curvature
//!   normal (eq. 8 before dividing by the area; appendix A for any dimension);
//! - the angle sum `sum_j theta_j` of eq. (9).

use crate::engine::geometry::{AreaKind, TriangleGeometry};
use crate::engine::mesh::{SurfaceMesh, Topology};
use crate::engine::vector::{axpy, sub};

/// The 1-ring integrals of one vertex.
#[derive(Debug, Clone, Copy)]
pub struct RingSums<const N: usize> {
    /// Vertex area `A_i` of the requested kind (mesh units squared).
    pub area: f64,
    /// `(L x)_i`, the integrated mean curvature normal (mesh units).
    pub laplacian: [f64; N],
    /// Sum of the incident faces' angles at the vertex (radians), degenerate faces included:
    /// angles from `atan2` stay accurate on slivers.
    pub angle_sum: f64,
    /// Some incident face is degenerate and was left out of `area` and `laplacian`.
    pub touches_degenerate: bool,
}

/// One non-degenerate face of a vertex's fan, as seen from the vertex.
pub struct RingCorner<'a, const N: usize> {
    /// Local index of the vertex in the face.
    pub k: usize,
    /// The face's vertex indices.
    pub face: &'a [u32; 3],
    /// The face's corner positions, in face order.
    pub positions: [&'a [f64; N]; 3],
    /// Canonical geometry of the face.
    pub triangle: TriangleGeometry,
    /// The face's angle at the vertex (radians).
    pub angle: f64,
}

/// Options shared by every 1-ring computation.
#[derive(Debug, Clone, Copy)]
pub struct RingParams {
    pub area: AreaKind,
    /// See [`crate::engine::geometry::DEFAULT_DEGENERATE_TOLERANCE`].
    pub degenerate_tolerance: f64,
}

impl Default for RingParams {
    fn default() -> Self {
        Self {
            area: AreaKind::Mixed,
            degenerate_tolerance: crate::engine::geometry::DEFAULT_DEGENERATE_TOLERANCE,
        }
    }
}

/// The 1-ring sums of vertex `v`. `visit(corner)` is called for every non-degenerate incident
/// face, so a caller can accumulate more per-face terms (face normals, edge weights) in the same
/// loop without recomputing the face.
#[inline]
pub fn ring_sums<const N: usize>(
    v: usize,
    mesh: &SurfaceMesh<N>,
    topology: &Topology,
    params: &RingParams,
    mut visit: impl FnMut(&RingCorner<'_, N>),
) -> RingSums<N> {
    let positions = mesh.positions();
    let faces = mesh.faces();
    let mut sums = RingSums {
        area: 0.0,
        laplacian: [0.0; N],
        angle_sum: 0.0,
        touches_degenerate: false,
    };
    for &corner in topology.corners(v) {
        let face = &faces[corner as usize / 3];
        let k = corner as usize % 3;
        let p = face.map(|i| &positions[i as usize]);
        let tri = TriangleGeometry::new(p, params.degenerate_tolerance);
        let angle = tri.angle(k);
        sums.angle_sum += angle;
        if tri.degenerate {
            sums.touches_degenerate = true;
            continue;
        }
        let (k1, k2) = ((k + 1) % 3, (k + 2) % 3);
        sums.area += tri.corner_area(k, params.area);
        // Edge (k, k1) is opposite corner k2, edge (k, k2) opposite corner k1.
        axpy(&mut sums.laplacian, 0.5 * tri.cot(k2), &sub(p[k], p[k1]));
        axpy(&mut sums.laplacian, 0.5 * tri.cot(k1), &sub(p[k], p[k2]));
        visit(&RingCorner {
            k,
            face,
            positions: p,
            triangle: tri,
            angle,
        });
    }
    sums
}

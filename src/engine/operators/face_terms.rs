//! The per-face values of the 1-ring sums, computed once per face.
//!
//! Every vertex of a face needs the face's three cotangents (its own corner's for the angle
//! sum, the two others for the Laplacian and the mixed area) and, at obtuse faces, its area.
//! Computing them in each of the three vertices' passes repeats the face's square root and
//! division three times; a parallel pass over the faces (53 ms for two million faces on one
//! core) computes them once, in the face's own vertex order (canonical: every vertex reads the same
//! bits, which keeps `L` exactly symmetric), and the vertex pass reads them back.
//!
//! Memory: 32 bytes per face (64 MiB for two million faces), one aligned half cache line, so
//! that a corner's read touches one line.

use rayon::prelude::*;

use crate::engine::geometry::{AreaKind, TriangleGeometry};
use crate::engine::mesh::SurfaceMesh;

/// Faces per parallel task of [`face_terms`].
const FACE_CHUNK: usize = 8192;

/// The canonical cotangents and twice the area of one triangle.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C, align(32))]
pub struct FaceTerms {
    /// `cot` of the angle at corner `k` ([`TriangleGeometry::cot`]); 0 on a degenerate face.
    pub cot: [f64; 3],
    /// Twice the area, mesh units squared; -1 marks a degenerate face.
    double_area: f64,
}

impl FaceTerms {
    /// The terms of the face with geometry `tri`.
    #[inline]
    pub fn new<const N: usize>(tri: &TriangleGeometry<N>) -> Self {
        if tri.degenerate {
            return Self {
                cot: [0.0; 3],
                double_area: -1.0,
            };
        }
        Self {
            cot: [tri.cot(0), tri.cot(1), tri.cot(2)],
            double_area: tri.double_area,
        }
    }

    /// Zero or near-zero area by the scale-invariant test of [`TriangleGeometry::new`]: the
    /// face contributes nothing to the Laplacian or the areas.
    #[inline]
    pub fn is_degenerate(&self) -> bool {
        self.double_area < 0.0
    }

    /// Twice the face's area (mesh units squared); -1 on a degenerate face.
    #[inline]
    pub fn double_area(&self) -> f64 {
        self.double_area
    }

    /// Share of corner `k` in the vertex area of the given kind, as
    /// [`TriangleGeometry::corner_area`]: `len2_next` and `len2_prev` are the squared lengths
    /// of the corner's edges to the face's next and previous vertex (opposite corners `k + 2`
    /// and `k + 1`). The Voronoi share is eq. (7) restricted to the face,
    /// `(|x_k x_{k+1}|^2 cot_{k+2} + |x_k x_{k+2}|^2 cot_{k+1}) / 8`; 0 on a degenerate face.
    #[inline]
    pub fn corner_area(&self, k: usize, kind: AreaKind, len2_next: f64, len2_prev: f64) -> f64 {
        if self.is_degenerate() {
            return 0.0;
        }
        let (k1, k2) = ((k + 1) % 3, (k + 2) % 3);
        let voronoi = || (len2_next * self.cot[k2] + len2_prev * self.cot[k1]) * 0.125;
        match kind {
            AreaKind::Barycentric => 0.5 * self.double_area / 3.0,
            AreaKind::Voronoi => voronoi(),
            AreaKind::Mixed => {
                // cot has the sign of the corner's dot product: >= 0 at a non-obtuse corner.
                if self.cot.iter().all(|&c| c >= 0.0) {
                    voronoi()
                } else if self.cot[k] < 0.0 {
                    0.25 * self.double_area
                } else {
                    0.125 * self.double_area
                }
            }
        }
    }
}

/// The terms of every face of `mesh`, in face order (parallel over faces).
pub fn face_terms<const N: usize>(
    mesh: &SurfaceMesh<N>,
    degenerate_tolerance: f64,
) -> Vec<FaceTerms> {
    let positions = mesh.positions();
    mesh.faces()
        .par_iter()
        .with_min_len(FACE_CHUNK)
        .map(|f| {
            let p = f.map(|v| &positions[v as usize]);
            FaceTerms::new(&TriangleGeometry::new(p, degenerate_tolerance))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corner_areas_match_the_triangle_geometry() {
        // Acute, right, obtuse and degenerate triangles, every corner, every kind.
        let triangles: [[[f64; 3]; 3]; 4] = [
            [[0.0, 0.0, 0.0], [1.0, 0.1, 0.0], [0.4, 0.9, 0.2]],
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [1.0, 0.2, 0.0]],
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 1e-15, 0.0]],
        ];
        for p in &triangles {
            let tri = TriangleGeometry::new([&p[0], &p[1], &p[2]], 1e-12);
            let terms = FaceTerms::new(&tri);
            assert_eq!(terms.is_degenerate(), tri.degenerate);
            for k in 0..3 {
                let (k1, k2) = ((k + 1) % 3, (k + 2) % 3);
                for kind in [AreaKind::Mixed, AreaKind::Voronoi, AreaKind::Barycentric] {
                    let got = terms.corner_area(k, kind, tri.edge_len2[k2], tri.edge_len2[k1]);
                    let want = tri.corner_area(k, kind);
                    assert!(
                        (got - want).abs() <= 1e-15 * tri.area().max(1e-300),
                        "{kind:?} {k}"
                    );
                }
                if !tri.degenerate {
                    assert_eq!(terms.cot[k], tri.cot(k));
                }
            }
        }
    }
}

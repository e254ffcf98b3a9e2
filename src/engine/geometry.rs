//! Per-triangle geometry in R^N: squared edge lengths, corner dot products, twice the area,
//! and from them cotangents, angles and the vertex area shares of Meyer et al. 2002.
//!
//! Every quantity of a face is computed in the face's own vertex order ("canonical"), whichever
//! vertex asks: two vertices sharing a face therefore see bit-identical cotangents, which keeps
//! the assembled Laplacian exactly symmetric and the degeneracy decision consistent.

use crate::engine::vector::{cross, dot, sub, wedge_norm};

/// Which region each vertex's spatial average is taken over (section 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AreaKind {
    /// `A_mixed` (section 3.4, Fig. 4): the Voronoi share in non-obtuse triangles, `area / 2` at
    /// an obtuse corner and `area / 4` at the other two corners of an obtuse triangle. Tiles the
    /// surface exactly. The default.
    #[default]
    Mixed,
    /// `A_Voronoi` (eq. 7) in every triangle, even obtuse ones, where a share can be negative
    /// and the shares no longer tile the surface.
    Voronoi,
    /// One third of each incident triangle (barycentric cells, Fig. 2(c)).
    Barycentric,
}

/// A triangle known by its metric alone (squared edge lengths, corner dot products, twice its
/// area) without edge vectors: how the complexes in R^n of [`crate::engine::nd`], whose
/// dimension is known only at run time, use the same cotangent, angle and area-share formulas.
pub type TriangleMetric = TriangleGeometry<0>;

impl TriangleMetric {
    /// The triangle with squared edge lengths `edge_len2[k]` (edge opposite corner `k`), corner
    /// dot products `corner_dots[k]` (as [`TriangleGeometry::corner_dots`]) and twice its area
    /// `double_area`; degenerate by the same scale-invariant test as [`TriangleGeometry::new`].
    #[inline]
    pub fn from_metric(
        edge_len2: [f64; 3],
        corner_dots: [f64; 3],
        double_area: f64,
        degenerate_tolerance: f64,
    ) -> Self {
        let longest = edge_len2[0].max(edge_len2[1]).max(edge_len2[2]);
        Self {
            edges: [[]; 3],
            double_area,
            inverse_double_area: 1.0 / double_area,
            edge_len2,
            corner_dots,
            degenerate: !(double_area > degenerate_tolerance * longest),
        }
    }
}

impl TriangleGeometry<3> {
    /// `(p1 - p0) x (p2 - p0)`: the face normal with length `2 A`, oriented by the winding.
    #[inline]
    pub fn area_vector(&self) -> [f64; 3] {
        cross(&self.edges[1], &self.edges[2])
    }
}

/// Scale-invariant degeneracy threshold: a face is degenerate when twice its area is at most
/// this times its longest squared edge (roughly: its smallest angle is below ~1e-12 rad).
pub const DEFAULT_DEGENERATE_TOLERANCE: f64 = 1e-12;

/// Canonical geometry of one triangle `(p0, p1, p2)` in R^N. Index `k` of each array refers to
/// corner `k`; `edges[k] = p_{k+2} - p_{k+1}` is the edge *opposite* corner `k`, and
/// `edge_len2[k]` its squared length.
#[derive(Debug, Clone, Copy)]
pub struct TriangleGeometry<const N: usize> {
    /// `edges[k] = p_{k+2} - p_{k+1}` (indices mod 3), so `p_k - p_{k+1} = -edges[k+2]` and
    /// `p_k - p_{k+2} = edges[k+1]`.
    pub edges: [[f64; N]; 3],
    /// `|(p1 - p0) ∧ (p2 - p0)|`, twice the area (eq. 13 for any dimension).
    pub double_area: f64,
    /// `1 / double_area` (infinite on a face of zero area), so that cotangents cost a
    /// multiplication.
    pub inverse_double_area: f64,
    /// Squared length of the edge opposite each corner.
    pub edge_len2: [f64; 3],
    /// `(p_{k+1} - p_k) . (p_{k+2} - p_k)`: `|a||b| cos(angle at k)`.
    pub corner_dots: [f64; 3],
    /// Zero or near-zero area by the scale-invariant test; such a face's cotangents are
    /// unbounded, so it contributes nothing to the Laplacian or to the areas.
    pub degenerate: bool,
}

impl<const N: usize> TriangleGeometry<N> {
    /// Geometry of the triangle with corners `p`, in that order.
    #[inline]
    pub fn new(p: [&[f64; N]; 3], degenerate_tolerance: f64) -> Self {
        let e0 = sub(p[2], p[1]);
        let e1 = sub(p[0], p[2]);
        let e2 = sub(p[1], p[0]);
        let edge_len2 = [dot(&e0, &e0), dot(&e1, &e1), dot(&e2, &e2)];
        let corner_dots = [-dot(&e2, &e1), -dot(&e0, &e2), -dot(&e1, &e0)];
        // (p1 - p0) ∧ (p2 - p0) = e2 ∧ (-e1) = e1 ∧ e2.
        let double_area = wedge_norm(&e1, &e2);
        let metric =
            TriangleMetric::from_metric(edge_len2, corner_dots, double_area, degenerate_tolerance);
        Self {
            edges: [e0, e1, e2],
            double_area,
            inverse_double_area: metric.inverse_double_area,
            edge_len2,
            corner_dots,
            degenerate: metric.degenerate,
        }
    }

    /// Area of the triangle.
    #[inline]
    pub fn area(&self) -> f64 {
        0.5 * self.double_area
    }

    /// Cotangent of the angle at corner `k`: `cos / sin = (a . b) / |a ∧ b|` (section 7.1).
    /// Only meaningful for non-degenerate faces.
    #[inline]
    pub fn cot(&self, k: usize) -> f64 {
        self.corner_dots[k] * self.inverse_double_area
    }

    /// Angle at corner `k` in radians, `atan2(|a ∧ b|, a . b)`: accurate for small and large
    /// angles alike, unlike `acos` (the note under the paper's Table 1).
    #[inline]
    pub fn angle(&self, k: usize) -> f64 {
        self.double_area.atan2(self.corner_dots[k])
    }

    /// Whether the angle at corner `k` exceeds `pi / 2`.
    #[inline]
    pub fn is_obtuse_at(&self, k: usize) -> bool {
        self.corner_dots[k] < 0.0
    }

    /// Voronoi share of corner `k` (eq. 7 restricted to this triangle):
    /// `(|p_k p_{k+1}|^2 cot(angle at k+2) + |p_k p_{k+2}|^2 cot(angle at k+1)) / 8`.
    #[inline]
    pub fn voronoi_area(&self, k: usize) -> f64 {
        let (k1, k2) = ((k + 1) % 3, (k + 2) % 3);
        (self.edge_len2[k2] * self.corner_dots[k2] + self.edge_len2[k1] * self.corner_dots[k1])
            * (0.125 * self.inverse_double_area)
    }

    /// Share of corner `k` in the vertex area of the given kind; 0 on a degenerate face.
    #[inline]
    pub fn corner_area(&self, k: usize, kind: AreaKind) -> f64 {
        if self.degenerate {
            return 0.0;
        }
        match kind {
            AreaKind::Barycentric => self.area() / 3.0,
            AreaKind::Voronoi => self.voronoi_area(k),
            AreaKind::Mixed => {
                if self.corner_dots.iter().all(|&d| d >= 0.0) {
                    self.voronoi_area(k)
                } else if self.is_obtuse_at(k) {
                    self.area() / 2.0
                } else {
                    self.area() / 4.0
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn right_triangle() {
        let t = TriangleGeometry::new([&[0.0, 0.0], &[1.0, 0.0], &[0.0, 1.0]], 1e-12);
        assert!(!t.degenerate);
        assert!((t.area() - 0.5).abs() < 1e-15);
        assert!((t.angle(0) - PI / 2.0).abs() < 1e-15);
        assert!((t.angle(1) - PI / 4.0).abs() < 1e-15);
        assert!(t.cot(0).abs() < 1e-15);
        assert!((t.cot(1) - 1.0).abs() < 1e-15);
        // Right angle counts as non-obtuse: Voronoi shares, which tile the triangle.
        let shares: f64 = (0..3).map(|k| t.corner_area(k, AreaKind::Mixed)).sum();
        assert!((shares - 0.5).abs() < 1e-15);
    }

    #[test]
    fn obtuse_triangle_mixed_area_rule() {
        let t = TriangleGeometry::new(
            [&[0.0, 0.0, 0.0], &[2.0, 0.0, 0.0], &[1.0, 0.2, 0.0]],
            1e-12,
        );
        assert!(t.is_obtuse_at(2));
        let a = t.area();
        assert!((t.corner_area(2, AreaKind::Mixed) - a / 2.0).abs() < 1e-15);
        assert!((t.corner_area(0, AreaKind::Mixed) - a / 4.0).abs() < 1e-15);
        // The circumcenter lies outside: the acute corners get negative Voronoi shares.
        assert!(t.voronoi_area(0) < 0.0 && t.voronoi_area(2) > a / 2.0);
        let voronoi: f64 = (0..3).map(|k| t.corner_area(k, AreaKind::Voronoi)).sum();
        assert!(
            (voronoi - a).abs() < 1e-14,
            "Voronoi shares still sum to the area"
        );
        let angles: f64 = (0..3).map(|k| t.angle(k)).sum();
        assert!((angles - PI).abs() < 1e-14);
    }

    #[test]
    fn degeneracy_is_scale_invariant() {
        for s in [1e-9, 1.0, 1e9] {
            let t = TriangleGeometry::new([&[0.0, 0.0], &[s, 0.0], &[2.0 * s, 1e-14 * s]], 1e-12);
            assert!(t.degenerate, "scale {s}");
            let t = TriangleGeometry::new([&[0.0, 0.0], &[s, 0.0], &[0.0, 1e-6 * s]], 1e-12);
            assert!(!t.degenerate, "scale {s}");
        }
        let t = TriangleGeometry::new([&[1.0, 1.0], &[1.0, 1.0], &[1.0, 1.0]], 1e-12);
        assert!(t.degenerate);
        assert_eq!(t.corner_area(0, AreaKind::Mixed), 0.0);
    }
}

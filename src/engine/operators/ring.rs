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
    /// The face's angle at the vertex (radians), from [`approximate_angle`]: within 2e-5 rad,
    /// for weights only (the exact angle sum is [`RingSums::angle_sum`]).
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
    let mut turn = AngleSum::default();
    for &corner in topology.corners(v) {
        let face = &faces[corner as usize / 3];
        let k = corner as usize % 3;
        let p = face.map(|i| &positions[i as usize]);
        let tri = TriangleGeometry::new(p, params.degenerate_tolerance);
        let angle = turn.add(tri.corner_dots[k], tri.double_area);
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
    sums.angle_sum = turn.total();
    sums
}

/// `atan2(s, c)` for `s >= 0` within 2e-5 rad (measured 1.2e-5), in a few multiplications (a minimax polynomial
/// for `atan` on [0, 1]; Abramowitz and Stegun 4.4.49 form).
#[inline(always)]
pub fn approximate_angle(c: f64, s: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    let atan01 = |t: f64| {
        let t2 = t * t;
        t * (0.999_866_0 + t2 * (-0.330_299_5 + t2 * (0.180_141_0 + t2 * (-0.085_133_0 + t2 * 0.020_835_1))))
    };
    if s == 0.0 && c == 0.0 {
        0.0
    } else if c.abs() >= s {
        let a = atan01(s / c.abs());
        if c > 0.0 { a } else { PI - a }
    } else {
        FRAC_PI_2 - atan01(c.abs() / s).copysign(c)
    }
}

/// The exact sum of a fan's angles with one `atan2` per vertex instead of one per corner.
///
/// Each corner angle is `arg(c + i s)` with `c = a . b` and `s = |a ∧ b| >= 0`, so the sum is
/// the argument of the product of these complex numbers, up to whole turns; the turns come from
/// the sum of [`approximate_angle`]s, which is far closer than pi to the exact sum (for any
/// valence below ~100,000). The product
/// is rescaled each step so it never overflows, and the accuracy is that of `atan2` on the
/// product (a few ulp per factor), as good as summing per-corner `atan2`s.
#[derive(Debug, Clone, Copy)]
struct AngleSum {
    re: f64,
    im: f64,
    approximate: f64,
}

impl Default for AngleSum {
    fn default() -> Self {
        Self {
            re: 1.0,
            im: 0.0,
            approximate: 0.0,
        }
    }
}

impl AngleSum {
    /// Adds the angle `atan2(s, c)`; returns its approximation.
    #[inline(always)]
    fn add(&mut self, c: f64, s: f64) -> f64 {
        if s == 0.0 && c == 0.0 {
            // A corner between coincident points: atan2(0, 0) = 0, and a zero factor would
            // erase the product.
            return 0.0;
        }
        let approx = approximate_angle(c, s);
        self.approximate += approx;
        let re = self.re * c - self.im * s;
        let im = self.re * s + self.im * c;
        let scale = re.abs().max(im.abs());
        if scale > 0.0 {
            (self.re, self.im) = (re / scale, im / scale);
        }
        approx
    }

    fn total(&self) -> f64 {
        use std::f64::consts::TAU;
        let arg = self.im.atan2(self.re);
        let turns = ((self.approximate - arg) / TAU).round();
        arg + turns * TAU
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn approximate_angle_is_within_2e5() {
        let mut worst = 0.0f64;
        for i in 0..=20000 {
            let t = i as f64 / 20000.0 * std::f64::consts::PI;
            let (s, c) = t.sin_cos();
            for r in [1e-9, 1.0, 3e7] {
                worst = worst.max((approximate_angle(r * c, (r * s).abs()) - t).abs());
            }
        }
        assert!(worst < 2e-5, "worst {worst}");
        assert_eq!(approximate_angle(0.0, 0.0), 0.0);
    }

    #[test]
    fn angle_sum_matches_per_corner_atan2() {
        // Many fans, including sums beyond 2 pi (saddles) and angles near 0 and pi.
        let mut rng = crate::engine::shapes::SplitMix64::new(5);
        for _ in 0..2000 {
            let corners = 3 + (rng.next_u64() % 12) as usize;
            let mut sum = AngleSum::default();
            let mut exact = 0.0;
            for _ in 0..corners {
                let t = rng.unit() * std::f64::consts::PI;
                let r = 10f64.powf(rng.symmetric(6.0));
                let (s, c) = ((r * t.sin()).abs(), r * t.cos());
                sum.add(c, s);
                exact += s.atan2(c);
            }
            let got = sum.total();
            assert!((got - exact).abs() < 1e-13 * exact.max(1.0), "{got} vs {exact}");
        }
    }
}

//! Principal directions by the least-squares fit of section 5.3, and the edge normal-curvature
//! samples it fits.
//!
//! For vertex `i` with unit normal `n`, each neighbour `j` gives a sample
//! `kappa_ij = 2 (x_i - x_j) . n / |x_i - x_j|^2` (section 5.2) of the normal curvature in the
//! tangent direction `d_ij`, the unit projection of `x_j - x_i` onto the tangent plane. In a
//! tangent basis `(t1, t2)`, `d = (u, v)`, the symmetric tensor `B = [[a, b], [b, c]]` should
//! give `d^T B d = kappa`. With the paper's linear constraint `a + c = 2H` the unknowns are
//! `(a, b)` and the weighted residual is
//!
//! `r = a (u^2 - v^2) + 2 b u v + 2 H v^2 - kappa`,
//!
//! minimised over `sum_j w_ij r^2` with `w_ij = (cot a_ij + cot b_ij) |x_i - x_j|^2 / 8` (the
//! quadrature weights of eq. 12, area factor dropped since it does not change the minimiser).
//! Negative weights (edges opposite obtuse angles) are clamped to 0: a least-squares weight must
//! not reward a large residual. The eigenvector of `B` for its larger eigenvalue is `e1`, and
//! `e2 = n x e1`, so `(e1, e2, n)` is right-handed.

use crate::engine::vector::{cross, dot, norm2, tangent_basis};

/// `kappa_ij = 2 (x_i - x_j) . n / |x_i - x_j|^2` for the edge vector `edge = x_j - x_i`
/// (section 5.2): positive when the neighbour lies below the tangent plane, as on a sphere with
/// outward normals. Units: 1 / mesh length.
#[inline]
pub fn edge_normal_curvature(edge: &[f64; 3], normal: &[f64; 3]) -> f64 {
    -2.0 * dot(edge, normal) / norm2(edge)
}

/// Result of the tensor fit at one vertex.
#[derive(Debug, Clone, Copy)]
pub struct TensorFit {
    /// Unit tangent direction of maximum normal curvature.
    pub e1: [f64; 3],
    /// `n x e1`.
    pub e2: [f64; 3],
    /// Eigenvalues of the fitted `B`, larger first (1 / mesh length).
    pub eigenvalues: [f64; 2],
    /// Whether the samples determined the tensor; if not, `e1, e2` is the fixed tangent basis.
    pub determined: bool,
}

impl TensorFit {
    /// Whether the fitted tensor is isotropic within `relative_tolerance` of its largest
    /// eigenvalue (or flat at the scale `length_scale`): the directions are then arbitrary.
    pub fn is_umbilic(&self, relative_tolerance: f64, length_scale: f64) -> bool {
        let [l1, l2] = self.eigenvalues;
        let spread = l1 - l2;
        !self.determined
            || spread <= relative_tolerance * l1.abs().max(l2.abs())
            || spread * length_scale <= 1e-10
    }
}

/// Accumulates the 2x2 normal equations of the constrained fit.
#[derive(Debug, Clone, Copy)]
pub struct TensorFitter {
    normal: [f64; 3],
    t1: [f64; 3],
    t2: [f64; 3],
    mean_curvature: f64,
    // Normal equations [[saa, sab], [sab, sbb]] [a, b] = [ra, rb].
    saa: f64,
    sab: f64,
    sbb: f64,
    ra: f64,
    rb: f64,
}

impl TensorFitter {
    /// Starts a fit at a vertex with unit normal `normal` and signed mean curvature `H`.
    pub fn new(normal: [f64; 3], mean_curvature: f64) -> Self {
        let (t1, t2) = tangent_basis(&normal);
        Self {
            normal,
            t1,
            t2,
            mean_curvature,
            saa: 0.0,
            sab: 0.0,
            sbb: 0.0,
            ra: 0.0,
            rb: 0.0,
        }
    }

    /// Adds the sample of the edge `edge = x_j - x_i` with quadrature weight `weight` (clamped
    /// at 0). Returns the edge's `kappa_ij`.
    #[inline]
    pub fn add_edge(&mut self, edge: &[f64; 3], weight: f64) -> f64 {
        let kappa = edge_normal_curvature(edge, &self.normal);
        let w = weight.max(0.0);
        // d_ij = (u, v) / |(u, v)| in the tangent basis; only u^2 - v^2 and 2 u v over
        // u^2 + v^2 enter, so no square root is needed.
        let (u, v) = (dot(edge, &self.t1), dot(edge, &self.t2));
        let tangent_len2 = u * u + v * v;
        if tangent_len2 > 1e-24 * norm2(edge) && w > 0.0 {
            let inv = 1.0 / tangent_len2;
            let p = (u * u - v * v) * inv;
            let q = 2.0 * u * v * inv;
            let s = kappa - 2.0 * self.mean_curvature * v * v * inv;
            self.saa += w * p * p;
            self.sab += w * p * q;
            self.sbb += w * q * q;
            self.ra += w * p * s;
            self.rb += w * q * s;
        }
        kappa
    }

    /// Solves the fit and returns the principal frame.
    pub fn solve(&self) -> TensorFit {
        let det = self.saa * self.sbb - self.sab * self.sab;
        let trace = self.saa + self.sbb;
        if !(det > 1e-12 * trace * trace) {
            return TensorFit {
                e1: self.t1,
                e2: self.t2,
                eigenvalues: [self.mean_curvature; 2],
                determined: false,
            };
        }
        let a = (self.ra * self.sbb - self.rb * self.sab) / det;
        let b = (self.saa * self.rb - self.sab * self.ra) / det;
        let c = 2.0 * self.mean_curvature - a;
        let half_gap = (0.25 * (a - c) * (a - c) + b * b).sqrt();
        let mid = 0.5 * (a + c);
        let l1 = mid + half_gap;
        // An eigenvector of l1 without trigonometry: (l1 - c, b) or (b, l1 - a), whichever has
        // the larger first/second component (both solve (B - l1) v = 0; this one is not
        // cancelled). An isotropic tensor gives (0, 0): keep t1.
        let (x, y) = if a >= c { (l1 - c, b) } else { (b, l1 - a) };
        let length = (x * x + y * y).sqrt();
        let (co, s) = if length > 0.0 {
            (x / length, y / length)
        } else {
            (1.0, 0.0)
        };
        let e1 = std::array::from_fn(|k| co * self.t1[k] + s * self.t2[k]);
        let e2 = cross(&self.normal, &e1);
        TensorFit {
            e1,
            e2,
            eigenvalues: [mid + half_gap, mid - half_gap],
            determined: true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Samples of an exact quadratic patch z = (k1 x^2 + k2 y^2) / 2 seen from the origin, with
    /// normal -z so that the neighbours lie "below": kappa in direction theta is
    /// k1 cos^2 + k2 sin^2.
    #[test]
    fn recovers_the_principal_frame_of_a_quadric() {
        let (k1, k2) = (2.0, 0.5);
        let normal = [0.0, 0.0, -1.0];
        let mut fitter = TensorFitter::new(normal, 0.5 * (k1 + k2));
        for i in 0..7 {
            let theta = 0.3 + i as f64 * std::f64::consts::TAU / 7.0;
            let (x, y) = (0.01 * theta.cos(), 0.01 * theta.sin());
            let z = 0.5 * (k1 * x * x + k2 * y * y);
            let kappa = fitter.add_edge(&[x, y, z], 1.0);
            let expected = k1 * theta.cos().powi(2) + k2 * theta.sin().powi(2);
            assert!((kappa - expected).abs() < 1e-3, "{kappa} vs {expected}");
        }
        let fit = fitter.solve();
        assert!(fit.determined);
        assert!(fit.e1[0].abs() > 0.9999, "e1 = {:?}", fit.e1);
        assert!(fit.e2[1].abs() > 0.9999);
        assert!((fit.eigenvalues[0] - k1).abs() < 1e-3);
        assert!((fit.eigenvalues[1] - k2).abs() < 1e-3);
        // Right-handed frame.
        let c = cross(&fit.e1, &fit.e2);
        assert!((dot(&c, &normal) - 1.0).abs() < 1e-12);
        assert!(!fit.is_umbilic(0.01, 0.01));
    }

    #[test]
    fn too_few_samples_is_undetermined() {
        let mut fitter = TensorFitter::new([0.0, 0.0, 1.0], 0.0);
        fitter.add_edge(&[1.0, 0.0, 0.0], 1.0);
        let fit = fitter.solve();
        assert!(!fit.determined);
        assert!(fit.is_umbilic(0.01, 1.0));
    }
}

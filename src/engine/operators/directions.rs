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
//! `r = a (u^2 - v^2) + 2 b u v + 2 H v^2 - kappa = alpha cos 2phi + b sin 2phi - (kappa - H)`
//!
//! with `a = H + alpha` and `phi` the sample's angle in the tangent plane (so `(alpha, b)` is
//! the deviatoric part of `B`, a rotation-covariant unknown),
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
    /// Whether there were samples at all; if not, `e1, e2` is the fixed tangent basis.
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

/// Which least-squares fit gives the principal directions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DirectionFit {
    /// Section 5.3 as written: weights `w_ij`, unknowns `(alpha, b)`. The default.
    #[default]
    Paper,
    /// Equal weights and two more unknowns, the first-order tilt `tau` of the normal. An
    /// error `tau` in the normal shifts every sample by `-2 (e . tau) / |e|^2`, odd in the
    /// edge direction: on a symmetric 1-ring the shifts cancel, but on an irregular one the
    /// paper's fit aliases them into the tensor, and the directions rotate by degrees. The
    /// cotangent weights make that worse (they vanish or go negative on irregular rings and
    /// leave too few effective samples to separate tilt from tensor), hence equal weights.
    /// Falls back to the paper's unknowns (with equal weights) where the four-unknown system
    /// is ill-conditioned. Measured on the accuracy tests' tori (README): as good on the
    /// regular one (0.07 vs 0.06 degrees), 2x and 4x more accurate on the graded and jittered
    /// ones (7.1 vs 14.1, 2.7 vs 11.4 degrees).
    Robust,
}

impl DirectionFit {
    /// The least-squares weight of an edge given its paper weight `w_ij`.
    #[inline]
    pub fn weight(self, paper_weight: f64) -> f64 {
        match self {
            DirectionFit::Paper => paper_weight,
            DirectionFit::Robust => 1.0,
        }
    }
}

/// Accumulates the normal equations of the constrained fit, unknowns
/// `x = (alpha, b, tau_1, tau_2)` with features `(cos 2phi, sin 2phi, -2 u / |e|^2,
/// -2 v / |e|^2)` and target `kappa - H`.
#[derive(Debug, Clone, Copy)]
pub struct TensorFitter {
    normal: [f64; 3],
    t1: [f64; 3],
    t2: [f64; 3],
    mean_curvature: f64,
    /// Upper triangle of the 4x4 normal matrix, row-major: (0,0) (0,1) (0,2) (0,3) (1,1) ...
    normal_matrix: [f64; 10],
    rhs: [f64; 4],
    samples: usize,
    /// Whether the tilt unknowns are accumulated (only the robust fit needs them).
    with_tilt: bool,
}

/// Index of entry `(r, c)` in the packed upper triangle of a symmetric 4x4 matrix.
const PACKED: [[usize; 4]; 4] = [[0, 1, 2, 3], [1, 4, 5, 6], [2, 5, 7, 8], [3, 6, 8, 9]];

#[inline(always)]
fn packed(r: usize, c: usize) -> usize {
    PACKED[r][c]
}

impl TensorFitter {
    /// Starts a fit of the given kind at a vertex with unit normal `normal` and signed mean
    /// curvature `H`.
    pub fn new(normal: [f64; 3], mean_curvature: f64, fit: DirectionFit) -> Self {
        let (t1, t2) = tangent_basis(&normal);
        Self {
            normal,
            t1,
            t2,
            mean_curvature,
            normal_matrix: [0.0; 10],
            rhs: [0.0; 4],
            samples: 0,
            with_tilt: fit == DirectionFit::Robust,
        }
    }

    /// Adds the sample of the edge `edge = x_j - x_i` with quadrature weight `weight` (clamped
    /// at 0). Returns the edge's `kappa_ij`.
    #[inline]
    pub fn add_edge(&mut self, edge: &[f64; 3], weight: f64) -> f64 {
        self.add_edge_with_len2(edge, norm2(edge), weight)
    }

    /// [`TensorFitter::add_edge`] with the edge's squared length `len2 = |edge|^2` known.
    #[inline]
    pub fn add_edge_with_len2(&mut self, edge: &[f64; 3], len2: f64, weight: f64) -> f64 {
        // -2 / |e|^2: the sample's scale and the tilt feature's (one division for both).
        let tilt = -2.0 / len2;
        let kappa = dot(edge, &self.normal) * tilt;
        let w = weight.max(0.0);
        // d_ij = (u, v) / |(u, v)| in the tangent basis; only u^2 - v^2 and 2 u v over
        // u^2 + v^2 enter, so no square root is needed.
        let (u, v) = (dot(edge, &self.t1), dot(edge, &self.t2));
        let tangent_len2 = u * u + v * v;
        if tangent_len2 > 1e-24 * len2 && w > 0.0 {
            let inv = 1.0 / tangent_len2;
            let f = [(u * u - v * v) * inv, 2.0 * u * v * inv, tilt * u, tilt * v];
            let target = kappa - self.mean_curvature;
            let m = &mut self.normal_matrix;
            let (wp, wq) = (w * f[0], w * f[1]);
            m[0] += wp * f[0];
            m[1] += wp * f[1];
            m[4] += wq * f[1];
            self.rhs[0] += wp * target;
            self.rhs[1] += wq * target;
            if self.with_tilt {
                let (wu, wv) = (w * f[2], w * f[3]);
                m[2] += wp * f[2];
                m[3] += wp * f[3];
                m[5] += wq * f[2];
                m[6] += wq * f[3];
                m[7] += wu * f[2];
                m[8] += wu * f[3];
                m[9] += wv * f[3];
                self.rhs[2] += wu * target;
                self.rhs[3] += wv * target;
            }
            self.samples += 1;
        }
        kappa
    }

    /// Solves the fit and returns the principal frame.
    pub fn solve(&self, mode: DirectionFit) -> TensorFit {
        let solution = match mode {
            DirectionFit::Paper => self.solve_tensor(),
            // Four unknowns need more than four samples and a well-conditioned system;
            // otherwise the paper's unknowns.
            DirectionFit::Robust if self.with_tilt && self.samples > 4 => {
                self.solve_tilt_corrected().or_else(|| self.solve_tensor())
            }
            DirectionFit::Robust => self.solve_tensor(),
        };
        let Some(x) = solution else {
            return TensorFit {
                e1: self.t1,
                e2: self.t2,
                eigenvalues: [self.mean_curvature; 2],
                determined: false,
            };
        };
        let (alpha, b) = (x[0], x[1]);
        let a = self.mean_curvature + alpha;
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

    /// The paper's fit: the `(alpha, b)` block of the normal equations with a tiny ridge
    /// (1e-10 of its trace). When the samples leave a combination undetermined (edges along
    /// only two orthogonal directions, as on a symmetric grid where the diagonals' cotangent
    /// weights vanish, say nothing about `b`), the ridge picks the tensor closest to isotropic,
    /// in any basis, instead of failing. `None` when there are no samples.
    fn solve_tensor(&self) -> Option<[f64; 4]> {
        let nm = &self.normal_matrix;
        let trace = nm[packed(0, 0)] + nm[packed(1, 1)];
        if !(trace > 0.0) {
            return None;
        }
        let ridge = 1e-10 * trace;
        let (saa, sab, sbb) = (
            nm[packed(0, 0)] + ridge,
            nm[packed(0, 1)],
            nm[packed(1, 1)] + ridge,
        );
        let det = saa * sbb - sab * sab;
        let alpha = (self.rhs[0] * sbb - self.rhs[1] * sab) / det;
        let b = (saa * self.rhs[1] - sab * self.rhs[0]) / det;
        [alpha, b]
            .iter()
            .all(|v| v.is_finite())
            .then_some([alpha, b, 0.0, 0.0])
    }

    /// The robust fit: all four unknowns, by Gaussian elimination of the Jacobi-scaled
    /// normal equations. `None` when the system is ill-conditioned (a scaled pivot below
    /// 1e-6): with few or nearly opposite edges (a valence-4 vertex with two pairs of edges)
    /// the tilt and the tensor cannot be told apart, and interpolating them amplifies noise.
    fn solve_tilt_corrected(&self) -> Option<[f64; 4]> {
        let nm = &self.normal_matrix;
        let mut scale = [0.0; 4];
        for (r, s) in scale.iter_mut().enumerate() {
            let d = nm[packed(r, r)];
            if !(d > 0.0) {
                return None;
            }
            *s = 1.0 / d.sqrt();
        }
        let mut m = [[0.0; 5]; 4];
        for r in 0..4 {
            for c in 0..4 {
                let (i, j) = if r <= c { (r, c) } else { (c, r) };
                m[r][c] = nm[packed(i, j)] * scale[r] * scale[c];
            }
            m[r][4] = self.rhs[r] * scale[r];
        }
        // The scaled matrix is symmetric positive semi-definite with unit diagonal: without
        // pivoting, each pivot is the fraction of its unknown not explained by the earlier ones.
        for k in 0..4 {
            let pivot = m[k][k];
            if !(pivot > 1e-6) {
                return None;
            }
            let pivot_row = m[k];
            for row in m.iter_mut().skip(k + 1) {
                let factor = row[k] / pivot;
                for (entry, above) in row.iter_mut().zip(pivot_row).skip(k) {
                    *entry -= factor * above;
                }
            }
        }
        let mut x = [0.0; 4];
        for k in (0..4).rev() {
            let mut acc = m[k][4];
            for c in k + 1..4 {
                acc -= m[k][c] * x[c];
            }
            x[k] = acc / m[k][k];
        }
        for (value, s) in x.iter_mut().zip(scale) {
            *value *= s;
        }
        x.iter().all(|v| v.is_finite()).then_some(x)
    }
}

/// The normal-curvature sample `kappa_ij` of every half-edge `(i, j)` (section 5.2), laid out
/// like the topology's neighbour lists: entry `topology.neighbor_offset(i) + p` belongs to
/// `(i, topology.neighbors(i)[p])`. NaN where vertex `i` has no normal. Note `kappa_ij !=
/// kappa_ji`: each uses its own vertex's normal. Units: 1 / mesh length.
pub fn half_edge_normal_curvatures(
    mesh: &crate::engine::TriMesh,
    topology: &crate::engine::mesh::Topology,
    normals: &[[f64; 3]],
) -> Vec<f64> {
    use rayon::prelude::*;
    let positions = mesh.positions();
    (0..topology.vertex_count())
        .into_par_iter()
        .with_min_len(crate::engine::parallel::VERTEX_CHUNK)
        .flat_map_iter(|i| {
            let n = normals[i];
            topology.neighbors(i).iter().map(move |&j| {
                let edge = crate::engine::vector::sub(&positions[j as usize], &positions[i]);
                if n[0].is_finite() {
                    edge_normal_curvature(&edge, &n)
                } else {
                    f64::NAN
                }
            })
        })
        .collect()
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
        let mut fitter = TensorFitter::new(normal, 0.5 * (k1 + k2), DirectionFit::Paper);
        for i in 0..7 {
            let theta = 0.3 + i as f64 * std::f64::consts::TAU / 7.0;
            let (x, y) = (0.01 * theta.cos(), 0.01 * theta.sin());
            let z = 0.5 * (k1 * x * x + k2 * y * y);
            let kappa = fitter.add_edge(&[x, y, z], 1.0);
            let expected = k1 * theta.cos().powi(2) + k2 * theta.sin().powi(2);
            assert!((kappa - expected).abs() < 1e-3, "{kappa} vs {expected}");
        }
        let fit = fitter.solve(DirectionFit::Paper);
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
    fn no_samples_is_undetermined() {
        let mut fitter = TensorFitter::new([0.0, 0.0, 1.0], 0.0, DirectionFit::Paper);
        fitter.add_edge(&[1.0, 0.0, 0.0], 0.0);
        let fit = fitter.solve(DirectionFit::Paper);
        assert!(!fit.determined);
        assert!(fit.is_umbilic(0.01, 1.0));
    }

    #[test]
    fn two_orthogonal_directions_give_the_axis_aligned_tensor() {
        // Samples along x and y only (a symmetric grid): b is undetermined, the fit picks 0.
        let normal = [0.0, 0.0, -1.0];
        let mut fitter = TensorFitter::new(normal, 0.5 * (2.0 + 0.5), DirectionFit::Paper);
        for (x, y, k) in [
            (0.01, 0.0, 2.0),
            (-0.01, 0.0, 2.0),
            (0.0, 0.01, 0.5),
            (0.0, -0.01, 0.5),
        ] {
            let d2: f64 = x * x + y * y;
            fitter.add_edge(&[x, y, 0.5 * k * d2], 1.0);
        }
        let fit = fitter.solve(DirectionFit::Paper);
        assert!(fit.determined);
        assert!(fit.e1[0].abs() > 0.9999, "e1 = {:?}", fit.e1);
        assert!(!fit.is_umbilic(0.01, 0.01));
    }
}

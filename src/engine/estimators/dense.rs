//! Small dense linear algebra for the estimators, on the stack: the eigen-decomposition of a
//! symmetric 2x2 tensor in a tangent basis, the least eigenvector of a symmetric 3x3 matrix
//! (Newton's method or the closed form), and least squares with equilibrated columns (the jet's
//! Vandermonde systems, at most [`MAX_UNKNOWNS`] unknowns): by the normal equations and a
//! root-free Cholesky (`L P L^T`) where they are well conditioned ([`NormalEquations`]), else by
//! Householder QR ([`least_squares`]). Small enough that faer's heap matrices would cost more
//! than the arithmetic.

use std::f64::consts::TAU;

use crate::engine::vector::{cross, dot, norm2};

/// The eigenvalues `l1 >= l2` of the symmetric tensor `[[a, b], [b, c]]` and the unit
/// eigenvector `(x, y)` of `l1`, without trigonometry: `(l1 - c, b)` or `(b, l1 - a)`, whichever
/// is not cancelled; `(1, 0)` for an isotropic tensor.
pub(crate) fn symmetric_eigen_2x2(a: f64, b: f64, c: f64) -> (f64, f64, [f64; 2]) {
    let mid = 0.5 * (a + c);
    let half_gap = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    let l1 = mid + half_gap;
    let (x, y) = if a >= c { (l1 - c, b) } else { (b, l1 - a) };
    let length = (x * x + y * y).sqrt();
    let v = if length > 0.0 {
        [x / length, y / length]
    } else {
        [1.0, 0.0]
    };
    (l1, mid - half_gap, v)
}

/// The principal curvatures `k1 >= k2` and the unit direction of `k1` of the symmetric 3x3
/// tensor `t` restricted to the tangent plane spanned by the orthonormal `(t1, t2)`.
pub(crate) fn tangent_eigen(
    t: &[[f64; 3]; 3],
    t1: &[f64; 3],
    t2: &[f64; 3],
) -> (f64, f64, [f64; 3]) {
    let apply =
        |m: &[[f64; 3]; 3], v: &[f64; 3]| -> [f64; 3] { std::array::from_fn(|r| dot(&m[r], v)) };
    let (m1, m2) = (apply(t, t1), apply(t, t2));
    let a = dot(t1, &m1);
    let b = 0.5 * (dot(t1, &m2) + dot(t2, &m1));
    let c = dot(t2, &m2);
    let (l1, l2, [x, y]) = symmetric_eigen_2x2(a, b, c);
    (l1, l2, std::array::from_fn(|k| x * t1[k] + y * t2[k]))
}

/// The unit eigenvector of the least eigenvalue of the symmetric 3x3 matrix `m` (either sign): the
/// eigenvalue by Newton's method on the characteristic cubic where `m` is positive
/// definite ([`least_eigenvalue_by_newton`]), else from the cubic's trigonometric solution (Smith
/// 1961), accurate to rounding of the largest eigenvalue where it is the simple one, and the vector
/// as the largest cross product of two rows of `m - l I` (which has rank 2 there). Where the least
/// eigenvalue is double, some unit vector of its eigenspace, to about `1e-8` (the cubic's solution
/// loses half the digits there; any vector of the plane is an eigenvector); `None` where `m` is
/// isotropic (every direction is), `m - l I` is zero up to rounding, or `m` is not finite. Cheaper
/// than Jacobi rotations run to rounding.
pub(crate) fn least_eigenvector_3x3(m: &[[f64; 3]; 3]) -> Option<[f64; 3]> {
    let mean = (m[0][0] + m[1][1] + m[2][2]) / 3.0;
    let shifted: [[f64; 3]; 3] =
        std::array::from_fn(|r| std::array::from_fn(|c| m[r][c] - if r == c { mean } else { 0.0 }));
    let off2 = m[0][1] * m[0][1] + m[0][2] * m[0][2] + m[1][2] * m[1][2];
    let spread2 = shifted[0][0] * shifted[0][0]
        + shifted[1][1] * shifted[1][1]
        + shifted[2][2] * shifted[2][2]
        + 2.0 * off2;
    if !(spread2 > 0.0 && spread2.is_finite()) {
        return None;
    }
    let least = least_eigenvalue_by_newton(m).unwrap_or_else(|| {
        // `m = mean I + p B` with the eigenvalues of `B` at `2 cos(phi + 2 pi k / 3)`.
        let p = (spread2 / 6.0).sqrt();
        let b = shifted.map(|row| row.map(|x| x / p));
        let half_det = 0.5 * dot(&b[0], &cross(&b[1], &b[2]));
        let phi = half_det.clamp(-1.0, 1.0).acos() / 3.0;
        mean + 2.0 * p * (phi + TAU / 3.0).cos()
    });
    let rows: [[f64; 3]; 3] = std::array::from_fn(|r| {
        std::array::from_fn(|c| m[r][c] - if r == c { least } else { 0.0 })
    });
    let candidates = [
        cross(&rows[0], &rows[1]),
        cross(&rows[0], &rows[2]),
        cross(&rows[1], &rows[2]),
    ];
    let lengths2 = candidates.map(|c| norm2(&c));
    let best = (0..3)
        .max_by(|&i, &j| lengths2[i].total_cmp(&lengths2[j]))
        .expect("three candidates");
    // `m - l I` of rank 1 or less, with `l` exact (an exact double eigenvalue): nothing to
    // normalise.
    if !(lengths2[best] > 1e-24 * spread2 * spread2) {
        return None;
    }
    let length = lengths2[best].sqrt();
    Some(candidates[best].map(|x| x / length))
}

/// The least eigenvalue of the symmetric 3x3 matrix `m` where `m` is positive definite (a
/// covariance of points not all on a plane: the jets' frames), by Newton's method on the
/// characteristic polynomial `q(t) = det(m - t I)` from `t = 0`: below the least root `q` is
/// positive, decreasing and convex, so the iterates rise to it monotonically, quadratically once
/// near (from 0, within a few steps where the least eigenvalue is well below the others). Cheaper
/// than the trigonometric solution (no square root, arccosine or cosine: the jets' normals through
/// the vertex took 4 % less time), and accurate to the rounding of `det m`. `None` where `m` is not
/// positive definite by its invariants, or the iterates have not settled in 32 steps (a double
/// least root, where the convergence is linear): [`least_eigenvector_3x3`] then takes the
/// trigonometric solution.
fn least_eigenvalue_by_newton(m: &[[f64; 3]; 3]) -> Option<f64> {
    // q(t) = c0 - c1 t + c2 t^2 - t^3.
    let c2 = m[0][0] + m[1][1] + m[2][2];
    let c1 = (m[0][0] * m[1][1] - m[0][1] * m[0][1])
        + (m[0][0] * m[2][2] - m[0][2] * m[0][2])
        + (m[1][1] * m[2][2] - m[1][2] * m[1][2]);
    let c0 = dot(&m[0], &cross(&m[1], &m[2]));
    if !(c0 > 0.0 && c1 > 0.0 && c2 > 0.0 && c2.is_finite()) {
        return None;
    }
    let mut t: f64 = 0.0;
    for _ in 0..32 {
        let q = c0 - t * (c1 - t * (c2 - t));
        let slope = -c1 + t * (2.0 * c2 - 3.0 * t);
        let next = t - q / slope;
        // Settled: the step no longer raises `t` (rounding, at the root).
        if !(next > t) {
            return Some(t);
        }
        t = next;
    }
    None
}

/// The most unknowns of [`least_squares`] (a degree-4 jet).
pub(crate) const MAX_UNKNOWNS: usize = 15;

/// Solves `min |A x - b|` for the `rows x cols` matrix `a` (column-major, `a[c * rows + r]`,
/// overwritten) by Householder QR after scaling each column to unit norm (which conditions a
/// Vandermonde matrix of monomials of different degrees). `None` when `rows < cols` or a
/// column is (numerically) dependent on the others: a diagonal of `R` below `1e-9`.
pub(crate) fn least_squares(
    a: &mut [f64],
    b: &mut [f64],
    rows: usize,
    cols: usize,
) -> Option<[f64; MAX_UNKNOWNS]> {
    assert!(cols <= MAX_UNKNOWNS && a.len() == rows * cols && b.len() == rows);
    if rows < cols {
        return None;
    }
    let mut scale = [0.0; MAX_UNKNOWNS];
    for (c, s) in scale.iter_mut().enumerate().take(cols) {
        let column = &mut a[c * rows..(c + 1) * rows];
        let n = column.iter().map(|x| x * x).sum::<f64>().sqrt();
        if !(n > 0.0 && n.is_finite()) {
            return None;
        }
        column.iter_mut().for_each(|x| *x /= n);
        *s = 1.0 / n;
    }
    let mut diagonal = [0.0; MAX_UNKNOWNS];
    for k in 0..cols {
        let (done, rest) = a.split_at_mut((k + 1) * rows);
        let column = &mut done[k * rows..];
        let norm = column[k..].iter().map(|x| x * x).sum::<f64>().sqrt();
        if !(norm > 1e-9) {
            return None;
        }
        let alpha = if column[k] > 0.0 { -norm } else { norm };
        // v = x - alpha e_k, stored in place of the column below the diagonal.
        column[k] -= alpha;
        let v_norm2: f64 = column[k..].iter().map(|x| x * x).sum();
        diagonal[k] = alpha;
        if v_norm2 == 0.0 {
            continue;
        }
        let reflect = |target: &mut [f64]| {
            let proj: f64 = column[k..]
                .iter()
                .zip(&target[k..])
                .map(|(v, t)| v * t)
                .sum();
            let f = 2.0 * proj / v_norm2;
            for (t, v) in target[k..].iter_mut().zip(&column[k..]) {
                *t -= f * v;
            }
        };
        for c in 0..cols - k - 1 {
            reflect(&mut rest[c * rows..(c + 1) * rows]);
        }
        reflect(b);
    }
    let mut x = [0.0; MAX_UNKNOWNS];
    for k in (0..cols).rev() {
        let mut acc = b[k];
        for c in k + 1..cols {
            acc -= a[c * rows + k] * x[c];
        }
        x[k] = acc / diagonal[k];
    }
    for (value, s) in x.iter_mut().zip(scale).take(cols) {
        *value *= s;
    }
    x.iter().take(cols).all(|v| v.is_finite()).then_some(x)
}

/// Eigenvalues (ascending) and unit eigenvectors (`vectors[k]` of `values[k]`) of the
/// symmetric 3x3 matrix `m`, by cyclic Jacobi rotations (converged to rounding in a few sweeps):
/// the reference [`least_eigenvector_3x3`] is tested against (the jets' frames used it until
/// 2026-12-24).
#[cfg(test)]
fn symmetric_eigen_3x3(m: &[[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut a = *m;
    // Columns of `v` are the eigenvectors.
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _sweep in 0..16 {
        let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
        let diag = a[0][0] * a[0][0] + a[1][1] * a[1][1] + a[2][2] * a[2][2];
        if off <= 1e-30 * diag || off == 0.0 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let sign = if theta >= 0.0 { 1.0 } else { -1.0 };
            // The smaller root of t^2 + 2 theta t - 1 = 0: the rotation of at most 45 degrees.
            let t = sign / (theta.abs() + (theta * theta + 1.0).sqrt());
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            // A <- J^T A J with J the rotation in the (p, q) plane.
            for row in &mut a {
                let (ap, aq) = (row[p], row[q]);
                row[p] = c * ap - s * aq;
                row[q] = s * ap + c * aq;
            }
            let (row_p, row_q) = (a[p], a[q]);
            for k in 0..3 {
                a[p][k] = c * row_p[k] - s * row_q[k];
                a[q][k] = s * row_p[k] + c * row_q[k];
            }
            for row in &mut v {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let mut order = [0, 1, 2];
    order.sort_by(|&i, &j| a[i][i].total_cmp(&a[j][j]));
    let values = order.map(|i| a[i][i]);
    let vectors = order.map(|i| [v[0][i], v[1][i], v[2][i]]);
    (values, vectors)
}

/// Smallest pivot of the Cholesky factorisation of equilibrated normal equations that
/// [`NormalEquations::solve`] accepts: the square of QR's diagonal `R_kk` on the same columns,
/// so `1e-4` means `|R_kk| >= 1e-2`, far from [`least_squares`]' rank test (`1e-9`) and
/// conditioned well enough that squaring the condition number costs no accuracy that matters
/// (relative error about `1e-16 * cols / pivot`). Systems below it go to [`least_squares`].
pub(super) const MIN_NORMAL_PIVOT: f64 = 1e-4;

/// The normal equations `A^T A x = A^T b` of a least-squares problem with `N` unknowns,
/// accumulated row by row on the stack (no matrix of the rows is kept).
pub(crate) struct NormalEquations<const N: usize> {
    /// `A^T A`, its lower triangle (`gram[r][c]` for `c <= r`; the rest stays 0).
    gram: [[f64; N]; N],
    /// `A^T b`.
    rhs: [f64; N],
}

impl<const N: usize> NormalEquations<N> {
    /// No rows yet (for [`Self::add_row`]).
    #[cfg(test)]
    pub fn new() -> Self {
        Self {
            gram: [[0.0; N]; N],
            rhs: [0.0; N],
        }
    }

    /// The equations of a Gram matrix `A^T A` (its lower triangle: `gram[r][c]` for `c <= r`;
    /// the rest is not read) and `A^T b` accumulated by the caller (the jets sum the points'
    /// power sums, each of which is many entries of the Gram matrix).
    pub fn from_parts(gram: [[f64; N]; N], rhs: [f64; N]) -> Self {
        Self { gram, rhs }
    }

    /// Adds the row `a` of `A` with right-hand side `b` (the plain accumulation, which the
    /// jets' power sums replace: the reference the tests compare them with).
    #[cfg(test)]
    pub fn add_row(&mut self, a: &[f64; N], b: f64) {
        for (r, (gram_row, &ar)) in self.gram.iter_mut().zip(a).enumerate() {
            for (g, &ac) in gram_row[..=r].iter_mut().zip(a) {
                *g += ar * ac;
            }
        }
        for (r, &ar) in self.rhs.iter_mut().zip(a) {
            *r += ar * b;
        }
    }

    /// Whether a column of `A` is zero up to rounding: its norm below `1e-9` of the largest
    /// column's (the rank threshold of [`least_squares`]). Equilibration would scale such a
    /// column of rounding errors to unit norm and fit the heights to it: a point set
    /// symmetric about the frame's axes (no `xy` in any point) got `K` off by a factor of
    /// 1000 that way (a graded torus of the accuracy harness).
    pub fn has_negligible_column(&self) -> bool {
        self.negligible_column().is_some()
    }

    /// The first column of [`Self::has_negligible_column`]'s kind, if any.
    pub fn negligible_column(&self) -> Option<usize> {
        let largest = (0..N).map(|k| self.gram[k][k]).fold(0.0, f64::max);
        (0..N).find(|&k| !(self.gram[k][k] > 1e-18 * largest))
    }

    /// The least-squares solution, from the Cholesky factorisation of the equations after
    /// scaling each column of `A` to unit norm (as [`least_squares`] does); `None` where a
    /// column is zero or not finite, or a pivot is below [`MIN_NORMAL_PIVOT`] (ill conditioned
    /// or rank-deficient: solve those by QR).
    pub fn solve(&self) -> Option<[f64; N]> {
        // The nested solution whose reduced model is the whole one (the same arithmetic).
        self.solve_nested::<N>(|_, _| true).map(|(x, _)| x)
    }
}

impl<const N: usize> NormalEquations<N> {
    /// The least-squares solutions of the model of all `N` columns and of its first `L` ones, from
    /// one root-free Cholesky factorisation `L P L^T` of the equilibrated equations (`L` unit lower
    /// triangular, `P` the pivots): the leading block of the factor is the reduced model's factor,
    /// and with `z = L^-1 D b` and `y = P^-1/2 z` (Cholesky's forward substitution) the explained
    /// sums of squares are `|y[..L]|^2` (reduced) and `|y|^2` (full), so `RSS_reduced - RSS_full =
    /// |y[L..]|^2`. `use_full(extra, explained)` gets that difference and `|y|^2` and says which
    /// model to solve (one back substitution, over `L` or `N` columns). Where a pivot of the extra
    /// columns is below [`MIN_NORMAL_PIVOT`] (their terms are ill-determined by the points) the
    /// reduced model is solved without asking; `None` where one of the leading block's is (or a
    /// column is zero or not finite): solve that one by QR. Returns the chosen model's coefficients
    /// (zero beyond its columns) and its number of columns, `L` or `N`. [`Self::solve`] is this
    /// with `L = N` (unrolling the loops, so that each has constant bounds, gave the same bits and
    /// no measurable gain).
    pub fn solve_nested<const L: usize>(
        &self,
        use_full: impl FnOnce(f64, f64) -> bool,
    ) -> Option<([f64; N], usize)> {
        const { assert!(L <= N) };
        let mut scale = [0.0; N];
        for (k, s) in scale.iter_mut().enumerate() {
            let d = self.gram[k][k];
            if !(d > 0.0 && d.is_finite()) {
                if k < L {
                    return None;
                }
                break;
            }
            *s = 1.0 / d.sqrt();
        }
        // The factorisation `D G D = L P L^T` of the equilibrated equations (`L` unit lower
        // triangular, `P` the diagonal of pivots: Cholesky's factor is `L P^1/2`, and its
        // pivots are these, before their square roots, which are not taken: a square root
        // and a division a column were the factorisation's critical path), the pivots'
        // reciprocals, and the forward substitution `L z = D b` (row `j` of `L` is final once
        // column `j` is factored). Cholesky's `y = P^-1/2 z`.
        let mut factor = [[0.0; N]; N];
        let (mut pivots, mut inverse_pivot) = ([0.0; N], [0.0; N]);
        let mut z = [0.0; N];
        let mut factored = N;
        for j in 0..N {
            let pivot_terms = (&mut pivots, &mut inverse_pivot);
            if !self.factor_column(j, &scale, &mut factor, pivot_terms, &mut z) {
                if j < L {
                    return None;
                }
                factored = j;
                break;
            }
        }
        let size = if factored == N {
            // |y|^2 = sum z^2 / P.
            let explained = |range: std::ops::Range<usize>| -> f64 {
                range.map(|k| z[k] * z[k] * inverse_pivot[k]).sum()
            };
            let (extra, reduced) = (explained(L..N), explained(0..L));
            if use_full(extra, reduced + extra) {
                N
            } else {
                L
            }
        } else {
            L
        };
        // L^T x = P^-1 z over the chosen columns; each sum from the far end, so that the
        // unknown just solved comes last (the substitution's critical path: one term a row).
        let mut x = [0.0; N];
        for i in (0..size).rev() {
            let mut acc = z[i] * inverse_pivot[i];
            for k in (i + 1..size).rev() {
                acc -= factor[k][i] * x[k];
            }
            x[i] = acc;
        }
        for (value, s) in x.iter_mut().zip(scale).take(size) {
            *value *= s;
        }
        x.iter().all(|v| v.is_finite()).then_some((x, size))
    }

    /// Column `j` of the factor of [`Self::solve_nested`] (the pivot and its reciprocal, the
    /// column below the unit diagonal) and `z[j]`; `false` where the pivot is below
    /// [`MIN_NORMAL_PIVOT`].
    fn factor_column(
        &self,
        j: usize,
        scale: &[f64; N],
        factor: &mut [[f64; N]; N],
        (pivots, inverse_pivot): (&mut [f64; N], &mut [f64; N]),
        z: &mut [f64; N],
    ) -> bool {
        // Row j of `L P`: the products every entry of the column needs.
        let mut row_times_pivot = [0.0; N];
        let mut pivot = self.gram[j][j] * scale[j] * scale[j];
        for k in 0..j {
            row_times_pivot[k] = factor[j][k] * pivots[k];
            pivot -= factor[j][k] * row_times_pivot[k];
        }
        if !(pivot >= MIN_NORMAL_PIVOT) {
            return false;
        }
        let inverse = 1.0 / pivot;
        pivots[j] = pivot;
        inverse_pivot[j] = inverse;
        for i in j + 1..N {
            let mut x = self.gram[i][j] * scale[i] * scale[j];
            for (a, b) in factor[i][..j].iter().zip(&row_times_pivot[..j]) {
                x -= a * b;
            }
            factor[i][j] = x * inverse;
        }
        let mut acc = self.rhs[j] * scale[j];
        for k in 0..j {
            acc -= factor[j][k] * z[k];
        }
        z[j] = acc;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Newton's least eigenvalue is the least of `R diag(l) R^T` to rounding for eigenvalues
    /// well apart and close, to half the digits for a double least one (where it may also give
    /// up); none for a matrix that is not positive definite.
    #[test]
    fn newton_finds_the_least_eigenvalue_of_positive_definite_matrices() {
        // A rotation about (1, 1, 1) / sqrt(3) by 1 radian, by Rodrigues' formula.
        let (axis, angle) = ([1.0 / 3f64.sqrt(); 3], 1.0f64);
        let skew = [
            [0.0, -axis[2], axis[1]],
            [axis[2], 0.0, -axis[0]],
            [-axis[1], axis[0], 0.0],
        ];
        let rotation: [[f64; 3]; 3] = std::array::from_fn(|i| {
            std::array::from_fn(|j| {
                let skew2: f64 = (0..3).map(|m| skew[i][m] * skew[m][j]).sum();
                (i == j) as u8 as f64 + angle.sin() * skew[i][j] + (1.0 - angle.cos()) * skew2
            })
        });
        for l in [
            [1e-6, 1.0, 2.0],
            [0.3, 0.31, 5.0],
            [0.6, 0.8, 1.0],
            [0.25, 0.25, 1.0],
        ] {
            let m: [[f64; 3]; 3] = std::array::from_fn(|i| {
                std::array::from_fn(|j| {
                    (0..3).map(|k| rotation[i][k] * l[k] * rotation[j][k]).sum()
                })
            });
            // A double root: linear convergence, half the digits (as the trigonometric form).
            let tolerance = if l[0] == l[1] { 1e-7 } else { 1e-13 };
            match least_eigenvalue_by_newton(&m) {
                Some(t) => assert!((t - l[0]).abs() < tolerance * l[2], "{l:?}: {t}"),
                None => assert_eq!(l[0], l[1], "{l:?}: only a double root may give up"),
            }
            let v = least_eigenvector_3x3(&m).unwrap();
            let mv: [f64; 3] = std::array::from_fn(|r| dot(&m[r], &v));
            let residual = (0..3)
                .map(|k| (mv[k] - l[0] * v[k]).abs())
                .fold(0.0, f64::max);
            assert!(residual < 1e-7 * l[2], "{l:?}: {residual}");
        }
        let indefinite = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 2.0]];
        assert_eq!(least_eigenvalue_by_newton(&indefinite), None);
    }

    #[test]
    fn eigen_2x2_and_3x3() {
        let (l1, l2, v) = symmetric_eigen_2x2(2.0, 1.0, 2.0);
        assert!((l1 - 3.0).abs() < 1e-15 && (l2 - 1.0).abs() < 1e-15);
        assert!((v[0] - v[1]).abs() < 1e-15);
        let m = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.25], [0.5, 0.25, 1.0]];
        let (values, vectors) = symmetric_eigen_3x3(&m);
        assert!(values[0] <= values[1] && values[1] <= values[2]);
        for (l, v) in values.iter().zip(&vectors) {
            let mv: [f64; 3] = std::array::from_fn(|r| dot(&m[r], v));
            for k in 0..3 {
                assert!((mv[k] - l * v[k]).abs() < 1e-12, "{mv:?} vs {l} {v:?}");
            }
            assert!((dot(v, v) - 1.0).abs() < 1e-12);
        }
        // The closed form gives Jacobi's least eigenvector (up to sign), also for a flat,
        // isotropic point cloud's covariance (the jets' usual case: a double largest eigenvalue).
        for m in [m, [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1e-6]]] {
            let (_, vectors) = symmetric_eigen_3x3(&m);
            let least = least_eigenvector_3x3(&m).unwrap();
            assert!(
                (dot(&least, &vectors[0]).abs() - 1.0).abs() < 1e-12,
                "{least:?}"
            );
        }
        // Isotropic: no least direction. A double least eigenvalue (rank 1, collinear points):
        // a vector of its eigenspace (the null space here), to the cubic's accuracy there.
        assert!(
            least_eigenvector_3x3(&[[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]]).is_none()
        );
        let rank_one = [[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 0.0]];
        let v = least_eigenvector_3x3(&rank_one).unwrap();
        assert!((dot(&v, &v) - 1.0).abs() < 1e-12, "{v:?}");
        assert!(
            rank_one.iter().all(|row| dot(row, &v).abs() < 1e-7),
            "{v:?}"
        );
    }

    /// One factorisation gives both nested models: each solution is the plain solve of its
    /// columns, and the explained sums of squares give the residuals computed point by point.
    #[test]
    fn nested_solutions_match_separate_fits() {
        let rows: Vec<([f64; 4], f64)> = (0..11)
            .map(|i| {
                let x = -1.0 + 0.2 * i as f64;
                let m = [1.0, x, x * x, x * x * x];
                (
                    m,
                    0.5 - x + 0.25 * x * x + 0.1 * x * x * x + 0.01 * (i as f64 * 1.7).sin(),
                )
            })
            .collect();
        let (mut full, mut reduced) = (NormalEquations::<4>::new(), NormalEquations::<2>::new());
        for (m, b) in &rows {
            full.add_row(m, *b);
            reduced.add_row(&[m[0], m[1]], *b);
        }
        let rss = |x: &[f64]| -> f64 {
            rows.iter()
                .map(|(m, b)| {
                    let fitted: f64 = m.iter().zip(x).map(|(a, c)| a * c).sum();
                    (b - fitted) * (b - fitted)
                })
                .sum()
        };
        let bb: f64 = rows.iter().map(|(_, b)| b * b).sum();
        let (want_full, want_reduced) = (full.solve().unwrap(), reduced.solve().unwrap());
        let mut seen = None;
        let got = full
            .solve_nested::<2>(|extra, explained| {
                seen = Some((extra, explained));
                true
            })
            .unwrap();
        assert_eq!(got.1, 4);
        for (g, w) in got.0.iter().zip(&want_full) {
            assert!((g - w).abs() < 1e-12, "{g} vs {w}");
        }
        let (extra, explained) = seen.unwrap();
        let (rss_full, rss_reduced) = (rss(&want_full), rss(&want_reduced));
        assert!((bb - explained - rss_full).abs() < 1e-12 * bb);
        assert!((extra - (rss_reduced - rss_full)).abs() < 1e-12 * bb);
        let got = full.solve_nested::<2>(|_, _| false).unwrap();
        assert_eq!(got.1, 2);
        for (g, w) in got.0.iter().zip(&want_reduced) {
            assert!((g - w).abs() < 1e-12, "{g} vs {w}");
        }
        assert_eq!(got.0[2..], [0.0, 0.0]);
        // An extra column repeating a leading one: the reduced model, unasked; a leading
        // column repeated: no solution (QR's case).
        let mut repeated = NormalEquations::<3>::new();
        for (m, b) in &rows {
            repeated.add_row(&[m[0], m[1], m[1]], *b);
        }
        let got = repeated
            .solve_nested::<2>(|_, _| panic!("not asked"))
            .unwrap();
        assert_eq!(got.1, 2);
        assert!(repeated.solve_nested::<3>(|_, _| true).is_none());
    }

    #[test]
    fn least_squares_recovers_a_quadric() {
        // z = 1 + 2x - y + 0.5 x^2 + 3 xy - 2 y^2 at 12 points: exact recovery.
        let coefficients = [1.0, 2.0, -1.0, 0.5, 3.0, -2.0];
        let points: Vec<(f64, f64)> = (0..12)
            .map(|i| {
                let t = i as f64 * 0.7;
                (t.cos() * (1.0 + 0.1 * i as f64), t.sin() * 0.8)
            })
            .collect();
        let rows = points.len();
        let mut a = vec![0.0; rows * 6];
        let mut b = vec![0.0; rows];
        for (r, &(x, y)) in points.iter().enumerate() {
            let monomials = [1.0, x, y, x * x, x * y, y * y];
            for (c, m) in monomials.iter().enumerate() {
                a[c * rows + r] = *m;
            }
            b[r] = monomials
                .iter()
                .zip(&coefficients)
                .map(|(m, c)| m * c)
                .sum();
        }
        let mut normal = NormalEquations::<6>::new();
        for r in 0..rows {
            normal.add_row(&std::array::from_fn(|c| a[c * rows + r]), b[r]);
        }
        let by_cholesky = normal.solve().unwrap();
        let x = least_squares(&mut a, &mut b, rows, 6).unwrap();
        for ((got, want), cholesky) in x.iter().zip(&coefficients).zip(by_cholesky) {
            assert!((got - want).abs() < 1e-12, "{got} vs {want}");
            assert!((cholesky - want).abs() < 1e-12, "{cholesky} vs {want}");
        }
        // A repeated column: the normal equations decline (QR then says no solution).
        let mut repeated = NormalEquations::<2>::new();
        repeated.add_row(&[1.0, 1.0], 1.0);
        repeated.add_row(&[2.0, 2.0], 1.0);
        assert!(repeated.solve().is_none());
        assert!(!repeated.has_negligible_column() && !normal.has_negligible_column());
        // A column of rounding errors is negligible (equilibrated, it would be fitted).
        let mut rounding = NormalEquations::<2>::new();
        rounding.add_row(&[1.0, 1e-17], 1.0);
        rounding.add_row(&[1.0, -2e-17], 2.0);
        assert!(rounding.has_negligible_column());
        // Too few rows, or a repeated column: no solution.
        assert!(least_squares(&mut [1.0; 6], &mut [1.0; 2], 2, 3).is_none());
        assert!(least_squares(&mut [1.0, 2.0, 1.0, 2.0], &mut [1.0; 2], 2, 2).is_none());
    }
}

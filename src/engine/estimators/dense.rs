//! Small dense linear algebra for the estimators, on the stack: the eigen-decomposition of a
//! symmetric 2x2 tensor in a tangent basis, of a symmetric 3x3 matrix (Jacobi rotations), and
//! least squares by Householder QR with equilibrated columns (the jet's Vandermonde systems,
//! at most [`MAX_UNKNOWNS`] unknowns). Small enough that faer's heap matrices would cost more
//! than the arithmetic.

use crate::engine::vector::dot;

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

/// Eigenvalues (ascending) and unit eigenvectors (`vectors[k]` of `values[k]`) of the
/// symmetric 3x3 matrix `m`, by cyclic Jacobi rotations (converged to rounding in a few sweeps).
pub(crate) fn symmetric_eigen_3x3(m: &[[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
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

#[cfg(test)]
mod tests {
    use super::*;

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
        let x = least_squares(&mut a, &mut b, rows, 6).unwrap();
        for (got, want) in x.iter().zip(&coefficients) {
            assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        }
        // Too few rows, or a repeated column: no solution.
        assert!(least_squares(&mut [1.0; 6], &mut [1.0; 2], 2, 3).is_none());
        assert!(least_squares(&mut [1.0, 2.0, 1.0, 2.0], &mut [1.0; 2], 2, 2).is_none());
    }
}

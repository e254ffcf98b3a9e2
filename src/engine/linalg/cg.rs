//! Jacobi-preconditioned conjugate gradients for symmetric positive definite systems too large
//! to factor.
//!
//! The implicit flows on tetrahedralised volumes solve `(M + dt L) x = b` with `#V` in the
//! millions on a 3D stencil, where a sparse Cholesky factor fills in like `#V^(4/3)` (a 128^3
//! volume would need tens of GB); but `M + dt L` is well conditioned for the flows' time steps
//! (`kappa ~ 1 + 12 dt / h^2` on a regular grid), so a few dozen CG iterations reach 1e-8.
//!
//! Every column of the right-hand side runs its own CG (own step lengths), in lockstep so that
//! one pass over the matrix serves all columns. Dot products are summed over fixed chunks in a
//! fixed order, so results are bit-identical whatever the thread count.

use rayon::prelude::*;

use super::SolveError;
use crate::engine::operators::laplacian::CsrMatrix;

/// Options of [`conjugate_gradient`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CgParams {
    /// Stop when every column's residual is at most this times its right-hand side's norm.
    pub tolerance: f64,
    /// Give up (with [`SolveError::NotConverged`]) after this many iterations.
    pub max_iterations: usize,
}

impl Default for CgParams {
    fn default() -> Self {
        Self {
            tolerance: 1e-8,
            max_iterations: 1000,
        }
    }
}

/// What a solve took.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CgReport {
    pub iterations: usize,
    /// The largest final `|r| / |b|` over the columns.
    pub relative_residual: f64,
}

/// Rows per parallel chunk of the vector passes (fixed: it fixes the order of the sums).
pub(super) const ROWS: usize = 4096;

/// Solves `A x = b` for the `width` columns of `b` (`dimension x width`, row-major); `x` holds
/// the initial guess and receives the solution. `A` must be symmetric positive definite with a
/// positive diagonal (the Jacobi preconditioner).
pub fn conjugate_gradient(
    a: &CsrMatrix,
    b: &[f64],
    x: &mut [f64],
    width: usize,
    params: &CgParams,
) -> Result<CgReport, SolveError> {
    let n = a.dimension();
    let inverse_diagonal = inverse_diagonal(a, true)?;
    let (mut r, b_norm) = initial_residual(a, b, x, width);
    let mut z = vec![0.0; n * width];
    let (mut rz, mut rr) = update(
        &inverse_diagonal,
        &mut [],
        &mut r,
        &[],
        &[],
        &mut z,
        &[],
        width,
    );
    let mut p = z.clone();
    let mut q = vec![0.0; n * width];
    let mut iterations = 0;
    loop {
        let relative = rr
            .iter()
            .zip(&b_norm)
            .map(|(rr, bn)| if *bn > 0.0 { rr.sqrt() / bn } else { rr.sqrt() })
            .fold(0.0, f64::max);
        if relative <= params.tolerance {
            return Ok(CgReport {
                iterations,
                relative_residual: relative,
            });
        }
        if iterations == params.max_iterations || !relative.is_finite() {
            return Err(SolveError::NotConverged {
                iterations,
                relative_residual: relative,
            });
        }
        iterations += 1;
        let pq = multiply_dot(a, &p, &p, width, &mut q);
        if let Some(column) = (0..width).find(|&k| rz[k] != 0.0 && !(pq[k] > 0.0)) {
            // p^T A p <= 0 with p != 0: A is not positive definite.
            return Err(SolveError::NotPositiveDefinite {
                pivot: column,
                dimension: n,
            });
        }
        let alpha: Vec<f64> = (0..width)
            .map(|k| if rz[k] != 0.0 { rz[k] / pq[k] } else { 0.0 })
            .collect();
        let (rz_next, rr_next) =
            update(&inverse_diagonal, x, &mut r, &p, &q, &mut z, &alpha, width);
        let beta: Vec<f64> = (0..width)
            .map(|k| {
                if rz[k] != 0.0 {
                    rz_next[k] / rz[k]
                } else {
                    0.0
                }
            })
            .collect();
        p.par_chunks_mut(ROWS * width)
            .zip(z.par_chunks(ROWS * width))
            .for_each(|(p, z)| {
                for (p, z) in p.chunks_exact_mut(width).zip(z.chunks_exact(width)) {
                    for k in 0..width {
                        p[k] = z[k] + beta[k] * p[k];
                    }
                }
            });
        (rz, rr) = (rz_next, rr_next);
    }
}

/// The residual `b - A x` of the initial guess and the columns' norms `|b|`, after checking the
/// shapes (`dimension x width`, row-major).
pub(super) fn initial_residual(
    a: &CsrMatrix,
    b: &[f64],
    x: &[f64],
    width: usize,
) -> (Vec<f64>, Vec<f64>) {
    let n = a.dimension();
    assert_eq!(b.len(), n * width, "right-hand side shape");
    assert_eq!(x.len(), n * width, "solution shape");
    let mut r = vec![0.0; n * width];
    multiply_dot(a, x, x, width, &mut r);
    r.par_iter_mut().zip(b).for_each(|(r, b)| *r = b - *r);
    let b_norm = column_dots(b, b, width).iter().map(|s| s.sqrt()).collect();
    (r, b_norm)
}

/// The Jacobi preconditioner `1 / A_rr`. Every diagonal entry must be non-zero and, with
/// `positive`, positive (a symmetric positive definite matrix has a positive diagonal).
pub(super) fn inverse_diagonal(a: &CsrMatrix, positive: bool) -> Result<Vec<f64>, SolveError> {
    let n = a.dimension();
    let inverse: Vec<f64> = (0..n).into_par_iter().map(|r| 1.0 / a.get(r, r)).collect();
    match inverse
        .iter()
        .position(|d| !(d.is_finite() && (*d > 0.0 || (!positive && *d != 0.0))))
    {
        Some(row) if positive => Err(SolveError::NotPositiveDefinite {
            pivot: row,
            dimension: n,
        }),
        Some(row) => Err(SolveError::Singular {
            step: row,
            dimension: n,
        }),
        None => Ok(inverse),
    }
}

/// Sums per-chunk column sums in chunk order (deterministic whatever the thread count).
fn total(partial: Vec<Vec<f64>>, width: usize) -> Vec<f64> {
    let mut total = vec![0.0; width];
    for s in partial {
        for (t, s) in total.iter_mut().zip(s) {
            *t += s;
        }
    }
    total
}

/// `out = A x` for `width` columns; returns the column dot products `y . (A x)`. The common
/// widths (1 to 4: scalar fields, vector fields, colours) get a fixed-width loop; any other
/// width the same sums over rows of `width` entries, below.
pub(super) fn multiply_dot(
    a: &CsrMatrix,
    x: &[f64],
    y: &[f64],
    width: usize,
    out: &mut [f64],
) -> Vec<f64> {
    match width {
        1 => return multiply_dot_fixed::<1>(a, x, y, out),
        2 => return multiply_dot_fixed::<2>(a, x, y, out),
        3 => return multiply_dot_fixed::<3>(a, x, y, out),
        4 => return multiply_dot_fixed::<4>(a, x, y, out),
        _ => {}
    }
    let partial = out
        .par_chunks_mut(ROWS * width)
        .enumerate()
        .map(|(chunk, piece)| {
            let mut dot = vec![0.0; width];
            for (local, acc) in piece.chunks_exact_mut(width).enumerate() {
                let row = chunk * ROWS + local;
                let (cols, vals) = a.row(row);
                acc.fill(0.0);
                for (&c, &v) in cols.iter().zip(vals) {
                    let xc = &x[c as usize * width..(c as usize + 1) * width];
                    for k in 0..width {
                        acc[k] += v * xc[k];
                    }
                }
                let yr = &y[row * width..(row + 1) * width];
                for k in 0..width {
                    dot[k] += yr[k] * acc[k];
                }
            }
            dot
        })
        .collect();
    total(partial, width)
}

fn multiply_dot_fixed<const W: usize>(
    a: &CsrMatrix,
    x: &[f64],
    y: &[f64],
    out: &mut [f64],
) -> Vec<f64> {
    let (x, _) = x.as_chunks::<W>();
    let (y, _) = y.as_chunks::<W>();
    let (out, _) = out.as_chunks_mut::<W>();
    let partial = out
        .par_chunks_mut(ROWS)
        .enumerate()
        .map(|(chunk, piece)| {
            let mut dot = [0.0; W];
            for (local, acc) in piece.iter_mut().enumerate() {
                let row = chunk * ROWS + local;
                let (cols, vals) = a.row(row);
                let mut sum = [0.0; W];
                for (&c, &v) in cols.iter().zip(vals) {
                    let xc = &x[c as usize];
                    for k in 0..W {
                        sum[k] += v * xc[k];
                    }
                }
                *acc = sum;
                for k in 0..W {
                    dot[k] += y[row][k] * sum[k];
                }
            }
            dot.to_vec()
        })
        .collect();
    total(partial, W)
}

/// One pass: `x += alpha p` and `r -= alpha q` (skipped when `alpha` is empty), `z = D^-1 r`;
/// returns the column dot products `r . z` and `r . r`.
#[allow(clippy::too_many_arguments)]
fn update(
    inverse_diagonal: &[f64],
    x: &mut [f64],
    r: &mut [f64],
    p: &[f64],
    q: &[f64],
    z: &mut [f64],
    alpha: &[f64],
    width: usize,
) -> (Vec<f64>, Vec<f64>) {
    let step = !alpha.is_empty();
    let chunk = ROWS * width;
    let partial: Vec<(Vec<f64>, Vec<f64>)> = r
        .par_chunks_mut(chunk)
        .zip(z.par_chunks_mut(chunk))
        .enumerate()
        .map(|(c, (r, z))| {
            let (mut rz, mut rr) = (vec![0.0; width], vec![0.0; width]);
            let base = c * chunk;
            for (local, (r, z)) in r
                .chunks_exact_mut(width)
                .zip(z.chunks_exact_mut(width))
                .enumerate()
            {
                let at = base + local * width;
                let d = inverse_diagonal[c * ROWS + local];
                for k in 0..width {
                    if step {
                        r[k] -= alpha[k] * q[at + k];
                    }
                    z[k] = d * r[k];
                    rz[k] += r[k] * z[k];
                    rr[k] += r[k] * r[k];
                }
            }
            (rz, rr)
        })
        .collect();
    if step {
        x.par_chunks_mut(chunk)
            .zip(p.par_chunks(chunk))
            .for_each(|(x, p)| {
                for (x, p) in x.chunks_exact_mut(width).zip(p.chunks_exact(width)) {
                    for k in 0..width {
                        x[k] += alpha[k] * p[k];
                    }
                }
            });
    }
    let (rz, rr): (Vec<_>, Vec<_>) = partial.into_iter().unzip();
    (total(rz, width), total(rr, width))
}

/// Per-column dot products, summed over fixed row chunks in order (deterministic).
pub(super) fn column_dots(u: &[f64], v: &[f64], width: usize) -> Vec<f64> {
    let partial: Vec<Vec<f64>> = u
        .par_chunks(ROWS * width)
        .zip(v.par_chunks(ROWS * width))
        .map(|(u, v)| {
            let mut s = vec![0.0; width];
            for (u, v) in u.chunks_exact(width).zip(v.chunks_exact(width)) {
                for k in 0..width {
                    s[k] += u[k] * v[k];
                }
            }
            s
        })
        .collect();
    total(partial, width)
}

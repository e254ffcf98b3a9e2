//! Jacobi-preconditioned BiCGSTAB (van der Vorst 1992) for the non-symmetric systems of the
//! anisotropic mesh flow on meshes too large to factor quickly.
//!
//! The anisotropic step's matrix `M + dt W L` (plus the feature-curve rows) is not symmetric,
//! but its rows are diagonally dominant or nearly so: a row with weight `w_i >= 0` has diagonal
//! `M_ii + dt w_i L_ii` against off-diagonal magnitudes summing to `dt w_i L_ii` (non-obtuse
//! rings), and negative weights are clamped so that `M_ii + dt w_i L_ii >= M_ii / 2`
//! (`smoothing::limit_inverse_diffusion`). For such matrices the Jacobi-preconditioned
//! iteration converges in a few dozen steps for the flows' time steps, where a sparse LU of a
//! million-vertex mesh takes tens of seconds.
//!
//! Like [`super::cg`]: every column of the right-hand side runs its own recurrence in lockstep
//! (one pass over the matrix per product serves all columns), a column stops changing once it
//! has converged, and every dot product is summed over fixed chunks in a fixed order, so the
//! result is bit-identical whatever the thread count. A breakdown (a vanishing `rho` or
//! `omega`) is reported as [`SolveError::NotConverged`]; the caller falls back to a direct solve.

use rayon::prelude::*;

use super::SolveError;
use super::cg::{
    CgParams, CgReport, ROWS, column_dots, initial_residual, inverse_diagonal, multiply_dot,
};
use crate::engine::operators::laplacian::CsrMatrix;

/// Solves `A x = b` for the `width` columns of `b` (`dimension x width`, row-major); `x` holds
/// the initial guess and receives the solution. `A` must be square with a non-zero diagonal
/// (the preconditioner). Stops when every column's residual is at most `params.tolerance`
/// times its right-hand side's norm.
pub fn bicgstab(
    a: &CsrMatrix,
    b: &[f64],
    x: &mut [f64],
    width: usize,
    params: &CgParams,
) -> Result<CgReport, SolveError> {
    let n = a.dimension();
    let inverse_diagonal = inverse_diagonal(a, false)?;
    let (mut r, b_norm) = initial_residual(a, b, x, width);
    // The shadow residual: the initial residual, as usual.
    let shadow = r.clone();
    let mut rho = vec![1.0; width];
    let mut alpha = vec![1.0; width];
    let mut omega = vec![1.0; width];
    let mut p = vec![0.0; n * width];
    let mut v = vec![0.0; n * width];
    let mut y = vec![0.0; n * width];
    let mut s = vec![0.0; n * width];
    let mut z = vec![0.0; n * width];
    let mut t = vec![0.0; n * width];
    let mut rr = column_dots(&r, &r, width);
    let mut iterations = 0;
    loop {
        let relative: Vec<f64> = rr
            .iter()
            .zip(&b_norm)
            .map(|(rr, bn)| if *bn > 0.0 { rr.sqrt() / bn } else { rr.sqrt() })
            .collect();
        let worst = relative.iter().copied().fold(0.0, f64::max);
        if worst <= params.tolerance {
            return Ok(CgReport {
                iterations,
                relative_residual: worst,
            });
        }
        let not_converged = SolveError::NotConverged {
            iterations,
            relative_residual: worst,
        };
        if iterations == params.max_iterations || !worst.is_finite() {
            return Err(not_converged);
        }
        iterations += 1;
        // Columns still iterating; the others keep their solution and residual.
        let active: Vec<bool> = relative.iter().map(|&e| e > params.tolerance).collect();
        let rho_next = column_dots(&shadow, &r, width);
        let mut beta = vec![0.0; width];
        for k in 0..width {
            if !active[k] {
                continue;
            }
            if rho_next[k] == 0.0 || omega[k] == 0.0 {
                return Err(not_converged);
            }
            beta[k] = (rho_next[k] / rho[k]) * (alpha[k] / omega[k]);
        }
        rho = rho_next;
        // p = r + beta (p - omega v); y = D^-1 p.
        rows_mut(&mut p, &mut y, width, |row, p, y| {
            for k in 0..width {
                let at = row * width + k;
                p[k] = r[at] + beta[k] * (p[k] - omega[k] * v[at]);
                y[k] = inverse_diagonal[row] * p[k];
            }
        });
        let shadow_v = {
            multiply_dot(a, &y, &y, width, &mut v);
            column_dots(&shadow, &v, width)
        };
        for k in 0..width {
            if !active[k] {
                alpha[k] = 0.0;
                continue;
            }
            if shadow_v[k] == 0.0 || !shadow_v[k].is_finite() {
                return Err(not_converged);
            }
            alpha[k] = rho[k] / shadow_v[k];
        }
        // s = r - alpha v; z = D^-1 s.
        rows_mut(&mut s, &mut z, width, |row, s, z| {
            for k in 0..width {
                let at = row * width + k;
                s[k] = r[at] - alpha[k] * v[at];
                z[k] = inverse_diagonal[row] * s[k];
            }
        });
        multiply_dot(a, &z, &z, width, &mut t);
        let ts = column_dots(&t, &s, width);
        let tt = column_dots(&t, &t, width);
        for k in 0..width {
            // tt = 0 means s = 0 already (A is non-singular): the half step solved the column.
            omega[k] = if active[k] && tt[k] > 0.0 {
                ts[k] / tt[k]
            } else {
                0.0
            };
        }
        // x += alpha y + omega z; r = s - omega t (inactive columns: alpha = omega = 0, and
        // their residual stays what it was).
        rows_mut(x, &mut r, width, |row, x, r| {
            for k in 0..width {
                let at = row * width + k;
                if active[k] {
                    x[k] += alpha[k] * y[at] + omega[k] * z[at];
                    r[k] = s[at] - omega[k] * t[at];
                }
            }
        });
        // A column whose omega vanished with a non-zero s broke down; one that converged in
        // the half step has s = 0 and is done.
        let ss = column_dots(&s, &s, width);
        for k in 0..width {
            if active[k] && omega[k] == 0.0 && ss[k] > 0.0 {
                return Err(not_converged);
            }
        }
        rr = column_dots(&r, &r, width);
    }
}

/// Runs `f(row, u_row, w_row)` over the rows of two `dimension x width` arrays, in parallel
/// chunks of [`ROWS`] rows.
fn rows_mut(
    u: &mut [f64],
    w: &mut [f64],
    width: usize,
    f: impl Fn(usize, &mut [f64], &mut [f64]) + Sync,
) {
    u.par_chunks_mut(ROWS * width)
        .zip(w.par_chunks_mut(ROWS * width))
        .enumerate()
        .for_each(|(chunk, (u, w))| {
            for (local, (u, w)) in u
                .chunks_exact_mut(width)
                .zip(w.chunks_exact_mut(width))
                .enumerate()
            {
                f(chunk * ROWS + local, u, w);
            }
        });
}

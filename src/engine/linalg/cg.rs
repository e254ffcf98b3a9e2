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

const ROWS: usize = 4096;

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
    assert_eq!(b.len(), n * width, "right-hand side shape");
    assert_eq!(x.len(), n * width, "solution shape");
    let inverse_diagonal: Vec<f64> = (0..n).into_par_iter().map(|r| 1.0 / a.get(r, r)).collect();
    if let Some(row) = inverse_diagonal
        .iter()
        .position(|d| !(*d > 0.0 && d.is_finite()))
    {
        return Err(SolveError::NotPositiveDefinite {
            pivot: row,
            dimension: n,
        });
    }
    let mut r = vec![0.0; n * width];
    multiply_dot(a, x, x, width, &mut r);
    r.par_iter_mut().zip(b).for_each(|(r, b)| *r = b - *r);
    let b_norm: Vec<f64> = column_dots(b, b, width).iter().map(|s| s.sqrt()).collect();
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
/// widths (1 to 4: scalar fields, vector fields, colours) get a fixed-width loop.
fn multiply_dot(a: &CsrMatrix, x: &[f64], y: &[f64], width: usize, out: &mut [f64]) -> Vec<f64> {
    match width {
        1 => multiply_dot_fixed::<1>(a, x, y, out),
        2 => multiply_dot_fixed::<2>(a, x, y, out),
        3 => multiply_dot_fixed::<3>(a, x, y, out),
        4 => multiply_dot_fixed::<4>(a, x, y, out),
        _ => multiply_dot_rows(a, x, y, width, out),
    }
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

fn multiply_dot_rows(
    a: &CsrMatrix,
    x: &[f64],
    y: &[f64],
    width: usize,
    out: &mut [f64],
) -> Vec<f64> {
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
fn column_dots(u: &[f64], v: &[f64], width: usize) -> Vec<f64> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::mesh::Topology;
    use crate::engine::operators::laplacian::{cotan_laplacian, vertex_areas};
    use crate::engine::operators::ring::RingParams;
    use crate::engine::shapes::{SplitMix64, octahedron_sphere};

    #[test]
    fn agrees_with_cholesky_and_reports_failures() {
        let mesh = octahedron_sphere(3);
        let topology = Topology::new(&mesh);
        let params = RingParams::default();
        let mut a = cotan_laplacian(&mesh, &topology, &params);
        let areas = vertex_areas(&mesh, &topology, &params);
        for r in 0..a.dimension() {
            let (start, end) = (a.row_offsets[r], a.row_offsets[r + 1]);
            for k in start..end {
                a.values[k] *= 0.05;
                if a.columns[k] as usize == r {
                    a.values[k] += areas[r];
                }
            }
        }
        let mut rng = SplitMix64::new(3);
        let b: Vec<f64> = (0..a.dimension() * 2).map(|_| rng.symmetric(1.0)).collect();
        let mut direct = b.clone();
        let solver = super::super::SymmetricSolver::new(&a).unwrap();
        solver
            .factor(&a.values)
            .unwrap()
            .solve_rows(&mut direct, 2)
            .unwrap();
        let mut x = vec![0.0; b.len()];
        let report = conjugate_gradient(&a, &b, &mut x, 2, &CgParams::default()).unwrap();
        assert!(report.iterations > 0 && report.relative_residual <= 1e-8);
        let error = x
            .iter()
            .zip(&direct)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let size = direct.iter().map(|v| v.abs()).fold(0.0, f64::max);
        assert!(error < 1e-6 * size, "{error} vs {size}");
        // A zero right-hand side converges at once to zero.
        let mut zero = vec![0.0; b.len()];
        let report =
            conjugate_gradient(&a, &vec![0.0; b.len()], &mut zero, 2, &CgParams::default());
        assert_eq!(report.map(|r| r.iterations), Ok(0));
        assert!(zero.iter().all(|&v| v == 0.0));
        // Too few iterations: a typed error, x stays finite.
        let tight = CgParams {
            tolerance: 1e-14,
            max_iterations: 2,
        };
        let mut y = vec![0.0; b.len()];
        assert!(matches!(
            conjugate_gradient(&a, &b, &mut y, 2, &tight),
            Err(SolveError::NotConverged { iterations: 2, .. })
        ));
        // An indefinite matrix is reported.
        let mut negative = a.clone();
        negative.values.iter_mut().for_each(|v| *v = -*v);
        let mut w = vec![0.0; b.len()];
        assert!(matches!(
            conjugate_gradient(&negative, &b, &mut w, 2, &CgParams::default()),
            Err(SolveError::NotPositiveDefinite { .. })
        ));
    }
}

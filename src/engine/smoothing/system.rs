//! The linear system of one backward-Euler step and its solve.
//!
//! For speeds `s_i` (1 for implicit fairing, the anisotropic weights `w_i` otherwise) the step
//! solves `(M + dt S L) x' = M x`. Fixed vertices `F` keep `x'_j = x_j`: their rows become
//! identity rows and their columns move to the right-hand side,
//! `rhs_i = M_ii x_i - dt s_i sum_{j in F} L_ij x_j`, which keeps the implicit system symmetric
//! positive definite (Cholesky) and the anisotropic one square and well posed (LU).

use rayon::prelude::*;

use crate::engine::linalg::{GeneralSolver, SolveError, SymmetricSolver};
use crate::engine::operators::laplacian::CsrMatrix;
use crate::engine::parallel::{VERTEX_CHUNK, split_rows_mut};

use super::SmoothMethod;
use super::feature_curves::CurveRow;

/// The symbolic factorisations for one topology, made once and reused by every step.
#[derive(Debug)]
pub struct FlowSolver {
    symmetric: SymmetricSolver,
    /// Only for the anisotropic method.
    general: Option<GeneralSolver>,
}

impl FlowSolver {
    /// Analyses the Laplacian pattern for `method`.
    pub fn new(pattern: &CsrMatrix, method: SmoothMethod) -> Result<Self, SolveError> {
        Ok(Self {
            symmetric: SymmetricSolver::new(pattern)?,
            general: match method {
                SmoothMethod::Implicit => None,
                SmoothMethod::Anisotropic => Some(GeneralSolver::new(pattern)?),
            },
        })
    }

    /// One isotropic step of length `dt` applied to `positions` in place, without changing the
    /// operators: the pre-mollification of the anisotropic weights.
    pub fn mollify(
        &self,
        laplacian: &CsrMatrix,
        areas: &[f64],
        fixed: &[bool],
        dt: f64,
        positions: &mut [[f64; 3]],
    ) -> Result<(), SolveError> {
        StepSystem {
            solver: self,
            laplacian,
            areas,
            fixed,
            speeds: None,
            curves: None,
        }
        .solve(dt, positions)
    }
}

/// One step's operators, frozen while the step (and its sub-steps) run: `speeds` are the
/// per-vertex `s_i` (None: all 1, the symmetric system); `curves` replace the rows of chain
/// vertices by their polyline flow ([`CurveRow`]; not symmetric, like the speeds).
pub struct StepSystem<'a> {
    pub solver: &'a FlowSolver,
    pub laplacian: &'a CsrMatrix,
    pub areas: &'a [f64],
    pub fixed: &'a [bool],
    pub speeds: Option<&'a [f64]>,
    pub curves: Option<&'a [Option<CurveRow>]>,
}

impl StepSystem<'_> {
    /// Solves one step of `dt` in place: `positions` holds `x` on entry and `x'` on return.
    pub fn solve(&self, dt: f64, positions: &mut [[f64; 3]]) -> Result<(), SolveError> {
        let StepSystem {
            solver,
            laplacian,
            areas,
            fixed,
            speeds,
            curves,
        } = *self;
        let n = laplacian.dimension();
        let mut values = vec![0.0; laplacian.values.len()];
        let mut rhs = vec![[0.0; 3]; n];
        let x = &*positions;
        let rows = split_rows_mut(&mut values, &laplacian.row_offsets, VERTEX_CHUNK);
        rows.into_par_iter()
            .zip(rhs.par_chunks_mut(VERTEX_CHUNK))
            .for_each(|((first, piece), rhs)| {
                let mut at = 0;
                for (local, rhs_i) in rhs.iter_mut().enumerate() {
                    let i = first + local;
                    let (columns, l) = laplacian.row(i);
                    let row = &mut piece[at..at + columns.len()];
                    at += columns.len();
                    if fixed[i] {
                        for (value, &j) in row.iter_mut().zip(columns) {
                            *value = if j as usize == i { 1.0 } else { 0.0 };
                        }
                        *rhs_i = x[i];
                        continue;
                    }
                    if let Some(curve) = curves.and_then(|c| c[i].as_ref()) {
                        curve_row(i, curve, columns, row, rhs_i, x, fixed, dt);
                        continue;
                    }
                    let s = speeds.map_or(1.0, |s| s[i]);
                    *rhs_i = x[i].map(|c| areas[i] * c);
                    for ((value, &j), &l_ij) in row.iter_mut().zip(columns).zip(l) {
                        let j = j as usize;
                        let a = dt * s * l_ij;
                        if j == i {
                            *value = areas[i] + a;
                        } else if fixed[j] {
                            *value = 0.0;
                            for k in 0..3 {
                                rhs_i[k] -= a * x[j][k];
                            }
                        } else {
                            *value = a;
                        }
                    }
                }
            });
        let symmetric = speeds.is_none() && curves.is_none();
        match (symmetric, &solver.general) {
            (true, _) => solver.symmetric.factor(&values)?.solve(&mut rhs)?,
            (false, Some(general)) => general.factor(&values)?.solve(&mut rhs)?,
            (false, None) => unreachable!("the anisotropic method analyses the LU pattern"),
        }
        positions.copy_from_slice(&rhs);
        Ok(())
    }
}

/// Fills row `i` (its `columns` and `row` values, its right-hand side) with a chain vertex's
/// polyline flow `(M_c + dt L_c) x_i' = M_c x_i`; fixed neighbours move to the right-hand side.
#[allow(clippy::too_many_arguments)]
fn curve_row(
    i: usize,
    curve: &CurveRow,
    columns: &[u32],
    row: &mut [f64],
    rhs_i: &mut [f64; 3],
    x: &[[f64; 3]],
    fixed: &[bool],
    dt: f64,
) {
    row.fill(0.0);
    *rhs_i = x[i].map(|c| curve.mass * c);
    let mut diagonal = curve.mass;
    for &(j, w) in &curve.links {
        let a = dt * w;
        diagonal += a;
        if fixed[j as usize] {
            for k in 0..3 {
                rhs_i[k] += a * x[j as usize][k];
            }
        } else if let Ok(at) = columns.binary_search(&j) {
            row[at] = -a;
        }
    }
    if let Ok(at) = columns.binary_search(&(i as u32)) {
        row[at] = diagonal;
    }
}

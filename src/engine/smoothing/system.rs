//! The linear system of one backward-Euler step and its solve.
//!
//! For speeds `s_i` (1 for implicit fairing, the anisotropic weights `w_i` otherwise) the step
//! solves `(M + dt S L) x' = M x`. Fixed vertices `F` keep `x'_j = x_j`: their rows become
//! identity rows and their columns move to the right-hand side,
//! `rhs_i = M_ii x_i - dt s_i sum_{j in F} L_ij x_j`, which keeps the implicit system symmetric
//! positive definite (Cholesky or conjugate gradients) and the anisotropic one square and well
//! posed (LU or BiCGSTAB).
//!
//! The iterative solvers solve for the step's displacement `d = x' - x`, from `d = 0`:
//! `A d = rhs - A x`. Their tolerance is then relative to the step's motion, not to the
//! positions' distance from the origin, so a mesh far from the origin is solved as accurately
//! as the same mesh at it, and a surface that does not move (a flat region, a clean cube under
//! the anisotropic flow) gets exactly `d = 0`.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};

use rayon::prelude::*;

use crate::engine::linalg::bicgstab::bicgstab;
use crate::engine::linalg::cg::{CgParams, conjugate_gradient};
use crate::engine::linalg::{GeneralSolver, SolveError, SymmetricSolver};
use crate::engine::operators::laplacian::CsrMatrix;
use crate::engine::parallel::{VERTEX_CHUNK, split_rows_mut};

use super::SmoothMethod;
use super::feature_curves::CurveRow;

/// How the flows solve their linear systems.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum MeshSolver {
    /// Direct up to [`AUTO_DIRECT_MAX_VERTICES`] vertices, iterative above; an iterative solve
    /// that fails (no convergence within its capped iterations, a breakdown) is done again
    /// directly, and so is every later solve of the flow.
    #[default]
    Auto,
    /// Sparse Cholesky (the symmetric systems) and LU (the anisotropic ones): exact to
    /// rounding, but their time and memory grow much faster than the mesh (the million-vertex
    /// sphere's Cholesky and solve take about 7 s, an implicit step 10 s; README, Smoothing
    /// speed).
    Direct,
    /// Jacobi-preconditioned conjugate gradients (symmetric) and BiCGSTAB (non-symmetric) to a
    /// relative residual of `tolerance` on the step's displacement; a failure is an error.
    Iterative(CgParams),
}

/// Largest mesh (welded vertices) that [`MeshSolver::Auto`] solves directly. The iterations'
/// count depends on the mesh's shape, not its size: 29 to 77 on the regular benchmark spheres
/// at every size, but up to 400 and more on real meshes of 10,000 to 62,000 vertices (scans,
/// decimated models), whose small and sliver triangles make `M + dt L` much worse conditioned
/// (README, Smoothing speed). A direct solve costs about 40 to 50 iterations' time on the
/// 62,194-vertex ogre and 160 and 180 on the 262,146- and 1,048,578-vertex spheres, so below
/// this size the direct solve is the safe choice (real meshes there were up to 20x slower
/// iterated), and above it the iteration wins unless the mesh needs more than
/// [`AUTO_ITERATION`]'s cap.
pub const AUTO_DIRECT_MAX_VERTICES: usize = 200_000;

/// The iteration [`MeshSolver::Auto`] runs: the default tolerance, capped at about the cost of
/// a direct solve at [`AUTO_DIRECT_MAX_VERTICES`]; the first failure makes every later solve
/// of the flow direct, so an ill-conditioned mesh pays for one capped attempt only.
const AUTO_ITERATION: CgParams = CgParams {
    tolerance: 1e-8,
    max_iterations: 150,
};

/// The solvers' options for one topology: the symbolic factorisations (made once and reused
/// by every step) where the solves are direct, or the iteration's options.
#[derive(Debug)]
pub struct FlowSolver {
    /// `Some` for iterative solves; `fallback`: a failed iteration is redone directly.
    iterative: Option<(CgParams, bool)>,
    /// Analysed on first use where the solves are iterative (only a fallback needs it).
    symmetric: OnceLock<Result<SymmetricSolver, SolveError>>,
    general: OnceLock<Result<GeneralSolver, SolveError>>,
    /// Iterative solves done, the most iterations one took, and those redone directly (after
    /// the first of which every solve goes direct).
    iterative_solves: AtomicUsize,
    most_iterations: AtomicUsize,
    fallbacks: AtomicUsize,
}

/// What a flow's solves took, for [`super::SmoothReport`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SolverStats {
    /// Systems solved by CG or BiCGSTAB.
    pub iterative_solves: usize,
    /// The most iterations one of them took.
    pub most_iterations: usize,
    /// Iterative solves that failed and were redone directly ([`MeshSolver::Auto`] only; after
    /// the first, the flow's later solves are all direct).
    pub direct_fallbacks: usize,
}

impl FlowSolver {
    /// Chooses the solvers for `method` on a mesh with the Laplacian pattern `pattern`, and
    /// analyses the pattern for the direct ones.
    pub fn new(
        pattern: &CsrMatrix,
        method: SmoothMethod,
        choice: MeshSolver,
    ) -> Result<Self, SolveError> {
        let iterative = match choice {
            MeshSolver::Direct => None,
            MeshSolver::Iterative(params) => Some((params, false)),
            MeshSolver::Auto => {
                (pattern.dimension() > AUTO_DIRECT_MAX_VERTICES).then_some((AUTO_ITERATION, true))
            }
        };
        Self::with(pattern, method, iterative)
    }

    /// `iterative`: `None` for direct solves, else the iteration's options and whether a
    /// failed iteration is redone directly.
    pub(super) fn with(
        pattern: &CsrMatrix,
        method: SmoothMethod,
        iterative: Option<(CgParams, bool)>,
    ) -> Result<Self, SolveError> {
        let solver = Self {
            iterative,
            symmetric: OnceLock::new(),
            general: OnceLock::new(),
            iterative_solves: AtomicUsize::new(0),
            most_iterations: AtomicUsize::new(0),
            fallbacks: AtomicUsize::new(0),
        };
        if solver.iterative.is_none() {
            // Analysed now, so that an unusable pattern fails before the first step.
            solver.symmetric(pattern)?;
            if method == SmoothMethod::Anisotropic {
                solver.general(pattern)?;
            }
        }
        Ok(solver)
    }

    fn symmetric(&self, pattern: &CsrMatrix) -> Result<&SymmetricSolver, SolveError> {
        self.symmetric
            .get_or_init(|| SymmetricSolver::new(pattern))
            .as_ref()
            .map_err(Clone::clone)
    }

    fn general(&self, pattern: &CsrMatrix) -> Result<&GeneralSolver, SolveError> {
        self.general
            .get_or_init(|| GeneralSolver::new(pattern))
            .as_ref()
            .map_err(Clone::clone)
    }

    /// What the solves so far took.
    pub fn stats(&self) -> SolverStats {
        SolverStats {
            iterative_solves: self.iterative_solves.load(Relaxed),
            most_iterations: self.most_iterations.load(Relaxed),
            direct_fallbacks: self.fallbacks.load(Relaxed),
        }
    }

    /// Solves `system x = rhs` in place of `rhs`, with `x0` the current positions (the
    /// iteration's starting point); `symmetric` picks Cholesky / CG over LU / BiCGSTAB.
    fn solve(
        &self,
        system: &CsrMatrix,
        symmetric: bool,
        x0: &[[f64; 3]],
        rhs: &mut [[f64; 3]],
    ) -> Result<(), SolveError> {
        if let Some((params, fallback)) = self.iterative
            && self.fallbacks.load(Relaxed) == 0
        {
            match solve_displacement(system, symmetric, x0, rhs, &params) {
                Ok((iterations, solution)) => {
                    self.iterative_solves.fetch_add(1, Relaxed);
                    self.most_iterations.fetch_max(iterations, Relaxed);
                    rhs.copy_from_slice(&solution);
                    return Ok(());
                }
                Err(e) if !fallback => return Err(e),
                Err(_) => {
                    self.fallbacks.fetch_add(1, Relaxed);
                }
            }
        }
        if symmetric {
            self.symmetric(system)?.factor(&system.values)?.solve(rhs)
        } else {
            self.general(system)?.factor(&system.values)?.solve(rhs)
        }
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

/// `x0 + d` with `system d = rhs - system x0`, by CG (`symmetric`) or BiCGSTAB from `d = 0`,
/// and the iterations taken; a non-finite result is an error.
fn solve_displacement(
    system: &CsrMatrix,
    symmetric: bool,
    x0: &[[f64; 3]],
    rhs: &[[f64; 3]],
    params: &CgParams,
) -> Result<(usize, Vec<[f64; 3]>), SolveError> {
    let mut residual = system.multiply(x0);
    residual
        .par_iter_mut()
        .zip(rhs)
        .for_each(|(r, b)| *r = std::array::from_fn(|k| b[k] - r[k]));
    let mut displacement = vec![[0.0; 3]; x0.len()];
    let solve = if symmetric {
        conjugate_gradient
    } else {
        bicgstab
    };
    let report = solve(
        system,
        residual.as_flattened(),
        displacement.as_flattened_mut(),
        3,
        params,
    )?;
    for (row, (d, x)) in displacement.iter_mut().zip(x0).enumerate() {
        *d = std::array::from_fn(|k| x[k] + d[k]);
        if !d.iter().all(|c| c.is_finite()) {
            return Err(SolveError::NonFinite { row });
        }
    }
    Ok((report.iterations, displacement))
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
        let system = CsrMatrix {
            row_offsets: laplacian.row_offsets.clone(),
            columns: laplacian.columns.clone(),
            values,
        };
        solver.solve(&system, symmetric, positions, &mut rhs)?;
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

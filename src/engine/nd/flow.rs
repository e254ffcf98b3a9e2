//! Field flows: denoising by Beltrami flow (section 7.3), isotropic or with edge stopping.
//!
//! The isotropic flow is the mean curvature flow of the complex, `dx/dt = -K = -M^-1 L x`: the
//! gradient flow of its area (triangles) or volume (tetrahedra), integrated implicitly by
//! backward Euler as in the paper's implicit fairing:
//!
//! `(M + dt L) x' = M x`, solved as `(M + dt L) d = -dt L x`, `x' = x + d`,
//!
//! with `L` and `M` of the current coordinates (rebuilt every step, or kept from the input with
//! [`OperatorUpdate::Fixed`], which makes the flow linear and each step a solve with one
//! factor). `L x` is evaluated in difference form (`sum_j w_ij (x_i - x_j)`), so a constant
//! field gives exactly `d = 0`: constant fields are fixed points bit for bit.
//!
//! Only the coordinates after the first `fixed_coordinates` move: on a grid
//! ([`super::grid`]) the spatial coordinates are fixed and only the values `beta f` flow, so
//! the grid stays a grid and the result is a field on the same samples (Sochen, Kimmel and
//! Malladi's Beltrami flow for images, in the paper's discretisation).
//!
//! The anisotropic flow multiplies each cell's stiffness by a conductance `g_c in [0, 1]` from
//! an edge indicator ([`super::edge_stopping`]): `(M + dt L_g) d = -dt L_g x`. `L_g` is still
//! symmetric positive semi-definite, so the system stays SPD (no LU needed, unlike a per-vertex
//! weight `W` in `M + dt W L`), and cells across a discontinuity stop diffusing while each side
//! is smoothed up to it.
//!
//! **Time step**: `time_step` is dimensionless, `dt = time_step * h^2` with `h` the complex's
//! length scale: the grid spacing on grids, otherwise `(measure / #V)^(1 / d)` of the input
//! (mean area or volume per vertex, `d` the manifold dimension), or given. On a flat region of
//! a grid one step of `time_step = t` blurs like a heat kernel of standard deviation about
//! `sqrt(2 t)` spacings.
//!
//! Solvers (both flows' systems are SPD; no LU): sparse Cholesky
//! ([`crate::engine::linalg::SymmetricSolver`], the symbolic analysis done once per flow, each
//! step refactoring the values) or Jacobi-preconditioned conjugate gradients
//! ([`crate::engine::linalg::cg`]); [`LinearSolver::Auto`] takes Cholesky up to
//! [`AUTO_CHOLESKY_MAX_VERTICES`] vertices and CG above (large images, and volumes, whose
//! factor would not fit). A failed solve is a [`FieldError::Solve`], never a NaN field; the
//! input is never modified. The connectivity and the matrix pattern are built once per flow
//! (a grid's from the grid: [`super::grid::GridConnectivity`]).

use rayon::prelude::*;

use crate::engine::linalg::SymmetricSolver;
use crate::engine::linalg::cg::{CgParams, conjugate_gradient};
use crate::engine::operators::laplacian::CsrMatrix;
use crate::engine::operators::ring::RingParams;
use crate::engine::parallel::VERTEX_CHUNK;

use super::cell::Simplicial;
use super::complex::Complex;
use super::edge_stopping::{
    EdgeIndicator, EdgeStopping, EdgeThreshold, cell_indicators, resolve, threshold,
};
use super::error::{FieldError, InvalidParameter};
use super::grid::{GridComplex, GridConnectivity};
use super::operator::{fill_stiffness, off_diagonal_difference, stiffness_pattern};
use crate::engine::geometry::AreaKind;

/// Which flow.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FlowMethod {
    /// Beltrami (mean curvature) flow: area or volume minimisation.
    #[default]
    Isotropic,
    /// Beltrami flow with per-cell edge stopping ([`FlowParams::edge_stopping`]).
    Anisotropic,
}

/// When `L` and `M` are rebuilt.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OperatorUpdate {
    /// From the current coordinates before every step (the nonlinear flow). Default.
    #[default]
    EveryStep,
    /// Once, from the input (a linear flow: one factorisation, then one solve per step).
    Fixed,
}

/// How the linear systems are solved.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum LinearSolver {
    /// Cholesky up to [`AUTO_CHOLESKY_MAX_VERTICES`] vertices, conjugate gradients (default
    /// options) beyond: on grids CG was 10x faster than Cholesky at 512 x 512 already, and a
    /// volume's factor does not fit in memory (README, Speed).
    #[default]
    Auto,
    Cholesky,
    ConjugateGradient(CgParams),
}

/// Largest complex [`LinearSolver::Auto`] factors with Cholesky.
pub const AUTO_CHOLESKY_MAX_VERTICES: usize = 20_000;

/// The solver a flow used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolverUsed {
    Cholesky,
    ConjugateGradient,
}

/// Default [`FlowParams::time_step`] of the isotropic flow (tuned on the denoising benchmark,
/// README): 5 steps of 1 blur a flat region like a heat kernel of about 3 spacings.
pub const DEFAULT_ISOTROPIC_TIME_STEP: f64 = 1.0;
/// Default [`FlowParams::time_step`] of the anisotropic flow, which may run twice as long: it
/// does not diffuse across discontinuities (tuned on the same benchmark).
pub const DEFAULT_ANISOTROPIC_TIME_STEP: f64 = 2.0;
/// Default [`FlowParams::steps`] of both flows.
pub const DEFAULT_STEPS: usize = 5;

/// Options of [`field_flow`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowParams {
    pub method: FlowMethod,
    /// The anisotropic flow's conductance (ignored by the isotropic flow).
    pub edge_stopping: EdgeStopping,
    /// Dimensionless step: `dt = time_step * h^2` (module docs). Finite and > 0.
    pub time_step: f64,
    /// Number of implicit steps (0 returns the input).
    pub steps: usize,
    /// Leading coordinates that do not move (grids: the spatial ones, set by
    /// [`GridComplex::smooth`]). At least one coordinate must move.
    pub fixed_coordinates: usize,
    /// `h` in coordinate units; `None` computes it from the input (module docs).
    pub length_scale: Option<f64>,
    pub operator: OperatorUpdate,
    pub solver: LinearSolver,
    /// Mass kind (`Mixed` or `Barycentric`; `Voronoi` can be negative and is refused) and the
    /// degeneracy tolerance. Tetrahedra always take barycentric masses.
    pub ring: RingParams,
}

impl Default for FlowParams {
    /// The isotropic flow's defaults ([`FlowParams::for_method`]).
    fn default() -> Self {
        Self::for_method(FlowMethod::Isotropic)
    }
}

impl FlowParams {
    /// The defaults of `method`: [`DEFAULT_STEPS`] steps of [`DEFAULT_ISOTROPIC_TIME_STEP`] or
    /// [`DEFAULT_ANISOTROPIC_TIME_STEP`], the default [`EdgeStopping`], operators rebuilt every
    /// step, the automatic solver, mixed masses, nothing fixed (grids fix their spatial
    /// coordinates in [`GridComplex::smooth`]).
    pub fn for_method(method: FlowMethod) -> Self {
        Self {
            method,
            edge_stopping: EdgeStopping::default(),
            time_step: match method {
                FlowMethod::Isotropic => DEFAULT_ISOTROPIC_TIME_STEP,
                FlowMethod::Anisotropic => DEFAULT_ANISOTROPIC_TIME_STEP,
            },
            steps: DEFAULT_STEPS,
            fixed_coordinates: 0,
            length_scale: None,
            operator: OperatorUpdate::EveryStep,
            solver: LinearSolver::Auto,
            ring: RingParams::default(),
        }
    }
}

/// What a flow did.
#[derive(Debug, Clone, PartialEq)]
pub struct FlowReport {
    pub steps: usize,
    /// `h`, coordinate units.
    pub length_scale: f64,
    /// The absolute `dt = time_step * h^2`, coordinate units squared.
    pub time_step: f64,
    /// The anisotropic flow's `lambda`, in the indicator's units.
    pub edge_threshold: Option<f64>,
    pub solver: SolverUsed,
    /// Conjugate-gradient iterations per step (empty with Cholesky).
    pub iterations: Vec<usize>,
}

/// Progress and cancellation between steps.
pub trait FlowControl: Sync {
    /// Called before each step with the steps done so far (0 first) and once after the last
    /// step; returning false before a step stops the flow with [`FieldError::Cancelled`].
    fn proceed(&self, steps_done: usize, steps_total: usize) -> bool;
}

/// Never cancels, reports nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoControl;

impl FlowControl for NoControl {
    fn proceed(&self, _: usize, _: usize) -> bool {
        true
    }
}

impl<F: Fn(usize, usize) -> bool + Sync> FlowControl for F {
    fn proceed(&self, steps_done: usize, steps_total: usize) -> bool {
        self(steps_done, steps_total)
    }
}

/// The flowed complex and what it took.
#[derive(Debug, Clone)]
pub struct FlowOutcome<const K: usize> {
    pub complex: Complex<K>,
    pub report: FlowReport,
}

fn invalid(name: &'static str, value: f64, expected: &'static str) -> FieldError {
    InvalidParameter {
        name,
        value,
        expected,
    }
    .into()
}

/// Runs `params.steps` implicit steps of the flow on `complex` (module docs) and returns the
/// flowed copy; `control` is asked before each step. Deterministic: the same input and
/// parameters give bit-identical output.
pub fn field_flow<const K: usize>(
    complex: &Complex<K>,
    params: &FlowParams,
    control: &dyn FlowControl,
) -> Result<FlowOutcome<K>, FieldError>
where
    Complex<K>: Simplicial<K>,
{
    flow_with_topology(complex, None, params, control)
}

/// [`field_flow`] with the complex's connectivity given (grids know theirs) or, with `None`,
/// built from the cells once the parameters are checked.
fn flow_with_topology<const K: usize>(
    complex: &Complex<K>,
    topology: Option<<Complex<K> as Simplicial<K>>::Topology>,
    params: &FlowParams,
    control: &dyn FlowControl,
) -> Result<FlowOutcome<K>, FieldError>
where
    Complex<K>: Simplicial<K>,
{
    let n = complex.dimension();
    let fixed = params.fixed_coordinates;
    let d = K - 1;
    InvalidParameter::positive("time_step", params.time_step)?;
    if fixed >= n {
        return Err(invalid(
            "fixed_coordinates",
            fixed as f64,
            "less than the dimension (some coordinate must move)",
        ));
    }
    if params.ring.area == AreaKind::Voronoi {
        return Err(invalid("mass", f64::NAN, "mixed or barycentric"));
    }
    if let Some(h) = params.length_scale {
        InvalidParameter::positive("length_scale", h)?;
    }
    let anisotropic = params.method == FlowMethod::Anisotropic;
    let indicator = resolve(params.edge_stopping.indicator, fixed, d);
    if anisotropic {
        if indicator == EdgeIndicator::ValueGradient && fixed != d {
            return Err(invalid(
                "edge_stopping.indicator",
                fixed as f64,
                "value_gradient needs as many fixed coordinates as the manifold's dimension",
            ));
        }
        match params.edge_stopping.threshold {
            EdgeThreshold::Relative(k) => {
                InvalidParameter::positive("edge_stopping.threshold", k)?;
            }
            EdgeThreshold::Absolute(l) if !(l >= 0.0 && l.is_finite()) => {
                return Err(invalid("edge_stopping.threshold", l, "finite and >= 0"));
            }
            _ => {}
        }
    }
    let cg = match params.solver {
        LinearSolver::Cholesky => None,
        LinearSolver::ConjugateGradient(cg) => Some(cg),
        LinearSolver::Auto => {
            (complex.vertex_count() > AUTO_CHOLESKY_MAX_VERTICES).then(CgParams::default)
        }
    };
    if let Some(cg) = cg {
        InvalidParameter::positive("solver.tolerance", cg.tolerance)?;
    }

    let topology = topology.unwrap_or_else(|| complex.topology());
    let vertices = complex.vertex_count();
    let length_scale = match params.length_scale {
        Some(h) => h,
        None => (complex.total_measure(&params.ring) / vertices as f64).powf(1.0 / d as f64),
    };
    let dt = params.time_step * length_scale * length_scale;
    if !(dt > 0.0 && dt.is_finite()) {
        return Err(invalid(
            "length_scale",
            length_scale,
            "finite and > 0 (the complex has no measure)",
        ));
    }
    let mut report = FlowReport {
        steps: 0,
        length_scale,
        time_step: dt,
        edge_threshold: None,
        solver: if cg.is_some() {
            SolverUsed::ConjugateGradient
        } else {
            SolverUsed::Cholesky
        },
        iterations: Vec::new(),
    };

    let mut current = complex.clone();
    let mut system = stiffness_pattern(&topology);
    let diagonal = diagonal_positions(&system);
    let mut masses = vec![0.0; vertices];
    let mut conductance = if anisotropic {
        vec![0.0; complex.cell_count()]
    } else {
        Vec::new()
    };
    let symbolic = match cg {
        None => Some(
            SymmetricSolver::new(&system)
                .map_err(|source| FieldError::Solve { step: 0, source })?,
        ),
        Some(_) => None,
    };
    let mut lambda = 0.0;
    let m = n - fixed;
    let mut rhs = vec![0.0; vertices * m];
    let mut factor = None;

    for step in 0..params.steps {
        if !control.proceed(step, params.steps) {
            return Err(FieldError::Cancelled {
                steps_done: step,
                steps_total: params.steps,
            });
        }
        let rebuild = step == 0 || params.operator == OperatorUpdate::EveryStep;
        if rebuild {
            // L and M of the current positions, the cells weighted by `weights` where given.
            let fill = |system: &mut CsrMatrix, masses: &mut [f64], weights: Option<&[f64]>| {
                fill_stiffness(system, masses, &current, &topology, &params.ring, weights);
            };
            if anisotropic {
                // The indicators need the unweighted operator only for MeanCurvature.
                if indicator == EdgeIndicator::MeanCurvature {
                    fill(&mut system, &mut masses, None);
                }
                cell_indicators(
                    &current,
                    indicator,
                    fixed,
                    &system,
                    &masses,
                    &mut conductance,
                );
                if step == 0 {
                    lambda = threshold(
                        params.edge_stopping.threshold,
                        &conductance,
                        complex,
                        &params.ring,
                    );
                    report.edge_threshold = Some(lambda);
                }
                let function = params.edge_stopping.function;
                conductance
                    .par_iter_mut()
                    .for_each(|s| *s = function.conductance(*s, lambda));
            }
            fill(
                &mut system,
                &mut masses,
                anisotropic.then_some(conductance.as_slice()),
            );
            // A = M + dt L; a vertex without mass (no non-degenerate cell, hence an empty row of
            // L) gets the identity row and stays put.
            to_system(&mut system, &diagonal, &masses, dt);
            if let Some(symbolic) = &symbolic {
                factor = Some(
                    symbolic
                        .factor(&system.values)
                        .map_err(|source| FieldError::Solve { step, source })?,
                );
            }
        }
        // rhs = -dt L x over the moving coordinates (the off-diagonal of A is dt L).
        off_diagonal_difference(&system, current.coordinates(), n, fixed, m, &mut rhs);
        rhs.par_iter_mut().for_each(|r| *r = -*r);
        match (&factor, cg) {
            (Some(factor), _) => factor
                .solve_rows(&mut rhs, m)
                .map_err(|source| FieldError::Solve { step, source })?,
            (None, Some(cg)) => {
                let mut delta = vec![0.0; rhs.len()];
                let solved = conjugate_gradient(&system, &rhs, &mut delta, m, &cg)
                    .map_err(|source| FieldError::Solve { step, source })?;
                report.iterations.push(solved.iterations);
                rhs = delta;
            }
            (None, None) => unreachable!("a factor or conjugate gradients"),
        }
        let coordinates = current.coordinates_mut();
        coordinates
            .par_chunks_mut(n * VERTEX_CHUNK)
            .zip(rhs.par_chunks(m * VERTEX_CHUNK))
            .for_each(|(points, deltas)| {
                for (point, delta) in points.chunks_exact_mut(n).zip(deltas.chunks_exact(m)) {
                    for (x, d) in point[fixed..].iter_mut().zip(delta) {
                        *x += d;
                    }
                }
            });
        report.steps = step + 1;
    }
    control.proceed(params.steps, params.steps);
    Ok(FlowOutcome {
        complex: current,
        report,
    })
}

/// Index of each row's diagonal entry in `matrix.values`.
fn diagonal_positions(matrix: &CsrMatrix) -> Vec<usize> {
    (0..matrix.dimension())
        .into_par_iter()
        .map(|r| {
            let (cols, _) = matrix.row(r);
            matrix.row_offsets[r]
                + cols
                    .binary_search(&(r as u32))
                    .expect("diagonal in pattern")
        })
        .collect()
}

/// Turns the values of `L` into those of `M + dt L` (identity rows for massless vertices).
fn to_system(system: &mut CsrMatrix, diagonal: &[usize], masses: &[f64], dt: f64) {
    system.values.par_iter_mut().for_each(|v| *v *= dt);
    for (&at, &mass) in diagonal.iter().zip(masses) {
        if mass > 0.0 {
            system.values[at] += mass;
        } else {
            system.values[at] = 1.0;
        }
    }
}

impl<const K: usize> GridComplex<K>
where
    Complex<K>: Simplicial<K>,
    Self: GridConnectivity<K>,
{
    /// Runs [`field_flow`] on the grid's complex with its spatial coordinates fixed
    /// (`params.fixed_coordinates` is replaced by the spatial dimension) and, unless given,
    /// `h` = the grid spacing; returns the smoothed grid (same shape, `beta` and spacing).
    pub fn smooth(
        &self,
        params: &FlowParams,
        control: &dyn FlowControl,
    ) -> Result<(Self, FlowReport), FieldError> {
        let params = FlowParams {
            fixed_coordinates: self.spatial_dimension(),
            length_scale: params.length_scale.or(Some(self.spacing())),
            ..*params
        };
        let outcome = flow_with_topology(self.complex(), Some(self.topology()), &params, control)?;
        Ok((self.with_complex(outcome.complex), outcome.report))
    }
}

//! Mesh smoothing by implicit curvature flows (Meyer et al. 2002, section 6.3; Desbrun et al.
//! 1999 for implicit fairing).
//!
//! Both flows move vertices against the mean curvature normal `K = M^-1 L x` (eq. 8) and are
//! integrated by backward Euler, one sparse solve per step:
//!
//! - [`SmoothMethod::Implicit`]: mean curvature flow `dx/dt = -K`, so
//!   `(M + dt L) x' = M x` with `L` the cotangent stiffness and `M = diag(A_mixed)`; symmetric
//!   positive definite, solved by sparse Cholesky or, on large meshes, conjugate gradients.
//! - [`SmoothMethod::Anisotropic`]: the weighted flow `dx_i/dt = -w_i K_i` with the weights of
//!   section 6.3 ([`weights`]), so `(M + dt W L) x' = M x`; not symmetric, solved by sparse LU
//!   or, on large meshes, BiCGSTAB ([`MeshSolver`], [`system`]).
//!   The classification reads a feature-preserving mollified copy ([`normal_filter`]), its
//!   edge band is thinned to the crest, and chain vertices move along their feature curve
//!   ([`feature_curves`]) instead of by `w_i K_i`.
//!
//! Units: the time step is given as a multiple of the squared mean edge length of the input
//! (`dt = time_step * h^2`), and the anisotropic threshold as a multiple of `1 / h`, so the same
//! parameters act the same on a mesh in millimetres and in metres. Direct solves compute the
//! symbolic factorisation once and reuse it in every step (the pattern depends on the topology
//! only).
//!
//! Constraints: fixed vertices (the boundary, by default, and vertices without area) keep their
//! positions exactly; they are eliminated symmetrically so the isotropic system stays symmetric.
//! Closed components keep their enclosed volume when [`SmoothParams::preserve_volume`] is set, by
//! a uniform offset along their vertex normals after every step ([`volume`]); a component that
//! a step has all but collapsed is put back where it was before the step instead.
//!
//! The engine smooths the welded mesh, so every copy of a welded vertex moves together and seams
//! never open; callers map the result back to their input vertices.

pub mod feature_curves;
pub mod normal_filter;
pub mod system;
pub mod volume;
pub mod weights;

use rayon::prelude::*;
use thiserror::Error;

use crate::engine::error::MeshError;
use crate::engine::estimators::{Estimator, EstimatorParams, apply_estimator};
use crate::engine::linalg::SolveError;
use crate::engine::mesh::scale::PowerOfTwo;
use crate::engine::mesh::{Topology, TriMesh, VertexKind};
use crate::engine::nd::InvalidParameter;
use crate::engine::operators::curvature::{CurvatureParams, vertex_curvatures};
use crate::engine::operators::laplacian::{CsrMatrix, fill_stiffness_and_mass, laplacian_pattern};
use crate::engine::operators::ring::RingParams;
use crate::engine::status::VertexStatus;
use crate::engine::vector::{norm, sub};

use self::feature_curves::{curve_rows, thin_edges};
use self::normal_filter::{FaceNeighbourhoods, filter_normals, fit_vertices};
pub use self::system::{AUTO_DIRECT_MAX_VERTICES, MeshSolver, SolverStats};
use self::system::{FlowSolver, StepSystem};
use self::volume::VolumeKeeper;
pub use self::weights::{Mollifier, VertexClass, WeightParams};
use self::weights::{class_weights, classify};

/// Which flow to integrate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SmoothMethod {
    /// Implicit fairing: mean curvature flow, every vertex at full speed.
    #[default]
    Implicit,
    /// The paper's curvature-weighted flow: flat noisy regions isotropically, edges along their
    /// length only, corners not at all.
    Anisotropic,
}

/// Options of [`smooth_surface`]. Every length is relative to the input's mean edge length `h`.
#[derive(Debug, Clone, Copy)]
pub struct SmoothParams {
    pub method: SmoothMethod,
    /// Number of backward-Euler steps.
    pub steps: u32,
    /// Time step per step, in units of `h^2` (dimensionless): `dt = time_step * h^2`.
    pub time_step: f64,
    /// Rebuild `L` and `M` from the current positions every step (the true non-linear flow);
    /// `false` keeps the operators of the input (a linear, slightly faster filter).
    pub rebuild_operator: bool,
    /// Give each closed component its initial enclosed volume back after every step (an
    /// offset along its normals, [`volume`]).
    pub preserve_volume: bool,
    /// Keep boundary vertices where they are.
    pub fix_boundary: bool,
    /// Anisotropic weights (section 6.3): threshold, clamp, pre-mollification.
    pub weights: WeightParams,
    /// After the flow, straighten feature curves (chains of edge vertices found by the
    /// anisotropic classification) with a 1D implicit curvature flow.
    pub straighten_features: bool,
    pub ring: RingParams,
    /// Direct or iterative solves (default: by the mesh's size).
    pub solver: MeshSolver,
}

impl Default for SmoothParams {
    fn default() -> Self {
        Self {
            method: SmoothMethod::Implicit,
            steps: 5,
            time_step: 1.0,
            rebuild_operator: true,
            preserve_volume: true,
            fix_boundary: true,
            weights: WeightParams::default(),
            straighten_features: false,
            ring: RingParams::default(),
            solver: MeshSolver::Auto,
        }
    }
}

/// Progress and cancellation between steps. Both methods are called from the computing thread.
pub trait FlowControl: Sync {
    /// Whether to stop at the next check (between steps).
    fn cancelled(&self) -> bool {
        false
    }
    /// Fraction of the work done, in `0..=1`.
    fn progress(&self, _fraction: f64) {}
}

/// A control that never cancels and ignores progress.
impl FlowControl for () {}

/// Why a flow stopped without a result.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SmoothError {
    #[error("the smoothing was cancelled")]
    Cancelled,
    #[error("step {step} of {steps}: {source}")]
    Solve {
        step: u32,
        steps: u32,
        #[source]
        source: SolveError,
    },
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error("invalid smoothing parameter: {0}")]
    Parameter(String),
    #[error("the mesh has no length scale: every edge has zero length")]
    NoScale,
}

/// What a flow did, for the client's report.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SmoothReport {
    pub steps: u32,
    /// Mean edge length of the input `h`, mesh units.
    pub mean_edge_length: f64,
    /// The absolute time step `time_step * h^2`, mesh units squared.
    pub time_step: f64,
    /// Vertices held in place (boundary, no area).
    pub fixed_vertices: usize,
    /// Closed components whose volume was kept.
    pub closed_components: usize,
    /// Times a closed component was put back to its positions before a step instead of being
    /// given its volume back: the step shrank it below [`volume::MIN_VOLUME_RATIO`] of its
    /// volume (a step much longer than the component's own size squared).
    pub volume_holds: usize,
    /// Sum of the closed components' signed enclosed volumes before and after, mesh units
    /// cubed (0 when there is no closed component).
    pub volume_before: f64,
    pub volume_after: f64,
    /// Anisotropic classification of the last step's vertices: flat, edge, corner.
    pub class_counts: Option<[usize; 3]>,
    /// Extra sub-steps taken where a full step's solve broke down (0 on well-shaped meshes).
    pub substeps: u32,
    /// Vertices moved by the feature-curve pass.
    pub feature_curve_vertices: usize,
    /// Chain vertices of the last anisotropic step, moved by the polyline flow along their
    /// feature curve instead of the weighted mean curvature flow.
    pub chain_vertices: usize,
    /// What the linear solves took (iterative solves, their most iterations, fallbacks).
    pub solver: SolverStats,
}

/// The smoothed positions, in the order of the input mesh's vertices, and the report.
#[derive(Debug, Clone)]
pub struct Smoothed {
    pub positions: Vec<[f64; 3]>,
    pub report: SmoothReport,
}

impl SmoothParams {
    /// Checks every range, the one place they are checked (the service's query parser and the
    /// CLI call it before a job is queued; [`smooth_surface`] again, for direct callers):
    /// `time_step` and `threshold` finite and > 0, `mollify` finite and >= 0, `min_weight` in
    /// [-1, 1], an iterative solver's tolerance finite and > 0. `steps` is not bounded here
    /// (a service's policy); 0 steps return the input.
    ///
    /// # Errors
    /// The first parameter out of its range, named as its field.
    pub fn validate(&self) -> Result<(), InvalidParameter> {
        let check = |name, value: f64, ok: bool, expected| {
            if value.is_finite() && ok {
                Ok(())
            } else {
                Err(InvalidParameter {
                    name,
                    value,
                    expected,
                })
            }
        };
        let w = &self.weights;
        check(
            "time_step",
            self.time_step,
            self.time_step > 0.0,
            "finite and > 0",
        )?;
        check(
            "threshold",
            w.threshold,
            w.threshold > 0.0,
            "finite and > 0",
        )?;
        check("mollify", w.mollify, w.mollify >= 0.0, "finite and >= 0")?;
        if let MeshSolver::Iterative(cg) = self.solver {
            check(
                "tolerance",
                cg.tolerance,
                cg.tolerance > 0.0,
                "finite and > 0",
            )?;
        }
        check(
            "min_weight",
            w.min_weight,
            (-1.0..=1.0).contains(&w.min_weight),
            "in [-1, 1]",
        )
    }
}

/// Smooths `mesh` (a welded mesh; `topology` is its topology) by the flow `params` chooses.
///
/// Returns the new positions of every vertex of `mesh`, finite by construction: a solve that
/// breaks down is a [`SmoothError::Solve`] naming the step.
pub fn smooth_surface(
    mesh: &TriMesh,
    topology: &Topology,
    params: &SmoothParams,
    control: &dyn FlowControl,
) -> Result<Smoothed, SmoothError> {
    params
        .validate()
        .map_err(|e| SmoothError::Parameter(e.to_string()))?;
    // A mesh of extreme extent (beyond 2^64 or below 2^-64) is smoothed at a normal size and
    // scaled back exactly: the flow's products of lengths would over- or underflow.
    let Some(scale) = PowerOfTwo::normalizing(mesh.positions()) else {
        return smooth_normal_size(mesh, topology, params, control);
    };
    let mut out = smooth_normal_size(&scale.scaled(mesh), topology, params, control)?;
    let back = scale.inverse();
    for x in out.positions.iter_mut().flatten() {
        *x = back.apply(*x);
    }
    let r = &mut out.report;
    r.mean_edge_length = back.apply(r.mean_edge_length);
    r.time_step = back.apply_power(r.time_step, 2);
    r.volume_before = back.apply_power(r.volume_before, 3);
    r.volume_after = back.apply_power(r.volume_after, 3);
    Ok(out)
}

/// [`smooth_surface`] for a mesh of ordinary extent.
fn smooth_normal_size(
    mesh: &TriMesh,
    topology: &Topology,
    params: &SmoothParams,
    control: &dyn FlowControl,
) -> Result<Smoothed, SmoothError> {
    let h = mesh.mean_edge_length();
    if !(h.is_finite() && h > 0.0) {
        return Err(SmoothError::NoScale);
    }
    let dt = params.time_step * h * h;
    let steps = params.steps;
    let solve_error = |step: u32| {
        move |source| SmoothError::Solve {
            step,
            steps,
            source,
        }
    };

    let mut laplacian = laplacian_pattern(topology);
    let solver =
        FlowSolver::new(&laplacian, params.method, params.solver).map_err(solve_error(0))?;
    let mut current = mesh.clone();
    let keeper = params
        .preserve_volume
        .then(|| VolumeKeeper::new(&current, topology));
    let volume_before = keeper.as_ref().map_or(0.0, VolumeKeeper::initial_total);
    // A vertex on a boundary edge is held whatever else it is (non-manifold vertices can have
    // boundary edges too).
    let boundary_fixed = |v: usize| {
        topology.vertex_kind(v) == VertexKind::Isolated
            || (params.fix_boundary && topology.vertex_status()[v].contains(VertexStatus::BOUNDARY))
    };
    let mut report = SmoothReport {
        mean_edge_length: h,
        time_step: dt,
        closed_components: keeper.as_ref().map_or(0, VolumeKeeper::closed_components),
        ..Default::default()
    };
    let mut areas = Vec::new();
    let mut fixed = Vec::new();
    let mut classes: Vec<VertexClass> = Vec::new();
    let mut hoods = None;
    for step in 0..steps {
        if control.cancelled() {
            return Err(SmoothError::Cancelled);
        }
        if step == 0 || params.rebuild_operator {
            areas = fill_stiffness_and_mass(&mut laplacian, &current, topology, &params.ring);
            // A vertex whose faces are all degenerate has no stiffness (its row of L is zero,
            // degenerate faces contribute nothing), and a cluster of vertices that a long step
            // has collapsed together has a vanishing area while degenerate faces cut it off
            // from the rest: either makes M + dt L (numerically) singular, so such vertices
            // stay where they are.
            let min_area = MIN_RELATIVE_AREA * h * h;
            fixed = (0..current.vertex_count())
                .map(|v| boundary_fixed(v) || !(areas[v] > min_area && laplacian.get(v, v) > 0.0))
                .collect();
        }
        let (weights, curves) = match params.method {
            SmoothMethod::Implicit => (None, None),
            SmoothMethod::Anisotropic => {
                let classified = classify_step(
                    &current,
                    topology,
                    params,
                    h,
                    &Mollification {
                        solver: &solver,
                        laplacian: &laplacian,
                        areas: &areas,
                        fixed: &fixed,
                    },
                    &mut hoods,
                    solve_error(step + 1),
                )?;
                let mut w = classified.weights;
                limit_inverse_diffusion(&mut w, &laplacian, &areas, dt);
                let (rows, chain_count) =
                    curve_rows(current.positions(), topology, &classified.classes, &fixed);
                report.chain_vertices = chain_count;
                classes = classified.classes;
                (Some(w), Some(rows))
            }
        };
        let mut positions = current.positions().to_vec();
        let speeds = weights.as_deref();
        let system = StepSystem {
            solver: &solver,
            laplacian: &laplacian,
            areas: &areas,
            fixed: &fixed,
            speeds,
            curves: curves.as_deref(),
        };
        // After every (sub-)step, the closed components get their volume back, or the step is
        // split when it would take half the volume of components that make up a tenth of the
        // mesh, or those components are held.
        let settle = |before: &[[f64; 3]], after: &mut [[f64; 3]], halvings: u32| {
            // A step that flings a vertex many edge lengths has left the stable range of the
            // weighted flow's inverse diffusion (negative weights): take it in halves.
            if halvings > 0 && max_move(before, after) > MAX_STEP_MOVE * h {
                return Settled::Split;
            }
            let Some(keeper) = &keeper else {
                return Settled::Done { holds: 0 };
            };
            let plan = keeper.plan(after, mesh.faces(), &fixed, speeds);
            if plan.held_vertices * SPLIT_HELD_SHARE >= after.len()
                && halvings > 0
                && plan.split_can_help(halvings)
            {
                return Settled::Split;
            }
            keeper.apply(&plan, before, after);
            Settled::Done { holds: plan.held }
        };
        let advanced = system
            .advance(dt, &mut positions, &settle)
            .map_err(solve_error(step + 1))?;
        report.substeps += advanced.substeps;
        report.volume_holds += advanced.holds;
        current.set_positions(positions)?;
        report.steps = step + 1;
        control
            .progress((step + 1) as f64 / (steps as f64 + params.straighten_features as u8 as f64));
    }
    report.fixed_vertices = fixed.iter().filter(|&&f| f).count();
    report.solver = solver.stats();
    if !classes.is_empty() {
        let mut counts = [0; 3];
        for c in &classes {
            counts[*c as usize] += 1;
        }
        report.class_counts = Some(counts);
    }
    let mut positions = current.into_parts().0;
    if params.straighten_features && !classes.is_empty() {
        if control.cancelled() {
            return Err(SmoothError::Cancelled);
        }
        let before = positions.clone();
        report.feature_curve_vertices =
            feature_curves::straighten(&mut positions, topology, &classes, &fixed, dt)
                .map_err(solve_error(steps))?;
        if let Some(keeper) = &keeper {
            report.volume_holds += keeper.restore(&before, &mut positions, mesh.faces(), &fixed);
        }
    }
    report.volume_after = keeper
        .as_ref()
        .map_or(0.0, |k| k.total(&positions, mesh.faces()));
    report.volume_before = volume_before;
    control.progress(1.0);
    Ok(Smoothed { positions, report })
}

/// Vertex areas below this multiple of `h^2` count as vanished (the vertex is held).
const MIN_RELATIVE_AREA: f64 = 1e-10;

/// How many times a step is retried as two steps of half the length.
const MAX_STEP_HALVINGS: u32 = 4;

/// A step that would leave closed components with at least `1 / SPLIT_HELD_SHARE` of the
/// vertices below half their volume is split; smaller such components are held instead (a
/// split costs a factorisation of the whole mesh).
const SPLIT_HELD_SHARE: usize = 10;

/// The check after a (sub-)step: `(before, after, halvings_left)`.
type Settle<'a> = dyn Fn(&[[f64; 3]], &mut [[f64; 3]], u32) -> Settled + 'a;

/// A (sub-)step that moves a vertex farther than this many mean edge lengths is split. A
/// regular step moves vertices by a fraction of an edge (noise) to a few edges (coarse shapes);
/// the anisotropic flow's inverse diffusion, when it turns unstable, flings vertices tens of
/// diagonals away (fandisk, 8 steps at threshold 0.7: 7.4 diagonals in the 8th step).
const MAX_STEP_MOVE: f64 = 8.0;

/// The largest distance between corresponding points.
fn max_move(before: &[[f64; 3]], after: &[[f64; 3]]) -> f64 {
    before
        .par_iter()
        .zip(after)
        .map(|(a, b)| norm(&sub(a, b)))
        .reduce(|| 0.0, f64::max)
}

/// What the check after a (sub-)step decided ([`StepSystem::advance`]).
enum Settled {
    /// The positions are final (the volume restored); `holds` components were held.
    Done { holds: usize },
    /// Retry as two half steps.
    Split,
}

/// What [`StepSystem::advance`] took.
#[derive(Debug, Clone, Copy, Default)]
struct Advanced {
    /// Extra sub-steps.
    substeps: u32,
    /// Components held, summed over the sub-steps.
    holds: usize,
}

impl StepSystem<'_> {
    /// Advances `positions` by `dt`; `settle(before, after, halvings_left)` checks each
    /// (sub-)step's result and restores the volumes. A mesh that a large step has made nearly degenerate
    /// gives cotangents so large that the factorisation breaks down in rounding, and a step
    /// can take more volume than can be given back: the step is then taken as two half steps
    /// with the same operators (a smaller `dt` makes the mass term dominate), up to
    /// [`MAX_STEP_HALVINGS`] times.
    fn advance(
        &self,
        dt: f64,
        positions: &mut [[f64; 3]],
        settle: &Settle<'_>,
    ) -> Result<Advanced, SolveError> {
        self.advance_within(dt, positions, MAX_STEP_HALVINGS, settle)
    }

    fn advance_within(
        &self,
        dt: f64,
        positions: &mut [[f64; 3]],
        halvings: u32,
        settle: &Settle<'_>,
    ) -> Result<Advanced, SolveError> {
        let mut trial = positions.to_vec();
        let solved = self.solve(dt, &mut trial);
        match solved {
            Err(e) if halvings == 0 => return Err(e),
            Ok(()) => {
                if let Settled::Done { holds } = settle(positions, &mut trial, halvings) {
                    positions.copy_from_slice(&trial);
                    return Ok(Advanced { substeps: 0, holds });
                }
            }
            Err(_) => {}
        }
        let first = self.advance_within(0.5 * dt, positions, halvings - 1, settle)?;
        let second = self.advance_within(0.5 * dt, positions, halvings - 1, settle)?;
        Ok(Advanced {
            substeps: 1 + first.substeps + second.substeps,
            holds: first.holds + second.holds,
        })
    }
}

/// What the classification's isotropic pre-mollification step needs.
struct Mollification<'a> {
    solver: &'a FlowSolver,
    laplacian: &'a CsrMatrix,
    areas: &'a [f64],
    fixed: &'a [bool],
}

/// One anisotropic step's classes (after [`thin_edges`]) and weights.
struct Classified {
    classes: Vec<VertexClass>,
    weights: Vec<f64>,
}

/// Classifies the vertices of `current` on its pre-mollified copy ([`WeightParams::mollifier`])
/// and weighs them by the actual surface's curvatures. `hoods` caches the face
/// neighbourhoods of the normal filter across steps; `solve_error` names the step in a failed
/// mollification.
fn classify_step(
    current: &TriMesh,
    topology: &Topology,
    params: &SmoothParams,
    h: f64,
    mollification: &Mollification<'_>,
    hoods: &mut Option<FaceNeighbourhoods>,
    solve_error: impl Fn(SolveError) -> SmoothError,
) -> Result<Classified, SmoothError> {
    let weight_params = &params.weights;
    let with_directions = CurvatureParams {
        ring: params.ring,
        principal_directions: true,
        ..Default::default()
    };
    let mollified = if weight_params.mollify > 0.0 {
        let mut guide = current.positions().to_vec();
        mollification
            .solver
            .mollify(
                mollification.laplacian,
                mollification.areas,
                mollification.fixed,
                weight_params.mollify * h * h,
                &mut guide,
            )
            .map_err(solve_error)?;
        Some(match weight_params.mollifier {
            Mollifier::Linear => guide,
            Mollifier::GuidedNormals => {
                let faces = current.faces();
                let hoods = hoods.get_or_insert_with(|| FaceNeighbourhoods::new(faces, topology));
                let filter = &weight_params.normal_filter;
                let normals = filter_normals(current.positions(), &guide, faces, hoods, filter);
                let mut fitted = current.positions().to_vec();
                let fixed = mollification.fixed;
                fit_vertices(
                    &mut fitted,
                    faces,
                    &normals,
                    topology,
                    fixed,
                    filter.vertex_iterations,
                );
                fitted
            }
        })
    } else {
        None
    };
    let probe = match &mollified {
        Some(positions) => {
            let mut probe = current.clone();
            probe.set_positions(positions.clone())?;
            Some(probe)
        }
        None => None,
    };
    let (mut classifier, actual) = match &probe {
        Some(probe) => {
            let actual_params = CurvatureParams {
                principal_directions: false,
                ..with_directions
            };
            (
                vertex_curvatures(probe, topology, &with_directions),
                vertex_curvatures(current, topology, &actual_params),
            )
        }
        None => {
            let both = vertex_curvatures(current, topology, &with_directions);
            (both.clone(), both)
        }
    };
    if weight_params.estimator != Estimator::Meyer {
        let estimator = EstimatorParams {
            estimator: weight_params.estimator,
            ..Default::default()
        };
        let classified_surface = probe.as_ref().unwrap_or(current);
        apply_estimator(classified_surface, topology, &mut classifier, &estimator);
    }
    let classifier_positions = mollified.as_deref().unwrap_or(current.positions());
    let mut classes = classify(&classifier, weight_params, h);
    thin_edges(&mut classes, &classifier, classifier_positions, topology);
    let weights = class_weights(&classes, &actual, weight_params.min_weight);
    Ok(Classified { classes, weights })
}

/// Backward Euler of inverse diffusion is stable only while the mass dominates the row:
/// `M_ii + dt w_i L_ii > 0` with margin. Negative weights are raised to
/// `-M_ii / (2 dt L_ii)` where the paper's clamp alone would let a row approach singularity
/// (the clamp -0.1 is safe only for `dt < 5 M_ii / L_ii`).
fn limit_inverse_diffusion(weights: &mut [f64], laplacian: &CsrMatrix, areas: &[f64], dt: f64) {
    for (i, w) in weights.iter_mut().enumerate() {
        if *w < 0.0 {
            let l_ii = laplacian.get(i, i);
            if l_ii > 0.0 {
                *w = w.max(-0.5 * areas[i] / (dt * l_ii));
            }
        }
    }
}

/// The Laplacian pattern and values of `mesh`, exposed for benchmarks that solve the same
/// system elsewhere: returns `(L, areas)` of the current positions.
pub fn implicit_system(
    mesh: &TriMesh,
    topology: &Topology,
    ring: &RingParams,
) -> (CsrMatrix, Vec<f64>) {
    let mut laplacian = laplacian_pattern(topology);
    let areas = fill_stiffness_and_mass(&mut laplacian, mesh, topology, ring);
    (laplacian, areas)
}

#[cfg(test)]
mod tests;

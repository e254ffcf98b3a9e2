//! Osculating jets (Cazals and Pouget 2005, "Estimating differential quantities using
//! polynomial fitting of osculating jets"), as CGAL's `Monge_via_jet_fitting` sets them up.
//!
//! At vertex `p` with neighbourhood points `q_k` (the ball of [`super::neighbourhood`], grown
//! by rings to at least `N_d = (d + 1)(d + 2) / 2` points, the centre included):
//!
//! 1. a PCA frame `(x, y, z)` of the points: `z` the covariance's least eigenvector (closed
//!    form, [`super::dense::least_eigenvector_3x3`]), turned to the side of the mesh normal,
//!    `(x, y)` the tangent basis of `z` ([`crate::engine::vector::tangent_basis`]; CGAL takes
//!    the largest eigenvector for `x`, which changes only rounding: the jets of degree `d`
//!    are closed under rotations about `z`);
//! 2. the jet `z = J(x, y) = sum_{i+j<=d} a_ij x^i y^j` fitted by least squares to the points'
//!    coordinates `(q_k - p)` in that frame, divided by the largest distance `s` so that every
//!    monomial is at most 1, with each Vandermonde column scaled to unit norm: by the normal
//!    equations and Cholesky where their pivots are large
//!    ([`super::dense::NormalEquations`]; about four times cheaper), else by Householder QR
//!    ([`super::dense::least_squares`]), which decides rank deficiency;
//! 3. the curvature of the graph of `J` above the origin, from its first and second
//!    fundamental forms with `f_x = a_10`, `f_y = a_01`, `f_xx = 2 a_20`, `f_xy = a_11`,
//!    `f_yy = 2 a_02`: `H = -(E N - 2 F M + G L) / (2 (E G - F^2))` (the minus: the engine's
//!    `H > 0` where the surface bends away from the normal, which is `f_xx < 0` here),
//!    `K = (L N - M^2) / (E G - F^2)`, `k1, k2 = H +- sqrt(H^2 - K)`, and `e1` the tangent
//!    `v_0 X_x + v_1 X_y` with `(II + k1 I) v = 0`.
//!
//! A vertex whose component has fewer than `N_d` vertices, or whose points make the system
//! rank-deficient (all on a line), has no estimate.

use crate::engine::estimators::dense::{
    MAX_UNKNOWNS, NormalEquations, least_eigenvector_3x3, least_squares,
};
use crate::engine::estimators::neighbourhood::Neighbourhood;
use crate::engine::estimators::{Estimate, EstimatorInput, VertexOutcome};
use crate::engine::mesh::{Topology, TriMesh};
use crate::engine::vector::{dot, norm, normalized, sub, tangent_basis};

/// The number of coefficients of a jet of degree `d`, `(d + 1)(d + 2) / 2`.
pub fn coefficient_count(degree: u8) -> usize {
    let d = degree as usize;
    (d + 1) * (d + 2) / 2
}

/// One rayon task's buffers.
struct Scratch {
    ball: Neighbourhood,
    /// The Vandermonde matrix, column-major.
    vandermonde: Vec<f64>,
    heights: Vec<f64>,
    local: Vec<[f64; 3]>,
}

impl Scratch {
    fn new(vertex_count: usize) -> Self {
        Self {
            ball: Neighbourhood::new(vertex_count),
            vandermonde: Vec::new(),
            heights: Vec::new(),
            local: Vec::new(),
        }
    }
}

/// The estimates of every vertex `input.computed` accepts: see the module docs. `radius` in
/// mesh units (0: the one-ring, grown as needed), `degree` from 2 to 4; `input.normals` only
/// orient the PCA frames.
pub(crate) fn estimate(input: &EstimatorInput, degree: u8) -> Vec<Option<VertexOutcome>> {
    assert!((2..=4).contains(&degree));
    let EstimatorInput {
        mesh,
        topology,
        normals,
        ..
    } = *input;
    let h = mesh.mean_edge_length();
    input.per_vertex(Scratch::new, |scratch, v| {
        let Some(mut estimate) = fit_over_ball(input, v, degree, scratch, h) else {
            return (None, scratch.ball.vertices.len());
        };
        // Points that do not determine the jet (a ring of collinear vertices): one more
        // ring, once.
        if estimate.is_none()
            && scratch
                .ball
                .grow_to(topology, scratch.ball.vertices.len() + 1)
        {
            estimate = fit(mesh, &normals[v], v, degree, scratch, h);
        }
        (estimate.map(|(e, _)| e), scratch.ball.vertices.len())
    })
}

/// The jet of `degree` at `v` over the ball of `input.radius` around it, grown by rings to
/// the jet's [`coefficient_count`]; `None` where the component has fewer vertices.
fn fit_over_ball(
    input: &EstimatorInput,
    v: usize,
    degree: u8,
    scratch: &mut Scratch,
    length_scale: f64,
) -> Option<Option<(Estimate, [f64; 3])>> {
    let needed = coefficient_count(degree);
    let ball = &mut scratch.ball;
    ball.gather_ball(input.mesh, input.topology, v as u32, input.radius);
    if ball.vertices.len() < needed && !ball.grow_to(input.topology, needed) {
        return None;
    }
    Some(fit(
        input.mesh,
        &input.normals[v],
        v,
        degree,
        scratch,
        length_scale,
    ))
}

/// The unit normals of degree-2 jets fitted over each vertex's one-ring (grown by rings to
/// six points): the graph's normal `(-f_x, -f_y, 1) / w` above the vertex, on the side of
/// `normals` (the angle-weighted ones), which stay where the fit fails. Second-order accurate
/// on smooth surfaces, regular or not, where the angle-weighted normal is first-order only
/// (its error, divided by an edge length, is an error in every curvature computed from
/// normal differences): the normals the corrected measures and Rusinkiewicz's tensors use.
pub fn fitted_normals(mesh: &TriMesh, topology: &Topology, normals: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let h = mesh.mean_edge_length();
    let input = EstimatorInput {
        mesh,
        topology,
        normals,
        radius: 0.0,
        computed: &|v: usize| normals[v][0].is_finite(),
    };
    input
        .per_vertex(Scratch::new, |scratch, v| {
            let normal = fit_over_ball(&input, v, 2, scratch, h).flatten();
            // The normal travels in `e1`; the rest of the estimate is unused here.
            let estimate = normal.map(|(_, n)| Estimate::from_principal(0.0, 0.0, n, h));
            (estimate, 0)
        })
        .into_iter()
        .zip(normals)
        .map(|(outcome, fallback)| match outcome {
            Some((Some(e), _)) => e.e1,
            _ => *fallback,
        })
        .collect()
}

/// The jet fit at vertex `v` over `scratch.ball`'s points, and the jet's unit normal.
fn fit(
    mesh: &TriMesh,
    mesh_normal: &[f64; 3],
    v: usize,
    degree: u8,
    scratch: &mut Scratch,
    length_scale: f64,
) -> Option<(Estimate, [f64; 3])> {
    let positions = mesh.positions();
    let p = &positions[v];
    let count = scratch.ball.vertices.len();
    // The points' offsets from p, read once: the centroid, the covariance, the largest
    // distance `s` and (below, in place) the local coordinates all come from them.
    scratch.local.clear();
    let mut centroid = [0.0; 3];
    let mut s: f64 = 0.0;
    for &j in &scratch.ball.vertices {
        let d = sub(&positions[j as usize], p);
        s = s.max(norm(&d));
        for k in 0..3 {
            centroid[k] += d[k];
        }
        scratch.local.push(d);
    }
    if !(s > 0.0) {
        return None;
    }
    centroid.iter_mut().for_each(|c| *c /= count as f64);
    // PCA frame of the points about their centroid.
    let mut covariance = [[0.0; 3]; 3];
    for q in &scratch.local {
        let d = sub(q, &centroid);
        for r in 0..3 {
            for c in 0..3 {
                covariance[r][c] += d[r] * d[c];
            }
        }
    }
    let mut ez = least_eigenvector_3x3(&covariance).unwrap_or(*mesh_normal);
    if dot(&ez, mesh_normal) < 0.0 {
        ez = ez.map(|c| -c);
    }
    // Points spread in every direction (a tiny closed component, a sharp tip) give a PCA
    // normal unrelated to the surface's, over which the points are no height field: the mesh
    // normal is the better frame there.
    if dot(&ez, mesh_normal) < 0.5 {
        ez = *mesh_normal;
    }
    // Any tangent basis: the jet's space of polynomials is invariant under rotations about
    // `ez`, so its curvatures and directions do not depend on `ex` (up to rounding).
    let (ex, ey) = tangent_basis(&ez);
    // Local coordinates about p, scaled so that the farthest point is at distance 1.
    for q in &mut scratch.local {
        *q = [dot(q, &ex) / s, dot(q, &ey) / s, dot(q, &ez) / s];
    }
    let a = match degree {
        2 => solve_jet::<6>(scratch, degree),
        3 => solve_jet::<10>(scratch, degree),
        _ => solve_jet::<15>(scratch, degree),
    }?;
    // Unscaled: z = s J'(x / s, y / s), so a_ij = a'_ij s^(1 - i - j). Columns in degree order:
    // 1, x, y, x^2, xy, y^2, ...
    let (fx, fy) = (a[1], a[2]);
    let (fxx, fxy, fyy) = (2.0 * a[3] / s, a[4] / s, 2.0 * a[5] / s);
    let (e, f, g) = (1.0 + fx * fx, fx * fy, 1.0 + fy * fy);
    let w = (1.0 + fx * fx + fy * fy).sqrt();
    let (l, m, n) = (fxx / w, fxy / w, fyy / w);
    let det = e * g - f * f;
    let mean_curvature = -(e * n - 2.0 * f * m + g * l) / (2.0 * det);
    let gaussian_curvature = (l * n - m * m) / det;
    let root = (mean_curvature * mean_curvature - gaussian_curvature)
        .max(0.0)
        .sqrt();
    let k1 = mean_curvature + root;
    // (II - kappa I) v = 0 for the standard-sign curvature kappa = -k1.
    let kappa = -k1;
    let (r0, r1) = (
        [l - kappa * e, m - kappa * f],
        [m - kappa * f, n - kappa * g],
    );
    let candidates = [[r0[1], -r0[0]], [r1[1], -r1[0]]];
    let [v0, v1] =
        if candidates[0][0].hypot(candidates[0][1]) >= candidates[1][0].hypot(candidates[1][1]) {
            candidates[0]
        } else {
            candidates[1]
        };
    let tangent = [v0, v1, v0 * fx + v1 * fy];
    let world: [f64; 3] =
        std::array::from_fn(|k| tangent[0] * ex[k] + tangent[1] * ey[k] + tangent[2] * ez[k]);
    let e1 = normalized(&world).unwrap_or(ex);
    let normal: [f64; 3] = std::array::from_fn(|k| (ez[k] - fx * ex[k] - fy * ey[k]) / w);
    Estimate::from_mean_and_gaussian(mean_curvature, gaussian_curvature, e1, length_scale)
        .map(|e| (e, normal))
}

/// The monomials `x^i y^j`, `i + j <= degree`, in degree order (`1, x, y, x^2, xy, y^2, ..`):
/// the first `N` of them.
#[inline]
fn monomials<const N: usize>(x: f64, y: f64, degree: u8) -> [f64; N] {
    let x_powers: [f64; 5] = std::array::from_fn(|k| x.powi(k as i32));
    let y_powers: [f64; 5] = std::array::from_fn(|k| y.powi(k as i32));
    let mut out = [0.0; N];
    let mut c = 0;
    for total in 0..=degree as usize {
        for j in 0..=total {
            out[c] = x_powers[total - j] * y_powers[j];
            c += 1;
        }
    }
    out
}

/// The jet's coefficients (degree order, `N = (d + 1)(d + 2) / 2` of them) fitted to the
/// scaled local points `scratch.local`: by the normal equations where they are well
/// conditioned (nearly always: one pass over the points, no matrix), else by QR on the
/// Vandermonde matrix, which also decides rank deficiency (`None`). `None` too where a
/// monomial is zero up to rounding at every point
/// ([`NormalEquations::has_negligible_column`]): the caller then tries one more ring.
fn solve_jet<const N: usize>(scratch: &mut Scratch, degree: u8) -> Option<[f64; MAX_UNKNOWNS]> {
    let mut equations = NormalEquations::<N>::new();
    for q in &scratch.local {
        equations.add_row(&monomials::<N>(q[0], q[1], degree), q[2]);
    }
    if equations.has_negligible_column() {
        return None;
    }
    if let Some(solution) = equations.solve() {
        let mut a = [0.0; MAX_UNKNOWNS];
        a[..N].copy_from_slice(&solution);
        return Some(a);
    }
    let count = scratch.local.len();
    scratch.vandermonde.clear();
    scratch.vandermonde.resize(count * N, 0.0);
    scratch.heights.clear();
    for (r, q) in scratch.local.iter().enumerate() {
        for (c, m) in monomials::<N>(q[0], q[1], degree).into_iter().enumerate() {
            scratch.vandermonde[c * count + r] = m;
        }
        scratch.heights.push(q[2]);
    }
    least_squares(&mut scratch.vandermonde, &mut scratch.heights, count, N)
}

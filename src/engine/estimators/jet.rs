//! Osculating jets (Cazals and Pouget 2005, "Estimating differential quantities using
//! polynomial fitting of osculating jets"), as CGAL's `Monge_via_jet_fitting` sets them up.
//!
//! At vertex `p` with neighbourhood points `q_k` (the ball of [`super::neighbourhood`], grown
//! by rings to at least `N_d = (d + 1)(d + 2) / 2` points, the centre included):
//!
//! 1. a PCA frame `(x, y, z)` of the points: `z` the covariance's least eigenvector
//!    ([`super::dense::least_eigenvector_3x3`]), turned to the side of the mesh normal,
//!    `(x, y)` the tangent basis of `z` ([`crate::engine::vector::tangent_basis`]; CGAL takes
//!    the largest eigenvector for `x`, which changes only rounding: the jets of degree `d`
//!    are closed under rotations about `z`);
//! 2. the jet `z = J(x, y) = sum_{i+j<=d} a_ij x^i y^j` fitted by least squares to the points'
//!    coordinates `(q_k - p)` in that frame, divided by the largest distance `s` so that every
//!    monomial is at most 1, with each Vandermonde column scaled to unit norm: by the normal
//!    equations and Cholesky where their pivots are large
//!    ([`super::dense::NormalEquations`]; about four times cheaper; the Gram matrix from the
//!    points' power sums `sum x^a y^b`, 45 a point for degree 4 where its entries are 120
//!    products), else by Householder QR ([`super::dense::least_squares`]), which decides
//!    rank deficiency;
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
use crate::engine::estimators::jet_lanes::{jet_coefficients_degree_2, nested_coefficients};
use crate::engine::estimators::neighbourhood::{
    Neighbourhood, side_by_every_face, vertex_normal_by_angle,
};
use crate::engine::estimators::visit::{VisitOrder, per_vertex_groups};
use crate::engine::estimators::{Estimate, EstimatorInput, VertexOutcome};
use crate::engine::mesh::{Topology, TriMesh};
use crate::engine::operators::curvature::lane_math::LANES;
use crate::engine::vector::{dot, norm2, normalized, sub, tangent_basis};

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
    /// The local coordinates of each lane's vertex, for [`nested_coefficients`].
    lane_locals: [Vec<[f64; 3]>; LANES],
}

impl Scratch {
    fn new(vertex_count: usize) -> Self {
        Self {
            ball: Neighbourhood::new(vertex_count),
            vandermonde: Vec::new(),
            heights: Vec::new(),
            local: Vec::new(),
            lane_locals: std::array::from_fn(|_| Vec::new()),
        }
    }
}

/// The estimates of every vertex `input.computed` accepts whose angle-weighted normal is
/// defined: see the module docs. `radius` in mesh units (0: the one-ring, grown as needed),
/// `degree` from 2 to 4. The angle-weighted normals only orient the PCA frames: read from
/// `input.normals` where it has them, else computed only where the faces do not decide
/// ([`MeshNormal`]), with the same bits. Degree 2 (the default) fits four vertices at a time
/// ([`degree_2_group`], the same bits as [`estimate_at`]).
pub(crate) fn estimate(input: &EstimatorInput, degree: u8) -> Vec<Option<VertexOutcome>> {
    assert!((2..=4).contains(&degree));
    if degree == 2 {
        return input.per_vertex_groups(Scratch::new, |scratch, group| {
            degree_2_group(input, group, scratch)
        });
    }
    input.per_vertex(Scratch::new, |scratch, v| {
        estimate_at(input, v, degree, scratch, &mut MeshNormal::new(input, v))
    })
}

/// The mesh normal a vertex's PCA frame is turned to (step 1 of the module docs): the
/// vertex's angle-weighted normal ([`super::vertex_normals_by_angle`]), read from
/// `input.normals` where given (the public [`fitted_normals`] and [`nested_fitted_normals`]
/// take them), else computed the first time a frame or a fallback needs it. The estimator
/// pass gives none and mostly needs none: where every face around the vertex is within 60
/// degrees of one side of the PCA normal ([`side_by_every_face`]), the faces decide the side
/// and the rule of [`MeshNormal::orient`] keeps the PCA normal, as the angle-weighted normal
/// would (on a million-vertex sphere, the pass over every vertex's normal was a fifth of
/// `jet`'s time). The frames are the same to the bit either way.
#[derive(Clone, Copy)]
struct MeshNormal<'a> {
    mesh: &'a TriMesh,
    topology: &'a Topology,
    v: usize,
    /// The normal, once read or computed (NaN where undefined).
    known: Option<[f64; 3]>,
    /// Whether the faces decided a frame's side, which proves the normal defined.
    decided_by_faces: bool,
}

impl<'a> MeshNormal<'a> {
    /// Vertex `v`'s: `input.normals[v]` where given, else computed when needed.
    fn new(input: &EstimatorInput<'a>, v: usize) -> Self {
        Self {
            mesh: input.mesh,
            topology: input.topology,
            v,
            known: input.normals.get(v).copied(),
            decided_by_faces: false,
        }
    }

    /// The normal, computed here if not yet known.
    fn value(&mut self) -> [f64; 3] {
        let Self {
            mesh, topology, v, ..
        } = *self;
        *self
            .known
            .get_or_insert_with(|| vertex_normal_by_angle(mesh, topology, v))
    }

    /// The PCA normal `ez` (the covariance's least eigenvector; `None` where it has none)
    /// turned to the normal's side, or the normal itself where `ez` is none or more than 60
    /// degrees from it: points spread in every direction (a tiny closed component, a sharp
    /// tip) give a PCA normal unrelated to the surface's, over which the points are no height
    /// field, and the mesh normal is the better frame there.
    fn orient(&mut self, ez: Option<[f64; 3]>) -> [f64; 3] {
        if self.known.is_none()
            && let Some(ez) = ez
            && let Some(side) = side_by_every_face(self.mesh, self.topology, self.v, &ez)
        {
            self.decided_by_faces = true;
            return if side > 0.0 { ez } else { ez.map(|c| -c) };
        }
        let normal = self.value();
        let mut ez = ez.unwrap_or(normal);
        if dot(&ez, &normal) < 0.0 {
            ez = ez.map(|c| -c);
        }
        if dot(&ez, &normal) < 0.5 {
            ez = normal;
        }
        ez
    }

    /// Whether the normal is defined (computed here where nothing has shown it yet).
    fn is_defined(&mut self) -> bool {
        self.decided_by_faces || self.value().iter().all(|c| c.is_finite())
    }

    /// Whether the normal is known, and undefined.
    fn is_known_undefined(&self) -> bool {
        self.known.is_some_and(|n| !n.iter().all(|c| c.is_finite()))
    }
}

/// The estimate at `v` and its neighbourhood's size, one vertex at a time: the jet over the
/// ball ([`fit_over_ball`]), and where it gives none (points that do not determine the jet,
/// such as a ring of collinear vertices, or a curvature that is not finite) once more over
/// one more ring. `None` where `v`'s mesh normal (`normal`) is undefined: no estimate is made.
fn estimate_at(
    input: &EstimatorInput,
    v: usize,
    degree: u8,
    scratch: &mut Scratch,
    normal: &mut MeshNormal,
) -> Option<VertexOutcome> {
    let EstimatorInput {
        mesh,
        topology,
        mean_edge_length: h,
        ..
    } = *input;
    if normal.is_known_undefined() {
        return None;
    }
    let Some(mut estimate) = fit_over_ball(input, v, degree, scratch, h, normal) else {
        return normal
            .is_defined()
            .then_some((None, scratch.ball.vertices.len()));
    };
    if estimate.is_none()
        && scratch
            .ball
            .grow_to(topology, scratch.ball.vertices.len() + 1)
    {
        estimate = fit(mesh, normal, v, degree, scratch, h);
    }
    normal
        .is_defined()
        .then_some((estimate, scratch.ball.vertices.len()))
}

/// [`estimate_at`] with degree 2 at each vertex of `group` (at most [`LANES`]): the balls and
/// frames one by one, the fits together, one a lane ([`jet_coefficients_degree_2`], the same
/// bits), and [`estimate_at`] itself at every vertex off that path (no frame, a lane the fit
/// declines, a curvature that is not finite), which recomputes the vertex from its ball.
fn degree_2_group(
    input: &EstimatorInput,
    group: &[usize],
    scratch: &mut Scratch,
) -> [Option<VertexOutcome>; LANES] {
    let mut out = [None; LANES];
    let mut frames: [Option<(Frame, usize, MeshNormal)>; LANES] = [None; LANES];
    for (i, &v) in group.iter().enumerate() {
        scratch.lane_locals[i].clear();
        let mut normal = MeshNormal::new(input, v);
        if !gather_jet_ball(input, v, input.radius, coefficient_count(2), scratch) {
            out[i] = normal
                .is_defined()
                .then_some((None, scratch.ball.vertices.len()));
            continue;
        }
        let size = scratch.ball.vertices.len();
        match local_frame(input.mesh, &mut normal, v, scratch) {
            Some(frame) if !normal.is_known_undefined() => {
                std::mem::swap(&mut scratch.local, &mut scratch.lane_locals[i]);
                frames[i] = Some((frame, size, normal));
            }
            _ => out[i] = estimate_at(input, v, 2, scratch, &mut normal),
        }
    }
    let coefficients =
        jet_coefficients_degree_2(std::array::from_fn(|i| scratch.lane_locals[i].as_slice()));
    for (i, &v) in group.iter().enumerate() {
        let Some((frame, size, mut normal)) = frames[i] else {
            continue;
        };
        let estimate = coefficients[i].and_then(|c| {
            curvature_of_jet(&frame, &in_degree_order::<0>(&c), input.mean_edge_length)
        });
        out[i] = match estimate {
            Some(estimate) => normal.is_defined().then_some((Some(estimate), size)),
            None => estimate_at(input, v, 2, scratch, &mut normal),
        };
    }
    out
}

/// Gathers the ball of `radius` (mesh units; 0: the one-ring) around `v` into `scratch.ball`,
/// grown by rings to `needed` points; `false` where the component has fewer.
fn gather_jet_ball(
    input: &EstimatorInput,
    v: usize,
    radius: f64,
    needed: usize,
    scratch: &mut Scratch,
) -> bool {
    let ball = &mut scratch.ball;
    ball.gather_ball(input.mesh, input.topology, v as u32, radius);
    ball.vertices.len() >= needed || ball.grow_to(input.topology, needed)
}

/// The jet of `degree` at `v` over the ball of `input.radius` around it, grown by rings to
/// the jet's [`coefficient_count`]; `None` where the component has fewer vertices.
fn fit_over_ball(
    input: &EstimatorInput,
    v: usize,
    degree: u8,
    scratch: &mut Scratch,
    length_scale: f64,
    normal: &mut MeshNormal,
) -> Option<Option<Estimate>> {
    if !gather_jet_ball(input, v, input.radius, coefficient_count(degree), scratch) {
        return None;
    }
    Some(fit(input.mesh, normal, v, degree, scratch, length_scale))
}

/// The unit normals of degree-2 jets fitted over each vertex's one-ring (grown by rings to
/// six points): the graph's normal `(-f_x, -f_y, 1) / w` above the vertex, on the side of
/// `normals` (the angle-weighted ones), which stay where the fit fails. Second-order accurate
/// on smooth surfaces, regular or not, where the angle-weighted normal is first-order only
/// (its error, divided by an edge length, is an error in every curvature computed from
/// normal differences): the normals Rusinkiewicz's tensors use. [`nested_fitted_normals`]
/// are more accurate, and slower: the corrected measures' (docs/accuracy.md).
pub fn fitted_normals(mesh: &TriMesh, topology: &Topology, normals: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let order = VisitOrder::face_first(mesh);
    fitted_normals_at_scale(mesh, topology, normals, mesh.mean_edge_length(), &order)
}

/// [`fitted_normals`] with the mesh's mean edge length `h` given (the estimator pass has it),
/// and `normals` empty where the angle-weighted normals are not at hand: each vertex's is then
/// computed only where its frame or its fallback needs it ([`MeshNormal`]), with the same bits.
pub(crate) fn fitted_normals_at_scale(
    mesh: &TriMesh,
    topology: &Topology,
    normals: &[[f64; 3]],
    h: f64,
    order: &VisitOrder,
) -> Vec<[f64; 3]> {
    normals_in_groups(mesh, topology, normals, h, order, one_ring_normals_of_group)
}

/// `of_group(input, group, scratch)` over the vertices in groups of up to [`LANES`] of `order`
/// ([`per_vertex_groups`]), with the fitted normals' input ([`normals_input`]).
fn normals_in_groups(
    mesh: &TriMesh,
    topology: &Topology,
    normals: &[[f64; 3]],
    h: f64,
    order: &VisitOrder,
    of_group: impl Fn(&EstimatorInput, &[usize], &mut Scratch) -> [[f64; 3]; LANES] + Sync + Send,
) -> Vec<[f64; 3]> {
    let input = normals_input(mesh, topology, normals, h, order);
    let vertex_count = mesh.vertex_count();
    per_vertex_groups(
        order,
        || Scratch::new(vertex_count),
        |scratch, group| of_group(&input, group, scratch),
    )
}

/// [`one_ring_normal`] at the vertices of `group` ([`fitted_normals_of_group`]), every one
/// with its frame fitted in the lanes ([`jet_coefficients_degree_2`], the same bits).
fn one_ring_normals_of_group(
    input: &EstimatorInput,
    group: &[usize],
    scratch: &mut Scratch,
) -> [[f64; 3]; LANES] {
    fitted_normals_of_group(
        input,
        group,
        scratch,
        one_ring_frame,
        |_| true,
        |local| jet_coefficients_degree_2(local).map(|c| c.map(|c| in_degree_order::<0>(&c))),
        |frame, _, scratch| solve_jet::<6, 2, 0>(scratch).and_then(|a| jet_normal(frame, &a)),
    )
}

/// The fitted normals of the vertices of `group` (at most [`LANES`]): at each vertex whose
/// angle-weighted normal ([`MeshNormal`]: read or computed) is defined, the normal of the jet
/// fitted in the vertex's frame (`frame_at`: the frame, its points besides the vertex, their
/// coordinates left in `scratch.local`), and that angle-weighted normal elsewhere and where
/// the fit gives none.
/// The vertices with `in_lanes(points)` are fitted together, one a lane (`lanes`: each lane's
/// coefficients in degree order, `None` where it declines), the others and the lanes declined
/// one by one (`one_by_one`, the scalar path, whose bits the lanes give).
fn fitted_normals_of_group(
    input: &EstimatorInput,
    group: &[usize],
    scratch: &mut Scratch,
    frame_at: impl Fn(&EstimatorInput, usize, &mut Scratch, &mut MeshNormal) -> Option<(Frame, usize)>,
    in_lanes: impl Fn(usize) -> bool,
    lanes: impl Fn([&[[f64; 3]]; LANES]) -> [Option<[f64; MAX_UNKNOWNS]>; LANES],
    one_by_one: impl Fn(&Frame, usize, &mut Scratch) -> Option<[f64; 3]>,
) -> [[f64; 3]; LANES] {
    let mut out = [[0.0; 3]; LANES];
    let mut frames: [Option<(Frame, usize, MeshNormal)>; LANES] = [None; LANES];
    for (i, &v) in group.iter().enumerate() {
        scratch.lane_locals[i].clear();
        let mut normal = MeshNormal::new(input, v);
        if normal.is_known_undefined() {
            out[i] = normal.value();
            continue;
        }
        let frame = frame_at(input, v, scratch, &mut normal);
        // The angle-weighted normal undefined (found by the frame): no fit, as above.
        out[i] = match frame {
            _ if normal.is_known_undefined() => normal.value(),
            Some((frame, points)) if in_lanes(points) => {
                std::mem::swap(&mut scratch.local, &mut scratch.lane_locals[i]);
                frames[i] = Some((frame, points, normal));
                continue;
            }
            Some((frame, points)) => {
                one_by_one(&frame, points, scratch).unwrap_or_else(|| normal.value())
            }
            None => normal.value(),
        };
    }
    let coefficients = lanes(std::array::from_fn(|i| scratch.lane_locals[i].as_slice()));
    for i in 0..group.len() {
        let Some((frame, points, mut normal)) = frames[i] else {
            continue;
        };
        let fitted = match coefficients[i] {
            Some(a) => jet_normal(&frame, &a),
            None => {
                std::mem::swap(&mut scratch.local, &mut scratch.lane_locals[i]);
                one_by_one(&frame, points, scratch)
            }
        };
        out[i] = fitted.unwrap_or_else(|| normal.value());
    }
    out
}

/// The unit normals of jets fitted through each vertex over its two rings (the one-ring and
/// one more whole ring, grown further to 15 points where needed), of degree 4 or 3 as a
/// nested-model F-test chooses at each vertex ([`nested_normal`]), on the side of `normals`
/// (the angle-weighted ones), which stay where the fit fails: the normals `icc` interpolates.
/// Several times more accurate than [`fitted_normals`] on clean surfaces, regular or not
/// (degree 4 chosen), about as accurate under noise (degree 3); measured in
/// docs/estimators-log.md ("Jets through the vertex and centred weights").
pub fn nested_fitted_normals(
    mesh: &TriMesh,
    topology: &Topology,
    normals: &[[f64; 3]],
) -> Vec<[f64; 3]> {
    let order = VisitOrder::face_first(mesh);
    nested_fitted_normals_at_scale(mesh, topology, normals, mesh.mean_edge_length(), &order)
}

/// [`nested_fitted_normals`] with the mesh's mean edge length `h` given, and `normals` empty
/// where the angle-weighted normals are not at hand (as [`fitted_normals_at_scale`]).
pub(crate) fn nested_fitted_normals_at_scale(
    mesh: &TriMesh,
    topology: &Topology,
    normals: &[[f64; 3]],
    h: f64,
    order: &VisitOrder,
) -> Vec<[f64; 3]> {
    normals_in_groups(mesh, topology, normals, h, order, nested_normals_of_group)
}

/// [`nested_normal`] at the vertices of `group` ([`fitted_normals_of_group`]): those with more
/// than [`NESTED_FULL`] points fitted in the lanes ([`nested_coefficients`], the same bits).
fn nested_normals_of_group(
    input: &EstimatorInput,
    group: &[usize],
    scratch: &mut Scratch,
) -> [[f64; 3]; LANES] {
    fitted_normals_of_group(
        input,
        group,
        scratch,
        two_ring_frame,
        |points| points > NESTED_FULL,
        |local| nested_coefficients(local).map(|c| c.map(|c| in_degree_order::<1>(&c))),
        nested_normal_in_frame,
    )
}

/// `normal(input, v, scratch)` at every vertex whose `normals[v]` is defined, `normals[v]`
/// where it is not or `normal` gives none, one vertex at a time: the scalar reference of the
/// fitted normals' tests.
#[cfg(test)]
fn normals_by(
    mesh: &TriMesh,
    topology: &Topology,
    normals: &[[f64; 3]],
    h: f64,
    order: &VisitOrder,
    normal: impl Fn(&EstimatorInput, usize, &mut Scratch) -> Option<[f64; 3]> + Sync + Send,
) -> Vec<[f64; 3]> {
    let input = normals_input(mesh, topology, normals, h, order);
    let vertex_count = mesh.vertex_count();
    crate::engine::estimators::visit::per_vertex_values(
        order,
        || Scratch::new(vertex_count),
        |scratch, v| {
            let fallback = normals[v];
            if !fallback[0].is_finite() {
                return fallback;
            }
            normal(&input, v, scratch).unwrap_or(fallback)
        },
    )
}

/// What the fitted normals' passes read: every vertex, the one-ring as the starting
/// neighbourhood, `normals` (the angle-weighted ones, or none: [`MeshNormal`] computes them
/// where needed) to orient the frames and to fall back on.
fn normals_input<'a>(
    mesh: &'a TriMesh,
    topology: &'a Topology,
    normals: &'a [[f64; 3]],
    h: f64,
    order: &'a VisitOrder,
) -> EstimatorInput<'a> {
    fn every_vertex(_: usize) -> bool {
        true
    }
    EstimatorInput {
        mesh,
        topology,
        normals,
        radius: 0.0,
        mean_edge_length: h,
        computed: &every_vertex,
        order,
    }
}

/// The unit normal of the degree-2 jet over `v`'s one-ring, grown by rings to six points
/// (see [`fitted_normals`]); `None` where the component has fewer or the fit fails. One vertex
/// at a time: the scalar path, which [`fitted_normals`] follows four vertices at a time
/// ([`one_ring_normals_of_group`]), and the reference the tests hold it to, bit for bit.
#[cfg(test)]
fn one_ring_normal(input: &EstimatorInput, v: usize, scratch: &mut Scratch) -> Option<[f64; 3]> {
    let (frame, _) = one_ring_frame(input, v, scratch, &mut MeshNormal::new(input, v))?;
    let a = solve_jet::<6, 2, 0>(scratch)?;
    jet_normal(&frame, &a)
}

/// [`one_ring_normal`]'s neighbourhood and frame: `v`'s one-ring (grown by rings to six points)
/// in `scratch.ball`, the local coordinates in `scratch.local`, and the number of points
/// besides the vertex; `None` where the component has fewer points or there is no frame.
fn one_ring_frame(
    input: &EstimatorInput,
    v: usize,
    scratch: &mut Scratch,
    normal: &mut MeshNormal,
) -> Option<(Frame, usize)> {
    if !gather_jet_ball(input, v, 0.0, coefficient_count(2), scratch) {
        return None;
    }
    let points = scratch.ball.vertices.len() - 1;
    Some((local_frame(input.mesh, normal, v, scratch)?, points))
}

/// The unit normal `(-f_x, -f_y, 1) / w` of the jet `a` (degree order) in `frame`.
fn jet_normal(frame: &Frame, a: &[f64; MAX_UNKNOWNS]) -> Option<[f64; 3]> {
    let Frame { ex, ey, ez, .. } = frame;
    let (fx, fy) = (a[1], a[2]);
    let w = (1.0 + fx * fx + fy * fy).sqrt();
    let normal: [f64; 3] = std::array::from_fn(|k| (ez[k] - fx * ex[k] - fy * ey[k]) / w);
    normal.iter().all(|c| c.is_finite()).then_some(normal)
}

/// The unknowns of the nested jets through the vertex of [`nested_normal`]: degree 3 (9)
/// inside degree 4 (14); the constant term is 0.
pub(super) const NESTED_LEADING: usize = 9;
pub(super) const NESTED_FULL: usize = 14;

/// `F(5, d)`'s 99 % quantiles for `d = 1..=64` residual degrees of freedom (scipy's
/// `f.ppf(0.99, 5, d)`, 4 digits); beyond 64, the last (3.318, above the limit
/// `chi2(5)`'s 99 % quantile / 5 = 3.017: a little stricter than the test's level).
pub(super) const F_QUANTILE_99: [f64; 64] = [
    5764.0, 99.3, 28.24, 15.52, 10.97, 8.746, 7.46, 6.632, 6.057, 5.636, 5.316, 5.064, 4.862,
    4.695, 4.556, 4.437, 4.336, 4.248, 4.171, 4.103, 4.042, 3.988, 3.939, 3.895, 3.855, 3.818,
    3.785, 3.754, 3.725, 3.699, 3.675, 3.652, 3.63, 3.611, 3.592, 3.574, 3.558, 3.542, 3.528,
    3.514, 3.501, 3.488, 3.476, 3.465, 3.454, 3.444, 3.434, 3.425, 3.416, 3.408, 3.4, 3.392, 3.384,
    3.377, 3.37, 3.363, 3.357, 3.351, 3.345, 3.339, 3.333, 3.328, 3.323, 3.318,
];

/// The unit normal at `v` of the jet fitted through `v` over its two rings (see
/// [`nested_fitted_normals`]): `z = J(x, y)` with no constant term, so the graph passes
/// through the vertex, which lies on the surface (a free constant term absorbs part of the
/// slope on an irregular neighbourhood). Degree 4 and degree 3 from one factorisation of
/// degree 4's normal equations ([`NormalEquations::solve_nested`]), degree 4's taken where
/// its five extra terms are significant, `F = ((RSS_3 - RSS_4) / 5) / (RSS_4 / (m - 14))`
/// above the 99 % quantile of `F(5, m - 14)` for `m` points besides the vertex (its own row
/// is zero: it constrains nothing), else degree 3's. With `m = 14` degree 4 interpolates and
/// the test has no residual to go by: degree 3 (the model that does not fit the points' noise
/// exactly), as with 9 to 13 points; degree 2 (5 unknowns) with 5 to 8; none below. Degree 3
/// also where the extra terms are ill-determined (an extra pivot of the equilibrated Cholesky
/// below its threshold, or an extra monomial zero up to rounding at every point), and by QR
/// where the degree-3 block is ill conditioned ([`solve_jet`]). One vertex at a time: the
/// scalar path, which [`nested_fitted_normals`] follows four vertices at a time where it can
/// ([`nested_normals_of_group`]), and the reference the tests hold it to, bit for bit.
#[cfg(test)]
fn nested_normal(input: &EstimatorInput, v: usize, scratch: &mut Scratch) -> Option<[f64; 3]> {
    let (frame, points) = two_ring_frame(input, v, scratch, &mut MeshNormal::new(input, v))?;
    nested_normal_in_frame(&frame, points, scratch)
}

/// [`nested_normal`]'s neighbourhood and frame: `v`'s two rings (grown to 15 points where
/// needed) in `scratch.ball`, their local coordinates in `scratch.local`, and the number of
/// points besides the vertex; `None` with fewer than 5 or no frame.
fn two_ring_frame(
    input: &EstimatorInput,
    v: usize,
    scratch: &mut Scratch,
    normal: &mut MeshNormal,
) -> Option<(Frame, usize)> {
    let ball = &mut scratch.ball;
    ball.gather_ball(input.mesh, input.topology, v as u32, 0.0);
    ball.grow_to(input.topology, ball.vertices.len() + 1);
    if ball.vertices.len() <= NESTED_FULL {
        ball.grow_to(input.topology, NESTED_FULL + 1);
    }
    let points = ball.vertices.len() - 1;
    if points < coefficient_count(2) - 1 {
        return None;
    }
    let frame = local_frame(input.mesh, normal, v, scratch)?;
    Some((frame, points))
}

/// [`nested_normal`]'s fit of the `points` in `scratch.local`, in `frame` (the scalar path).
fn nested_normal_in_frame(frame: &Frame, points: usize, scratch: &mut Scratch) -> Option<[f64; 3]> {
    let a = if points < NESTED_LEADING {
        solve_jet::<5, 2, 1>(scratch)?
    } else if points <= NESTED_FULL {
        solve_jet::<9, 3, 1>(scratch)?
    } else {
        let equations = normal_equations::<NESTED_FULL, 4, 1>(&scratch.local);
        let nested = match equations.negligible_column() {
            Some(k) if k < NESTED_LEADING => return None,
            Some(_) => None,
            None => {
                let zz: f64 = scratch.local.iter().map(|q| q[2] * q[2]).sum();
                let threshold = F_QUANTILE_99[(points - NESTED_FULL).min(64) - 1];
                let extra_terms = (NESTED_FULL - NESTED_LEADING) as f64;
                equations.solve_nested::<NESTED_LEADING>(|extra, explained| {
                    // RSS_4 by cancellation: clamped at 0 (F infinite: degree 4).
                    let rss_full = (zz - explained).max(0.0);
                    extra * (points - NESTED_FULL) as f64 > threshold * extra_terms * rss_full
                })
            }
        };
        match nested {
            Some((coefficients, _)) => in_degree_order::<1>(&coefficients),
            None => solve_jet::<9, 3, 1>(scratch)?,
        }
    };
    jet_normal(frame, &a)
}

/// A jet's coefficients `a` in degree order from the solution `c` of its unknowns, which
/// start at monomial `C` (`C = 1`, a jet through the vertex: `a[0] = 0`); zero beyond them.
fn in_degree_order<const C: usize>(c: &[f64]) -> [f64; MAX_UNKNOWNS] {
    let mut a = [0.0; MAX_UNKNOWNS];
    a[C..C + c.len()].copy_from_slice(c);
    a
}

/// A jet's frame at a vertex: the PCA normal `ez`, a tangent basis `(ex, ey)` and the scale
/// `s`, the largest distance of a point from the vertex.
#[derive(Clone, Copy)]
struct Frame {
    ex: [f64; 3],
    ey: [f64; 3],
    ez: [f64; 3],
    s: f64,
}

/// The frame of `scratch.ball`'s points about vertex `v` (steps 1 and 2 of the module docs),
/// with the points' coordinates in it, divided by `s`, left in `scratch.local`; `None` where
/// every point is at the vertex.
fn local_frame(
    mesh: &TriMesh,
    mesh_normal: &mut MeshNormal,
    v: usize,
    scratch: &mut Scratch,
) -> Option<Frame> {
    let positions = mesh.positions();
    let p = &positions[v];
    let count = scratch.ball.vertices.len();
    // The points' offsets from p, read once: the centroid, the covariance, the largest
    // distance `s` and (below, in place) the local coordinates all come from them.
    scratch.local.clear();
    let mut centroid = [0.0; 3];
    let mut s2: f64 = 0.0;
    for &j in &scratch.ball.vertices {
        let d = sub(&positions[j as usize], p);
        s2 = s2.max(norm2(&d));
        for k in 0..3 {
            centroid[k] += d[k];
        }
        scratch.local.push(d);
    }
    // One square root: it is monotone and correctly rounded, so this is the largest `norm`.
    let s = s2.sqrt();
    if !(s > 0.0) {
        return None;
    }
    centroid.iter_mut().for_each(|c| *c /= count as f64);
    // PCA frame of the points about their centroid.
    let mut covariance = [[0.0; 3]; 3];
    for q in &scratch.local {
        let d = sub(q, &centroid);
        for r in 0..3 {
            for c in r..3 {
                covariance[r][c] += d[r] * d[c];
            }
        }
    }
    (covariance[1][0], covariance[2][0], covariance[2][1]) =
        (covariance[0][1], covariance[0][2], covariance[1][2]);
    let ez = mesh_normal.orient(least_eigenvector_3x3(&covariance));
    // Any tangent basis: the jet's space of polynomials is invariant under rotations about
    // `ez`, so its curvatures and directions do not depend on `ex` (up to rounding).
    let (ex, ey) = tangent_basis(&ez);
    // Local coordinates about p, scaled so that the farthest point is at distance 1 (to
    // rounding: the axes are multiplied by `1 / s` once, rather than three divisions a point).
    let inverse_s = 1.0 / s;
    let (ex_s, ey_s, ez_s) = (
        ex.map(|c| c * inverse_s),
        ey.map(|c| c * inverse_s),
        ez.map(|c| c * inverse_s),
    );
    for q in &mut scratch.local {
        *q = [dot(q, &ex_s), dot(q, &ey_s), dot(q, &ez_s)];
    }
    Some(Frame { ex, ey, ez, s })
}

/// The jet fit at vertex `v` over `scratch.ball`'s points.
fn fit(
    mesh: &TriMesh,
    mesh_normal: &mut MeshNormal,
    v: usize,
    degree: u8,
    scratch: &mut Scratch,
    length_scale: f64,
) -> Option<Estimate> {
    let frame = local_frame(mesh, mesh_normal, v, scratch)?;
    let a = match degree {
        2 => solve_jet::<6, 2, 0>(scratch),
        3 => solve_jet::<10, 3, 0>(scratch),
        _ => solve_jet::<15, 4, 0>(scratch),
    }?;
    curvature_of_jet(&frame, &a, length_scale)
}

/// The curvatures of the jet `a` (degree order, in `frame`'s scaled coordinates) above the
/// origin (step 3 of the module docs); `None` where `H` or `K` is not finite.
fn curvature_of_jet(frame: &Frame, a: &[f64; MAX_UNKNOWNS], length_scale: f64) -> Option<Estimate> {
    let Frame { ex, ey, ez, s } = *frame;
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
    let [v0, v1] = if longer_or_as_long(&candidates[0], &candidates[1]) {
        candidates[0]
    } else {
        candidates[1]
    };
    let tangent = [v0, v1, v0 * fx + v1 * fy];
    let world: [f64; 3] =
        std::array::from_fn(|k| tangent[0] * ex[k] + tangent[1] * ey[k] + tangent[2] * ez[k]);
    let e1 = normalized(&world).unwrap_or(ex);
    Estimate::from_mean_and_gaussian(mean_curvature, gaussian_curvature, e1, length_scale)
}

/// `hypot(a) >= hypot(b)`, the same boolean with `hypot` called only where the squared lengths
/// are within 1e-13 of each other (relative) or out of the range where they are accurate:
/// elsewhere their order is the exact lengths' order, which `hypot` (within an ulp) keeps.
/// `hypot` was 2 % of `jet`'s time on a million vertices.
fn longer_or_as_long(a: &[f64; 2], b: &[f64; 2]) -> bool {
    let (a2, b2) = (a[0] * a[0] + a[1] * a[1], b[0] * b[0] + b[1] * b[1]);
    let in_range = |x: f64| (1e-290..=1e290).contains(&x);
    if in_range(a2) && in_range(b2) && (a2 - b2).abs() > 1e-13 * a2.max(b2) {
        a2 > b2
    } else {
        a[0].hypot(a[1]) >= b[0].hypot(b[1])
    }
}

/// The exponents `(i, j)` of the monomials `x^i y^j`, `i + j <= 8`, in degree order
/// (`1, x, y, x^2, xy, y^2, ..`; `x^i y^j` at `t (t + 1) / 2 + j` with `t = i + j`): a jet of
/// degree `d` has the first `(d + 1)(d + 2) / 2`, its Gram matrix the power sums of the
/// first `(2d + 1)(2d + 2) / 2`.
const EXPONENTS: [(usize, usize); POWER_SUMS] = {
    let mut out = [(0, 0); POWER_SUMS];
    let (mut total, mut c) = (0, 0);
    while total <= 2 * MAX_DEGREE {
        let mut j = 0;
        while j <= total {
            out[c] = (total - j, j);
            c += 1;
            j += 1;
        }
        total += 1;
    }
    out
};

/// The index of `x^a y^b` in [`EXPONENTS`].
const fn degree_order_index(a: usize, b: usize) -> usize {
    (a + b) * (a + b + 1) / 2 + b
}

/// `$callback!($args: m = a b, ...)` with every power sum `x^a y^b`, `a + b <= 8`, at its index
/// `m` in degree order ([`EXPONENTS`] as literals, so that the callback's indices are
/// constants): the one list the scalar and lane accumulations expand.
macro_rules! with_power_sum_exponents {
    ($callback:ident!($($args:tt)*)) => {
        $callback!($($args)*:
        0 = 0 0,
        1 = 1 0, 2 = 0 1,
        3 = 2 0, 4 = 1 1, 5 = 0 2,
        6 = 3 0, 7 = 2 1, 8 = 1 2, 9 = 0 3,
        10 = 4 0, 11 = 3 1, 12 = 2 2, 13 = 1 3, 14 = 0 4,
        15 = 5 0, 16 = 4 1, 17 = 3 2, 18 = 2 3, 19 = 1 4, 20 = 0 5,
        21 = 6 0, 22 = 5 1, 23 = 4 2, 24 = 3 3, 25 = 2 4, 26 = 1 5, 27 = 0 6,
        28 = 7 0, 29 = 6 1, 30 = 5 2, 31 = 4 3, 32 = 3 4, 33 = 2 5, 34 = 1 6, 35 = 0 7,
        36 = 8 0, 37 = 7 1, 38 = 6 2, 39 = 5 3, 40 = 4 4, 41 = 3 5, 42 = 2 6, 43 = 1 7, 44 = 0 8,
        )
    };
}
pub(super) use with_power_sum_exponents;

/// `$sums[m] += $x[a] * $y[b]` for each `m = a b` of the list with `$first <= m < $count`:
/// constant indices, and the tests on `$first` and `$count` (constants of the caller) fold
/// away.
macro_rules! accumulate_power_sums {
    ($sums:ident, $first:expr, $count:expr, $x:ident, $y:ident: $($m:literal = $a:literal $b:literal),* $(,)?) => {
        $(
            if $first <= $m && $m < $count {
                $sums[$m] += $x[$a] * $y[$b];
            }
        )*
    };
}

/// `$rhs[m - $first] += $x[a] * $y[b] * $z` for each `m = a b` of the list with
/// `$first <= m < $first + $count`, as [`accumulate_power_sums`].
macro_rules! accumulate_rhs {
    ($rhs:ident, $first:expr, $count:expr, $x:ident, $y:ident, $z:ident: $($m:literal = $a:literal $b:literal),* $(,)?) => {
        $(
            if $first <= $m && $m < $first + $count {
                $rhs[$m - $first] += $x[$a] * $y[$b] * $z;
            }
        )*
    };
}

/// `GRAM_POWER_SUM[r][c]`: the index in [`EXPONENTS`] of the power sum that is the Gram
/// entry of monomials `r` and `c` (`x^(i+k) y^(j+l)` for `x^i y^j` and `x^k y^l`), for
/// `c <= r`; 0 (unused: the upper triangle is not read) above the diagonal.
pub(super) const GRAM_POWER_SUM: [[usize; MAX_UNKNOWNS]; MAX_UNKNOWNS] = {
    let mut out = [[0; MAX_UNKNOWNS]; MAX_UNKNOWNS];
    let mut r = 0;
    while r < MAX_UNKNOWNS {
        let mut c = 0;
        while c <= r {
            let ((i, j), (k, l)) = (EXPONENTS[r], EXPONENTS[c]);
            out[r][c] = degree_order_index(i + k, j + l);
            c += 1;
        }
        r += 1;
    }
    out
};

/// The largest jet degree.
const MAX_DEGREE: usize = 4;
/// The power sums of the largest jet's Gram matrix, `(2d + 1)(2d + 2) / 2` for `d = 4`.
const POWER_SUMS: usize = (2 * MAX_DEGREE + 1) * (2 * MAX_DEGREE + 2) / 2;

/// The monomials `x^i y^j`, `i + j <= degree`, in degree order: `N` of them from the `C`-th
/// (`C = 1`: no constant).
#[inline]
fn monomials<const N: usize, const C: usize>(x: f64, y: f64) -> [f64; N] {
    let x_powers: [f64; 5] = std::array::from_fn(|k| x.powi(k as i32));
    let y_powers: [f64; 5] = std::array::from_fn(|k| y.powi(k as i32));
    std::array::from_fn(|c| {
        let (i, j) = EXPONENTS[c + C];
        x_powers[i] * y_powers[j]
    })
}

/// The normal equations of the jet of degree `D` (`N = (D + 1)(D + 2) / 2` unknowns) over the
/// scaled local points: the Gram entry of monomials `x^i y^j` and `x^k y^l` is the power sum
/// `sum x^(i+k) y^(j+l)`, so one pass accumulates the `(2D + 1)(2D + 2) / 2` power sums (45
/// for degree 4, 15 for degree 2) instead of the `N (N + 1) / 2` products of a row (120, 21).
/// The right side `sum z x^i y^j` is the plain accumulation's, bit for bit; a Gram entry
/// differs from the row products' by their rounding (a product `x^a y^b` computed once rather
/// than as `(x^i y^j)(x^k y^l)`). `C = 1` leaves out the constant monomial (`N` unknowns from
/// `x` on: a jet through the vertex, [`nested_normal`]), whose Gram entries are the only ones
/// to need the power sums of degrees 0 and 1.
fn normal_equations<const N: usize, const D: usize, const C: usize>(
    local: &[[f64; 3]],
) -> NormalEquations<N> {
    const { assert!(C <= 1 && N + C == (D + 1) * (D + 2) / 2) };
    let sum_count = (2 * D + 1) * (2 * D + 2) / 2;
    let first_sum = 3 * C;
    // power_sums[t (t + 1) / 2 + b] = sum x^(t - b) y^b (the order of `EXPONENTS`), t <= 2 D.
    let mut power_sums = [0.0; POWER_SUMS];
    let mut rhs = [0.0; N];
    for q in local {
        let x_powers: [f64; 2 * MAX_DEGREE + 1] = std::array::from_fn(|k| q[0].powi(k as i32));
        let y_powers: [f64; 2 * MAX_DEGREE + 1] = std::array::from_fn(|k| q[1].powi(k as i32));
        // `m = a b`: power_sums[m] += x^a y^b, the order of `EXPONENTS`, written out so that
        // every index is a constant (a loop over `EXPONENTS` was not unrolled and spent most
        // of its time on the lookups).
        with_power_sum_exponents!(accumulate_power_sums!(
            power_sums, first_sum, sum_count, x_powers, y_powers
        ));
        // rhs[m] += x^a y^b z, the same way (a loop over `EXPONENTS` was not unrolled).
        let z = q[2];
        accumulate_rhs!(rhs, C, N, x_powers, y_powers, z:
        0 = 0 0,
        1 = 1 0, 2 = 0 1,
        3 = 2 0, 4 = 1 1, 5 = 0 2,
        6 = 3 0, 7 = 2 1, 8 = 1 2, 9 = 0 3,
        10 = 4 0, 11 = 3 1, 12 = 2 2, 13 = 1 3, 14 = 0 4,
        );
    }
    // The lower triangle from the constant table of power-sum indices (a lookup of the
    // exponents for each entry was as slow as the sums of a few points).
    let mut gram = [[0.0; N]; N];
    for (row, indices) in gram.iter_mut().zip(&GRAM_POWER_SUM[C..]) {
        for (g, &m) in row.iter_mut().zip(&indices[C..]) {
            *g = power_sums[m];
        }
    }
    NormalEquations::from_parts(gram, rhs)
}

/// The jet's coefficients (degree order, `N = (D + 1)(D + 2) / 2` of them) fitted to the
/// scaled local points `scratch.local`: by the normal equations where they are well
/// conditioned (nearly always: one pass over the points, no matrix), else by QR on the
/// Vandermonde matrix, which also decides rank deficiency (`None`). `None` too where a
/// monomial is zero up to rounding at every point
/// ([`NormalEquations::has_negligible_column`]): the caller then tries one more ring.
/// `C = 1`: the jet through the vertex, `N` unknowns from `x` on and `a[0] = 0`.
fn solve_jet<const N: usize, const D: usize, const C: usize>(
    scratch: &mut Scratch,
) -> Option<[f64; MAX_UNKNOWNS]> {
    let equations = normal_equations::<N, D, C>(&scratch.local);
    if equations.has_negligible_column() {
        return None;
    }
    if let Some(solution) = equations.solve() {
        return Some(in_degree_order::<C>(&solution));
    }
    let count = scratch.local.len();
    scratch.vandermonde.clear();
    scratch.vandermonde.resize(count * N, 0.0);
    scratch.heights.clear();
    for (r, q) in scratch.local.iter().enumerate() {
        for (c, m) in monomials::<N, C>(q[0], q[1]).into_iter().enumerate() {
            scratch.vandermonde[c * count + r] = m;
        }
        scratch.heights.push(q[2]);
    }
    let solution = least_squares(&mut scratch.vandermonde, &mut scratch.heights, count, N)?;
    Some(in_degree_order::<C>(&solution[..N]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The meshes on which the tests hold the lanes to the scalar path: clean and noisy closed
    /// surfaces (the lanes' common case), a jittered torus, a jittered open patch (boundary
    /// vertices with fewer points, beside larger neighbourhoods in a group: the scalar path
    /// or padded lanes) and a cube (flat faces: negligible columns, which the lanes decline).
    fn lane_test_meshes() -> [TriMesh; 5] {
        use crate::engine::shapes::{
            cube, height_field, octahedron_sphere, torus, with_normal_noise,
        };
        let sphere = octahedron_sphere(3);
        let patch = height_field(|x, y| 0.3 * x * x - 0.2 * x * y, 12, 1.0, 0.3, true, 7);
        [
            with_normal_noise(&sphere, 0.05 * sphere.mean_edge_length(), 3),
            sphere,
            torus(3.0, 1.0, 40, 16, 0.25, 5),
            patch,
            cube(4, 1.0),
        ]
    }

    /// A pass of fitted normals over the whole mesh ([`fitted_normals`]).
    type FittedNormals = fn(&TriMesh, &Topology, &[[f64; 3]]) -> Vec<[f64; 3]>;
    /// One vertex's fitted normal ([`one_ring_normal`]).
    type VertexNormal = fn(&EstimatorInput, usize, &mut Scratch) -> Option<[f64; 3]>;

    /// The fitted normals of `lanes` (four vertices at a time) are those of `scalar` one
    /// vertex at a time, bit for bit, on every mesh of [`lane_test_meshes`].
    fn assert_lanes_give_the_scalar_normals(lanes: FittedNormals, scalar: VertexNormal) {
        use crate::engine::estimators::vertex_normals_by_angle;
        for (m, mesh) in lane_test_meshes().iter().enumerate() {
            let topology = Topology::new(mesh);
            let by_angle = vertex_normals_by_angle(mesh, &topology);
            let in_lanes = lanes(mesh, &topology, &by_angle);
            let order = VisitOrder::face_first(mesh);
            let h = mesh.mean_edge_length();
            let one_by_one = normals_by(mesh, &topology, &by_angle, h, &order, scalar);
            for (v, (a, b)) in in_lanes.iter().zip(&one_by_one).enumerate() {
                assert_eq!(
                    a.map(f64::to_bits),
                    b.map(f64::to_bits),
                    "mesh {m}, vertex {v}"
                );
            }
        }
    }

    /// The normals of the nested jets four vertices at a time (`icc`'s) are the scalar path's.
    #[test]
    fn nested_normals_in_lanes_are_the_scalar_ones() {
        assert_lanes_give_the_scalar_normals(nested_fitted_normals, nested_normal);
    }

    /// The one-ring normals four vertices at a time (`rusinkiewicz`'s) are the scalar path's.
    #[test]
    fn one_ring_normals_in_lanes_are_the_scalar_ones() {
        assert_lanes_give_the_scalar_normals(fitted_normals, one_ring_normal);
    }

    /// The degree-2 jets four vertices at a time (lanes, `jet`'s default) are those of the
    /// scalar path one vertex at a time, bit for bit, with the one-ring and with the default
    /// radius, on every mesh of [`lane_test_meshes`].
    #[test]
    fn degree_2_jets_in_lanes_are_the_scalar_ones() {
        use crate::engine::estimators::vertex_normals_by_angle;
        let meshes = lane_test_meshes();
        fn every_vertex(_: usize) -> bool {
            true
        }
        for (m, mesh) in meshes.iter().enumerate() {
            let topology = Topology::new(mesh);
            let normals = vertex_normals_by_angle(mesh, &topology);
            let order = VisitOrder::face_first(mesh);
            let h = mesh.mean_edge_length();
            for radius_in_h in [0.0, 2.0] {
                let input = EstimatorInput {
                    mesh,
                    topology: &topology,
                    normals: &normals,
                    radius: radius_in_h * h,
                    mean_edge_length: h,
                    computed: &every_vertex,
                    order: &order,
                };
                let lanes = estimate(&input, 2);
                let scalar = input.per_vertex(Scratch::new, |scratch, v| {
                    estimate_at(&input, v, 2, scratch, &mut MeshNormal::new(&input, v))
                });
                for (v, (a, b)) in lanes.iter().zip(&scalar).enumerate() {
                    assert!(a.is_some(), "mesh {m}, vertex {v} computed");
                    assert_eq!(
                        outcome_bits(a),
                        outcome_bits(b),
                        "mesh {m}, radius {radius_in_h} h, vertex {v}"
                    );
                }
            }
        }
    }

    /// An outcome's bits: the estimate's values as bits, its flags, the neighbourhood's size.
    type OutcomeBits = Option<(Option<([u64; 7], bool, bool)>, usize)>;

    fn outcome_bits(outcome: &Option<VertexOutcome>) -> OutcomeBits {
        outcome.map(|(estimate, size)| {
            let values = estimate.map(|e| {
                let Estimate {
                    mean_curvature: h,
                    gaussian_curvature: k,
                    k1,
                    k2,
                    e1,
                    umbilic,
                    clamped,
                } = e;
                (
                    [h, k, k1, k2, e1[0], e1[1], e1[2]].map(f64::to_bits),
                    umbilic,
                    clamped,
                )
            });
            (values, size)
        })
    }

    /// [`lane_test_meshes`] and a mesh with degenerate faces: a sphere with one vertex moved
    /// onto the edge between two of its neighbours (its faces there degenerate or nearly), and
    /// two separate components whose angle-weighted normals are undefined: one degenerate
    /// triangle (a sliver below the degenerate test, though its normal is not zero) and a fan
    /// folded onto itself.
    fn normal_test_meshes() -> Vec<TriMesh> {
        let sphere = crate::engine::shapes::octahedron_sphere(3);
        let topology = Topology::new(&sphere);
        let mut positions = sphere.positions().to_vec();
        let mut faces = sphere.faces().to_vec();
        let v = 40;
        let [a, b] = [0, 1].map(|k| topology.neighbors(v)[k] as usize);
        positions[v] = std::array::from_fn(|k| 0.5 * (positions[a][k] + positions[b][k]));
        let n = positions.len() as u32;
        positions.extend([[3.0, 0.0, 0.0], [3.5, 1e-14, 0.0], [4.0, 0.0, 0.0]]);
        faces.push([n, n + 1, n + 2]);
        // A folded fan: eight faces of 45 degrees about a centre, their windings alternating,
        // so that every vertex's angle-weighted normals cancel exactly, with a frame at the
        // centre (nine points).
        let centre = positions.len() as u32;
        positions.push([10.0, 0.0, 0.0]);
        for k in 0..8 {
            let angle = k as f64 * std::f64::consts::FRAC_PI_4;
            let radius = if k % 2 == 0 {
                1.0
            } else {
                std::f64::consts::SQRT_2
            };
            positions.push([
                10.0 + (radius * angle.cos()).round(),
                (radius * angle.sin()).round(),
                0.0,
            ]);
        }
        for k in 0..8u32 {
            let (a, b) = (centre + 1 + k, centre + 1 + (k + 1) % 8);
            faces.push(if k % 2 == 0 {
                [centre, a, b]
            } else {
                [centre, b, a]
            });
        }
        let mut meshes = lane_test_meshes().to_vec();
        meshes.push(TriMesh::new(positions, faces).unwrap());
        meshes
    }

    /// The fitted normals computing the angle-weighted normals they need (as the estimator pass
    /// has them do) are those reading every vertex's, bit for bit, NaN where the angle-weighted
    /// normal is: the one-ring jets' and the nested jets', on every mesh of
    /// [`normal_test_meshes`].
    #[test]
    fn fitted_normals_computing_the_normals_are_those_reading_them() {
        use crate::engine::estimators::vertex_normals_by_angle;
        for (m, mesh) in normal_test_meshes().iter().enumerate() {
            let topology = Topology::new(mesh);
            let by_angle = vertex_normals_by_angle(mesh, &topology);
            let (order, h) = (VisitOrder::face_first(mesh), mesh.mean_edge_length());
            type Pass = fn(&TriMesh, &Topology, &[[f64; 3]], f64, &VisitOrder) -> Vec<[f64; 3]>;
            let passes: [(&str, Pass); 2] = [
                ("one-ring", fitted_normals_at_scale),
                ("nested", nested_fitted_normals_at_scale),
            ];
            for (name, pass) in passes {
                let computing = pass(mesh, &topology, &[], h, &order);
                let reading = pass(mesh, &topology, &by_angle, h, &order);
                for (v, (a, b)) in computing.iter().zip(&reading).enumerate() {
                    assert_eq!(
                        a.map(f64::to_bits),
                        b.map(f64::to_bits),
                        "mesh {m}, {name}, vertex {v}"
                    );
                    assert_eq!(a[0].is_finite(), by_angle[v][0].is_finite());
                }
            }
        }
    }

    /// Wherever the faces decide a side ([`side_by_every_face`]), the angle-weighted normal is
    /// defined and more than 60 degrees from the plane on that side, for the normal itself, its
    /// opposite, directions near it and random ones, and the axes; and on a clean sphere the faces decide at
    /// every vertex for the normal and its opposite (the test is not vacuous).
    #[test]
    fn the_faces_decide_the_side_of_the_angle_weighted_normal() {
        use crate::engine::estimators::vertex_normals_by_angle;
        use crate::engine::shapes::SplitMix64;
        let mut rng = SplitMix64::new(11);
        let mut decided = 0;
        for (m, mesh) in normal_test_meshes().iter().enumerate() {
            let topology = Topology::new(mesh);
            let normals = vertex_normals_by_angle(mesh, &topology);
            for (v, n) in normals.iter().enumerate() {
                // The axes too: where the normal is undefined, the faces may have one.
                let mut directions = vec![*n, n.map(|c| -c)];
                for k in 0..6 {
                    let mut axis = [0.0; 3];
                    axis[k % 3] = if k < 3 { 1.0 } else { -1.0 };
                    directions.push(axis);
                }
                for spread in [0.3, 1.0, 3.0] {
                    for _ in 0..4 {
                        let d: [f64; 3] = std::array::from_fn(|k| n[k] + rng.symmetric(spread));
                        directions.extend(normalized(&d));
                    }
                }
                for d in directions.iter().filter(|d| d[0].is_finite()) {
                    if let Some(side) = side_by_every_face(mesh, &topology, v, d) {
                        decided += 1;
                        assert!(
                            side * dot(d, n) > 0.5,
                            "mesh {m}, vertex {v}: side {side}, normal {n:?}, direction {d:?}"
                        );
                    }
                }
            }
        }
        assert!(decided > 0);
        let sphere = crate::engine::shapes::octahedron_sphere(3);
        let topology = Topology::new(&sphere);
        for (v, n) in vertex_normals_by_angle(&sphere, &topology)
            .iter()
            .enumerate()
        {
            assert_eq!(side_by_every_face(&sphere, &topology, v, n), Some(1.0));
            let opposite = n.map(|c| -c);
            assert_eq!(
                side_by_every_face(&sphere, &topology, v, &opposite),
                Some(-1.0)
            );
        }
    }

    /// `jet` computing the angle-weighted normals its frames need (the estimator pass gives it
    /// none) gives the bits of `jet` reading every vertex's, with the vertices whose normal is
    /// undefined left out either way: degrees 2 (the lanes) and 3 (one vertex at a time), the
    /// one-ring and two edge lengths, on every mesh of [`normal_test_meshes`].
    #[test]
    fn jet_computing_its_normals_gives_the_bits_of_jet_reading_them() {
        use crate::engine::estimators::vertex_normals_by_angle;
        for (m, mesh) in normal_test_meshes().iter().enumerate() {
            let topology = Topology::new(mesh);
            let normals = vertex_normals_by_angle(mesh, &topology);
            let defined = |v: usize| normals[v].iter().all(|c| c.is_finite());
            assert_eq!(m < 5, (0..mesh.vertex_count()).all(defined), "mesh {m}");
            let every_vertex = |_: usize| true;
            let order = VisitOrder::face_first(mesh);
            let h = mesh.mean_edge_length();
            for (degree, radius_in_h) in [(2, 0.0), (2, 2.0), (3, 2.0)] {
                let input = |normals, computed| EstimatorInput {
                    mesh,
                    topology: &topology,
                    normals,
                    radius: radius_in_h * h,
                    mean_edge_length: h,
                    computed,
                    order: &order,
                };
                let computing = estimate(&input(&[], &every_vertex), degree);
                let reading = estimate(&input(&normals, &defined), degree);
                for (v, (a, b)) in computing.iter().zip(&reading).enumerate() {
                    assert_eq!(a.is_some(), defined(v), "mesh {m}, vertex {v}");
                    assert_eq!(
                        outcome_bits(a),
                        outcome_bits(b),
                        "mesh {m}, degree {degree}, radius {radius_in_h} h, vertex {v}"
                    );
                }
            }
        }
    }

    /// [`longer_or_as_long`] is `hypot`'s comparison: on random pairs of every scale, pairs
    /// whose lengths agree to the last bits, zeros, and lengths beyond the squares' range.
    #[test]
    fn longer_or_as_long_is_the_hypot_comparison() {
        use crate::engine::shapes::SplitMix64;
        let mut rng = SplitMix64::new(5);
        let hypot = |a: &[f64; 2], b: &[f64; 2]| a[0].hypot(a[1]) >= b[0].hypot(b[1]);
        let mut pairs = vec![
            ([0.0, 0.0], [0.0, 0.0]),
            ([1e-200, 0.0], [0.0, 1e-200]),
            ([3e200, 4e200], [5e200, 0.0]),
            ([3.0, 4.0], [5.0, 0.0]),
            ([3.0, 4.0], [0.0, -5.0]),
        ];
        for _ in 0..20000 {
            let scale = 10f64.powi(rng.below(40) as i32 - 20);
            let a = [rng.symmetric(scale), rng.symmetric(scale)];
            let b = match rng.below(3) {
                0 => [rng.symmetric(scale), rng.symmetric(scale)],
                // The same length, rotated: lengths equal up to rounding.
                1 => [a[1], -a[0]],
                _ => [a[0] * (1.0 + 1e-15), a[1]],
            };
            pairs.push((a, b));
        }
        for (a, b) in &pairs {
            assert_eq!(longer_or_as_long(a, b), hypot(a, b), "{a:?} {b:?}");
            assert_eq!(longer_or_as_long(b, a), hypot(b, a), "{b:?} {a:?}");
        }
    }

    /// The power sums give the normal equations of the plain row-by-row accumulation, up to
    /// the rounding of the products, at every degree.
    #[test]
    fn power_sums_match_the_row_accumulation() {
        let local: Vec<[f64; 3]> = (0..19)
            .map(|k| {
                let t = k as f64 * 2.399;
                let r = (k as f64 / 19.0).sqrt();
                let (x, y) = (r * t.cos(), r * t.sin() * 0.9);
                [
                    x,
                    y,
                    0.3 * x * x - 0.2 * x * y + 0.1 * y * y * y + 0.05 * x.powi(4),
                ]
            })
            .collect();
        fn check<const N: usize, const D: usize>(local: &[[f64; 3]]) {
            let mut plain = NormalEquations::<N>::new();
            for q in local {
                plain.add_row(&monomials::<N, 0>(q[0], q[1]), q[2]);
            }
            let want = plain.solve().unwrap();
            let got = normal_equations::<N, D, 0>(local).solve().unwrap();
            for (g, w) in got.iter().zip(&want) {
                assert!(
                    (g - w).abs() <= 1e-10 * (1.0 + w.abs()),
                    "degree {D}: {g} vs {w}"
                );
            }
        }
        check::<6, 2>(&local);
        check::<10, 3>(&local);
        check::<15, 4>(&local);
    }
}

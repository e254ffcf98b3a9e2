//! The curvature pass for four vertices at once, one vertex per vector lane.
//!
//! Why: the scalar pass ([`super`]) runs about 3,300 instructions per vertex, nearly
//! all scalar floating-point arithmetic. Here every arithmetic operation acts on four vertices'
//! values (lane `l` holds the `l`-th vertex of the group), so one instruction does four
//! vertices' work and four dependency chains run side by side. The compiler packs the
//! `[f64; 4]` lanes into AVX registers (the group function is compiled a second time with AVX2
//! enabled and chosen at run time). Measured (README, Speed): about 2,000 instructions per
//! vertex for the pass, 10 to 15 % less time than one vertex at a time.
//!
//! **Fan order.** The topology stores a closed fan's corners in fan order (corner `t`'s
//! previous vertex is corner `t - 1`'s next one), so the ring's edges are computed once per
//! corner's next vertex, and a corner's two edges sit at ring positions `t` and `t - 1`, the
//! same in all four lanes: the fan loop reads them as whole vectors. Only each face's terms are
//! still gathered lane by lane from scalar loads.
//!
//! **Bit for bit the scalar pass.** Every lane performs the scalar pass's operations on the same
//! operands in the same order: the same corner order ([`Topology::corners`]), the same neighbour
//! order ([`Topology::neighbor_sum_order`]: around the fan), the same expressions, no fused
//! multiply-add; branches become selects of values computed
//! both ways. So a vertex gets the same bits whichever path computes it, on every processor (a
//! test compares both paths on every vertex of several meshes). Two details make the selects
//! exact: masked-off samples of the direction fit add `+0.0`, the identity on sums that start at
//! `+0.0` (such a sum is never `-0.0`); the angle sum's `atan2` is the lane `atan2` of
//! [`super::lane_atan`] in both paths.
//!
//! **Scope.** A group is four vertices of one valence `3..=16` ([`MAX_LANE_VALENCE`]), each
//! interior (one closed fan), with no topological flag, under the paper's direction fit
//! ([`DirectionFit::Paper`]). A lane whose ring touches a degenerate face, has no positive area
//! or needs the normal rule's fallback (flat points, disagreeing faces: the angle-weighted normal)
//! is returned as `None` and the caller computes that vertex by the scalar path, which handles
//! every case and sets the flags.

use std::f64::consts::TAU;

use crate::engine::geometry::AreaKind;
use crate::engine::mesh::{Topology, TriMesh};
use crate::engine::operators::directions::DirectionFit;
use crate::engine::operators::face_terms::FaceTerms;
use crate::engine::operators::ring::{NEXT_CORNERS, unwrap_turns};
use crate::engine::simd::avx2_or_portable;
use crate::engine::status::VertexStatus;

use super::lane_math::{Lanes, Lanes3, Mask, cross3, dot, scale3, select};
use super::types::{CurvatureParams, VertexRecord};

pub(super) use super::lane_math::LANES;

/// The largest valence the lane kernel takes (its per-neighbour arrays live on the stack);
/// larger rings go the scalar way.
pub(super) const MAX_LANE_VALENCE: usize = 16;

/// The smallest valence of a closed fan.
const MIN_LANE_VALENCE: usize = 3;

/// The lane form of [`crate::engine::operators::ring::AngleSum`]: the product of the corners' complex factors and
/// its completed turns, per lane.
struct LaneAngleSum {
    re: Lanes,
    im: Lanes,
    turns: [u32; LANES],
}

impl LaneAngleSum {
    fn new() -> Self {
        Self {
            re: Lanes::splat(1.0),
            im: Lanes::ZERO,
            turns: [0; LANES],
        }
    }

    /// [`crate::engine::operators::ring::AngleSum::add_factor`]`(cot, 1.0)` per lane.
    #[inline(always)]
    fn add_cotangent(&mut self, cot: Lanes) {
        let (zero, one) = (Lanes::ZERO, Lanes::splat(1.0));
        let below = self.im.lt(zero) | (self.im.eq(zero) & self.re.lt(zero));
        let r = self.re * cot - self.im * one;
        let i = self.re * one + self.im * cot;
        let above = i.gt(zero) | (i.eq(zero) & r.gt(zero));
        let turned = below & above;
        for l in 0..LANES {
            self.turns[l] += turned.0[l] as u32;
        }
        let size = r.abs() + i.abs();
        let big = size.gt(Lanes::splat(1e100));
        if big.any() {
            let inv = one / size;
            (self.re, self.im) = (select(big, r * inv, r), select(big, i * inv, i));
        } else {
            (self.re, self.im) = (r, i);
        }
    }

    fn totals(&self) -> Lanes {
        let turns = Lanes::from_fn(|l| self.turns[l] as f64);
        unwrap_turns(self.im, self.re, turns)
    }
}

/// [`FaceTerms::corner_area`] per lane, for non-degenerate faces: `cot` holds the cotangents at
/// corners `k, k + 1, k + 2`.
#[inline(always)]
fn corner_areas(
    kind: AreaKind,
    cot: &[Lanes; 3],
    double_area: Lanes,
    len2_next: Lanes,
    len2_prev: Lanes,
) -> Lanes {
    let voronoi = (len2_next * cot[2] + len2_prev * cot[1]) * Lanes::splat(0.125);
    match kind {
        AreaKind::Barycentric => Lanes::splat(0.5) * double_area / Lanes::splat(3.0),
        AreaKind::Voronoi => voronoi,
        AreaKind::Mixed => {
            let zero = Lanes::ZERO;
            let non_obtuse = cot[0].ge(zero) & cot[1].ge(zero) & cot[2].ge(zero);
            let obtuse_here = cot[0].lt(zero);
            let obtuse = select(
                obtuse_here,
                Lanes::splat(0.25) * double_area,
                Lanes::splat(0.125) * double_area,
            );
            select(non_obtuse, voronoi, obtuse)
        }
    }
}

/// What [`group_curvatures`] leaves for its four vertices: each lane's values in lane form
/// (read back one vertex at a time by [`GroupOutput::record`], so nothing is copied twice).
pub(super) struct GroupOutput {
    /// Whether lane `l`'s values are final; `false` where the vertex must go the scalar way.
    kept: [bool; LANES],
    area: Lanes,
    mean_curvature_normal: Lanes3,
    normal: Lanes3,
    mean_curvature: Lanes,
    gaussian_curvature: Lanes,
    angle_defect: Lanes,
    k1: Lanes,
    k2: Lanes,
    /// NaN when the pass computes no directions.
    e1: Lanes3,
    e2: Lanes3,
    status: [VertexStatus; LANES],
    /// `weights[t].0[l]`: `L`'s edge weight `w_ij` of lane `l`'s edge `t` in fan order (to
    /// corner `t`'s next vertex), as [`crate::engine::operators::ring::RingScratch::weights`] holds it for that
    /// neighbour.
    weights: [Lanes; MAX_LANE_VALENCE],
}

impl Default for GroupOutput {
    fn default() -> Self {
        Self {
            kept: [false; LANES],
            area: Lanes::ZERO,
            mean_curvature_normal: [Lanes::ZERO; 3],
            normal: [Lanes::ZERO; 3],
            mean_curvature: Lanes::ZERO,
            gaussian_curvature: Lanes::ZERO,
            angle_defect: Lanes::ZERO,
            k1: Lanes::ZERO,
            k2: Lanes::ZERO,
            e1: [Lanes::ZERO; 3],
            e2: [Lanes::ZERO; 3],
            status: [VertexStatus::OK; LANES],
            weights: [Lanes::ZERO; MAX_LANE_VALENCE],
        }
    }
}

impl GroupOutput {
    /// Lane `l`'s values, or `None` where the vertex must go the scalar way.
    #[inline(always)]
    pub fn record(&self, lane: usize) -> Option<VertexRecord> {
        let lane3 = |v: &Lanes3| [v[0].0[lane], v[1].0[lane], v[2].0[lane]];
        self.kept[lane].then(|| VertexRecord {
            area: self.area.0[lane],
            mean_curvature_normal: lane3(&self.mean_curvature_normal),
            normal: lane3(&self.normal),
            mean_curvature: self.mean_curvature.0[lane],
            gaussian_curvature: self.gaussian_curvature.0[lane],
            angle_defect: self.angle_defect.0[lane],
            k1: self.k1.0[lane],
            k2: self.k2.0[lane],
            e1: lane3(&self.e1),
            e2: lane3(&self.e2),
            status: self.status[lane],
        })
    }

    /// Lane `l`'s edge weights in `Topology::neighbors` order, given the vertex's corner
    /// slots (in fan order), written to `sorted`; returns the filled part.
    #[inline(always)]
    pub fn sorted_weights<'s>(
        &self,
        lane: usize,
        slots: &[[u16; 2]],
        sorted: &'s mut [f64; MAX_LANE_VALENCE],
    ) -> &'s [f64] {
        for (w, &[next, _]) in self.weights.iter().zip(slots) {
            sorted[next as usize] = w.0[lane];
        }
        &sorted[..slots.len()]
    }
}

/// Whether the lane kernel handles `params` at all (otherwise every vertex goes the scalar way).
pub(super) fn lanes_apply(params: &CurvatureParams) -> bool {
    params.direction_fit == DirectionFit::Paper
}

/// The valence of `v` if the lane kernel takes it: a closed fan whose corners are in fan order
/// (interior, no topological flag, 3 to 16 faces, as many neighbours as corners), within the
/// kernel's valence range (the same bounds today; checked so that they cannot drift apart).
#[inline]
pub(super) fn lane_valence(topology: &Topology, v: usize) -> Option<usize> {
    let valence = topology.neighbors(v).len();
    let eligible =
        topology.is_fan_ordered(v) && (MIN_LANE_VALENCE..=MAX_LANE_VALENCE).contains(&valence);
    eligible.then_some(valence)
}

/// Groups vertices by valence as they come: [`LanePlan::push`] files a vertex and returns a
/// full group of four when it completes one; [`LanePlan::leftovers`] gives what no group took.
pub(super) struct LanePlan {
    pending: [([u32; LANES], usize); MAX_LANE_VALENCE + 1],
}

impl LanePlan {
    pub fn new() -> Self {
        Self {
            pending: [([0; LANES], 0); MAX_LANE_VALENCE + 1],
        }
    }

    /// Files vertex `v` of the given valence; returns the group it completes.
    #[inline]
    pub fn push(&mut self, v: u32, valence: usize) -> Option<[u32; LANES]> {
        let (group, len) = &mut self.pending[valence];
        group[*len] = v;
        *len += 1;
        if *len == LANES {
            *len = 0;
            Some(*group)
        } else {
            None
        }
    }

    /// The vertices of incomplete groups; empties the plan.
    pub fn leftovers(&mut self) -> impl Iterator<Item = u32> + '_ {
        self.pending.iter_mut().flat_map(|(group, len)| {
            let taken = std::mem::take(len);
            group[..taken].iter().copied()
        })
    }
}

/// What every group of one pass reads: the mesh, its topology, its faces' terms (computed with
/// `params.ring.degenerate_tolerance`) and the pass's parameters.
#[derive(Clone, Copy)]
pub(super) struct PassInputs<'a> {
    pub mesh: &'a TriMesh,
    pub topology: &'a Topology,
    pub faces: &'a [FaceTerms],
    pub params: &'a CurvatureParams,
}

/// The curvature of the four vertices `group`, all of valence `valence` by [`lane_valence`],
/// into `out` (see the module docs).
pub(super) fn group_curvatures(
    group: &[u32; LANES],
    valence: usize,
    pass: PassInputs<'_>,
    out: &mut GroupOutput,
) {
    avx2_or_portable!(
        group_curvatures_avx2,
        group_curvatures_portable(group, valence, pass, out)
    )
}

/// [`group_curvatures_portable`] compiled for AVX2 (no FMA: fused operations would change the
/// bits).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn group_curvatures_avx2(
    group: &[u32; LANES],
    valence: usize,
    pass: PassInputs<'_>,
    out: &mut GroupOutput,
) {
    group_curvatures_portable(group, valence, pass, out);
}

#[inline(always)]
fn group_curvatures_portable(
    group: &[u32; LANES],
    valence: usize,
    pass: PassInputs<'_>,
    out: &mut GroupOutput,
) {
    let PassInputs {
        mesh,
        topology,
        faces,
        params,
    } = pass;
    let positions = mesh.positions();
    let vertices = group.map(|v| v as usize);
    let valence = valence.clamp(MIN_LANE_VALENCE, MAX_LANE_VALENCE);
    // One loop rather than three `map`s: built from this module's new place, the maps'
    // closures were left out of line (a call per lane and array, +3 % instructions for the
    // full set, callgrind, 65k sphere).
    let mut neighbors: [&[u32]; LANES] = [&[]; LANES];
    let mut corners: [&[u32]; LANES] = [&[]; LANES];
    let mut slots: [&[[u16; 2]]; LANES] = [&[]; LANES];
    for (l, &v) in vertices.iter().enumerate() {
        neighbors[l] = &topology.neighbors(v)[..valence];
        corners[l] = &topology.corners(v)[..valence];
        slots[l] = &topology.corner_slots(v)[..valence];
    }
    let x: Lanes3 = std::array::from_fn(|c| Lanes::from_fn(|l| positions[vertices[l]][c]));

    // The ring in fan order: `edges[t] = x_j - x_i` and `edge_len2[t] = |x_j - x_i|^2` for
    // corner t's next vertex j (ring_sums' first loops). Corner t's previous vertex is corner
    // t - 1's next one (the corners are in fan order), so the fan loop below finds both of a
    // corner's edges at fixed positions, the same for all four lanes.
    let mut edges = [[Lanes::ZERO; 3]; MAX_LANE_VALENCE];
    let mut edge_len2 = [Lanes::ZERO; MAX_LANE_VALENCE];
    for t in 0..valence {
        let mut neighbor = [&positions[0]; LANES];
        for l in 0..LANES {
            let [next_slot, prev_slot] = slots[l][t];
            debug_assert_eq!(prev_slot, slots[l][(t + valence - 1) % valence][0]);
            neighbor[l] = &positions[neighbors[l][next_slot as usize] as usize];
        }
        let edge: Lanes3 = std::array::from_fn(|c| Lanes::from_fn(|l| neighbor[l][c]) - x[c]);
        edge_len2[t] = dot(&edge, &edge);
        edges[t] = edge;
    }

    // The fan, corner by corner (ring_sums' face loop and the visit of `curvature::vertex`).
    // `weights[t]`: L's weight of edge t, its two faces' halves added as ring_sums adds them.
    let weights = &mut out.weights;
    for w in &mut weights[..valence] {
        *w = Lanes::ZERO;
    }
    let half = Lanes::splat(0.5);
    let mut area = Lanes::ZERO;
    let mut turn = LaneAngleSum::new();
    let mut face_normal_sum = [Lanes::ZERO; 3];
    let mut edge_len2_sum = Lanes::ZERO;
    let mut touches_degenerate = [false; LANES];
    for t in 0..valence {
        let before = if t == 0 { valence - 1 } else { t - 1 };
        let mut cot = [Lanes::ZERO; 3];
        let mut double_area = Lanes::ZERO;
        for l in 0..LANES {
            let corner = corners[l][t] as usize;
            let k = corner % 3;
            let [k1, k2] = NEXT_CORNERS[k];
            let terms = &faces[corner / 3];
            touches_degenerate[l] |= terms.is_degenerate();
            cot[0].0[l] = terms.cot[k];
            cot[1].0[l] = terms.cot[k1];
            cot[2].0[l] = terms.cot[k2];
            double_area.0[l] = terms.double_area();
        }
        let (next, prev) = (&edges[t], &edges[before]);
        let (len2_next, len2_prev) = (edge_len2[t], edge_len2[before]);
        // The edge to the next vertex is opposite corner k + 2, the one to the previous vertex
        // opposite corner k + 1.
        weights[t] = weights[t] + half * cot[2];
        weights[before] = weights[before] + half * cot[1];
        turn.add_cotangent(cot[0]);
        area = area + corner_areas(params.ring.area, &cot, double_area, len2_next, len2_prev);
        let normal = cross3(next, prev);
        face_normal_sum = std::array::from_fn(|c| face_normal_sum[c] + normal[c]);
        edge_len2_sum = edge_len2_sum + (len2_next + len2_prev);
    }

    // (L x)_i = sum_j w_ij (x_i - x_j), per neighbour, around the fan (the topology's sum
    // order).
    let mut laplacian = [Lanes::ZERO; 3];
    for t in 0..valence {
        let minus_w = -weights[t];
        for c in 0..3 {
            laplacian[c] = laplacian[c] + minus_w * edges[t][c];
        }
    }
    let angle_sum = turn.totals();
    let length_scale = (edge_len2_sum / Lanes::splat((2 * valence) as f64)).sqrt();
    let zero = Lanes::ZERO;
    let one = Lanes::splat(1.0);

    // K = (L x) / A and the normal rule's first case (`normals::vertex_normal`).
    let mean_curvature_normal = scale3(&laplacian, one / area);
    let face_normal_norm = dot(&face_normal_sum, &face_normal_sum).sqrt();
    let faces_have_normal = face_normal_norm.gt(zero) & face_normal_norm.is_finite();
    let face_normal = scale3(&face_normal_sum, one / face_normal_norm);
    let magnitude = dot(&mean_curvature_normal, &mean_curvature_normal).sqrt();
    let significant =
        (magnitude * length_scale).gt(Lanes::splat(params.normals.min_relative_magnitude));
    let cos = dot(&mean_curvature_normal, &face_normal) / magnitude;
    let agrees = cos.abs().ge(Lanes::splat(params.normals.agreement));
    let normal = scale3(&mean_curvature_normal, cos.map(f64::signum) / magnitude);
    let lane_handles = Mask(touches_degenerate.map(|d| !d))
        & area.gt(zero)
        & faces_have_normal
        & significant
        & agrees;

    // Eqs. (9)-(11).
    let angle_defect = Lanes::splat(TAU) - angle_sum;
    let gaussian = angle_defect / area;
    // The scalar pass's `(|K| / 2).copysign(K . n)`: `K . n` has the sign of `cos` here.
    let mean = Lanes::splat(0.5) * magnitude * cos.map(f64::signum);
    let discriminant = mean * mean - gaussian;
    let clamped = discriminant.lt(zero);
    let root = select(clamped, zero, discriminant).sqrt();
    let (k1, k2) = (mean + root, mean - root);

    // `if`, not `bool::then`: a closure may be compiled apart, without the caller's AVX2.
    let directions = if params.principal_directions {
        Some(principal_frame(
            &edges, &edge_len2, weights, valence, &normal, mean,
        ))
    } else {
        None
    };
    out.kept = lane_handles.0;
    out.area = area;
    out.mean_curvature_normal = mean_curvature_normal;
    out.normal = normal;
    out.mean_curvature = mean;
    out.gaussian_curvature = gaussian;
    out.angle_defect = angle_defect;
    out.k1 = k1;
    out.k2 = k2;
    for l in 0..LANES {
        out.status[l] = if clamped.0[l] {
            VertexStatus::CLAMPED
        } else {
            VertexStatus::OK
        };
    }
    if let Some(frame) = &directions {
        out.e1 = frame.e1;
        out.e2 = frame.e2;
        for l in 0..LANES {
            let [l1, l2] = frame.eigenvalues.map(|e| e.0[l]);
            if !frame.determined.0[l]
                || is_isotropic(l1, l2, params.umbilic_tolerance, length_scale.0[l])
            {
                out.status[l].insert(VertexStatus::UMBILIC);
            }
        }
    } else {
        out.e1 = [Lanes::splat(f64::NAN); 3];
        out.e2 = [Lanes::splat(f64::NAN); 3];
    }
}

/// `TensorFit::is_umbilic` given a determined fit's eigenvalues.
#[inline(always)]
fn is_isotropic(l1: f64, l2: f64, relative_tolerance: f64, length_scale: f64) -> bool {
    let spread = l1 - l2;
    spread <= relative_tolerance * l1.abs().max(l2.abs()) || spread * length_scale <= 1e-10
}

/// The principal frame of each lane: `TensorFitter` with the paper's fit, lane by lane.
struct LaneFrame {
    e1: Lanes3,
    e2: Lanes3,
    eigenvalues: [Lanes; 2],
    determined: Mask,
}

/// `TensorFitter::new`, `add_edge_with_len2` per neighbour and `solve` for
/// [`DirectionFit::Paper`], with the quadrature weights `w_ij |x_i - x_j|^2 / 4` of
/// `curvature::vertex`.
#[inline(always)]
fn principal_frame(
    edges: &[Lanes3; MAX_LANE_VALENCE],
    edge_len2: &[Lanes; MAX_LANE_VALENCE],
    weights: &[Lanes; MAX_LANE_VALENCE],
    valence: usize,
    normal: &Lanes3,
    mean: Lanes,
) -> LaneFrame {
    let zero = Lanes::ZERO;
    // vector::tangent_basis.
    let sign = normal[2].map(|z| 1.0f64.copysign(z));
    let a = Lanes::splat(-1.0) / (sign + normal[2]);
    let b = normal[0] * normal[1] * a;
    let t1 = [
        Lanes::splat(1.0) + sign * normal[0] * normal[0] * a,
        sign * b,
        -sign * normal[0],
    ];
    let t2 = [b, sign + normal[1] * normal[1] * a, -normal[1]];

    let mut m = [zero; 3];
    let mut rhs = [zero; 2];
    for p in 0..valence {
        let (edge, len2) = (&edges[p], edge_len2[p]);
        let weight = Lanes::splat(0.25) * weights[p] * len2;
        let tilt = Lanes::splat(-2.0) / len2;
        let kappa = dot(edge, normal) * tilt;
        let w = weight.map(|w| w.max(0.0));
        let (u, v) = (dot(edge, &t1), dot(edge, &t2));
        let tangent_len2 = u * u + v * v;
        let sampled = tangent_len2.gt(Lanes::splat(1e-24) * len2) & w.gt(zero);
        let inv = Lanes::splat(1.0) / tangent_len2;
        let f = [(u * u - v * v) * inv, Lanes::splat(2.0) * u * v * inv];
        let target = kappa - mean;
        let (wp, wq) = (w * f[0], w * f[1]);
        m[0] = m[0] + select(sampled, wp * f[0], zero);
        m[1] = m[1] + select(sampled, wp * f[1], zero);
        m[2] = m[2] + select(sampled, wq * f[1], zero);
        rhs[0] = rhs[0] + select(sampled, wp * target, zero);
        rhs[1] = rhs[1] + select(sampled, wq * target, zero);
    }

    // solve_tensor: the ridged 2x2 normal equations.
    let trace = m[0] + m[2];
    let ridge = Lanes::splat(1e-10) * trace;
    let (saa, sab, sbb) = (m[0] + ridge, m[1], m[2] + ridge);
    let det = saa * sbb - sab * sab;
    let alpha = (rhs[0] * sbb - rhs[1] * sab) / det;
    let b = (saa * rhs[1] - sab * rhs[0]) / det;
    let determined = trace.gt(zero) & alpha.is_finite() & b.is_finite();

    // solve: the eigenvector of the larger eigenvalue.
    let a = mean + alpha;
    let c = Lanes::splat(2.0) * mean - a;
    let half_gap = (Lanes::splat(0.25) * (a - c) * (a - c) + b * b).sqrt();
    let mid = Lanes::splat(0.5) * (a + c);
    let l1 = mid + half_gap;
    let a_ge_c = a.ge(c);
    let (x, y) = (select(a_ge_c, l1 - c, b), select(a_ge_c, b, l1 - a));
    let length = (x * x + y * y).sqrt();
    let has_length = length.gt(zero);
    let (co, s) = (
        select(has_length, x / length, Lanes::splat(1.0)),
        select(has_length, y / length, zero),
    );
    let e1: Lanes3 = std::array::from_fn(|k| co * t1[k] + s * t2[k]);
    let e2 = cross3(normal, &e1);
    LaneFrame {
        e1: std::array::from_fn(|k| select(determined, e1[k], t1[k])),
        e2: std::array::from_fn(|k| select(determined, e2[k], t2[k])),
        eigenvalues: [
            select(determined, mid + half_gap, mean),
            select(determined, mid - half_gap, mean),
        ],
        determined,
    }
}

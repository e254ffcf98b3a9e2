//! Per-vertex 1-ring sums, in any embedding dimension.
//!
//! For vertex `i` and each incident face, the face's canonical cotangents ([`FaceTerms`],
//! computed once per face) and the two edges from `i` give the angle at `i`, `i`'s area share
//! and the cotangents opposite `i`'s edges. Summing over the fan yields the three integrals
//! all operators are built from:
//!
//! - the vertex area `A_i` (mixed, Voronoi or barycentric);
//! - `(L x)_i = 1/2 sum_j (cot a_ij + cot b_ij) (x_i - x_j)`, the integrated mean curvature
//!   normal (eq. 8 before dividing by the area; appendix A for any dimension);
//! - the angle sum `sum_j theta_j` of eq. (9).

use crate::engine::geometry::{AreaKind, TriangleGeometry};
use crate::engine::mesh::topology::NO_SLOT;
use crate::engine::mesh::{SurfaceMesh, Topology};
use crate::engine::operators::curvature::lane_atan::atan2;
use crate::engine::operators::curvature::lane_math::{Lanes, select};
use crate::engine::operators::face_terms::FaceTerms;
use crate::engine::simd::prefetch;
use crate::engine::vector::{axpy, norm2, sub};

/// The 1-ring integrals of one vertex.
#[derive(Debug, Clone, Copy)]
pub struct RingSums<const N: usize> {
    /// Vertex area `A_i` of the requested kind (mesh units squared).
    pub area: f64,
    /// `(L x)_i`, the integrated mean curvature normal (mesh units).
    pub laplacian: [f64; N],
    /// Sum of the incident faces' angles at the vertex (radians), degenerate faces included:
    /// angles from `atan2` stay accurate on slivers.
    pub angle_sum: f64,
    /// Some incident face is degenerate and was left out of `area` and `laplacian`.
    pub touches_degenerate: bool,
}

/// One non-degenerate face of a vertex's fan, as seen from the vertex: the two edges from the
/// vertex, to the face's next vertex (`face[k + 1]`) and to its previous one (`face[k + 2]`),
/// in that order in every array.
pub struct RingCorner<const N: usize> {
    /// `x_next - x_i` and `x_prev - x_i`, bit for bit the face's canonical edge vectors (up to
    /// sign), so `edges[0] x edges[1]` is the face's area vector.
    pub edges: [[f64; N]; 2],
    /// Squared lengths of `edges`.
    pub edge_len2: [f64; 2],
}

/// Reused per-task buffers of [`ring_sums`], one entry per distinct neighbour `j` of the vertex
/// at hand, in `Topology::neighbors(v)` order. On return of [`ring_sums`] they hold:
///
/// - `edges[j] = x_j - x_i` and `edge_len2[j] = |x_j - x_i|^2`: computed once per neighbour,
///   in one tight loop that has the processor fetch the ring's scattered positions all at once
///   (fetched one face at a time they were a fifth of the pass), then read by every face of
///   the fan and by callers (the direction fit) without recomputing them;
/// - `weights[j] = w_ij = (cot a_ij + cot b_ij) / 2`, `L`'s edge weight: the faces' halves
///   added in face order from both ends of the edge, so both ends get the same bits and the
///   assembled `L` is exactly symmetric. Degenerate faces add nothing.
#[derive(Debug, Clone)]
pub struct RingScratch<const N: usize> {
    pub edges: Vec<[f64; N]>,
    pub edge_len2: Vec<f64>,
    pub weights: Vec<f64>,
}

impl<const N: usize> Default for RingScratch<N> {
    fn default() -> Self {
        Self {
            edges: Vec::new(),
            edge_len2: Vec::new(),
            weights: Vec::new(),
        }
    }
}

/// Options shared by every 1-ring computation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RingParams {
    pub area: AreaKind,
    /// See [`crate::engine::geometry::DEFAULT_DEGENERATE_TOLERANCE`].
    pub degenerate_tolerance: f64,
}

impl Default for RingParams {
    fn default() -> Self {
        Self {
            area: AreaKind::Mixed,
            degenerate_tolerance: crate::engine::geometry::DEFAULT_DEGENERATE_TOLERANCE,
        }
    }
}

/// The 1-ring sums of vertex `v`, with `faces` the mesh's [`FaceTerms`]
/// ([`super::face_terms::face_terms`] with `params.degenerate_tolerance`). `visit(corner)` is
/// called for every non-degenerate incident face, in face order, so a caller can accumulate
/// more per-face terms (face normals) in the same loop. On return `scratch` holds the
/// per-neighbour edges, squared lengths and edge weights of `topology.neighbors(v)`.
///
/// `(L x)_i` is summed per neighbour, `sum_j w_ij (x_i - x_j)`, from the same weights as `L`'s
/// row `i`: half the vector operations of a sum per face edge.
#[inline]
pub fn ring_sums<const N: usize>(
    v: usize,
    mesh: &SurfaceMesh<N>,
    topology: &Topology,
    faces: &[FaceTerms],
    params: &RingParams,
    scratch: &mut RingScratch<N>,
    mut visit: impl FnMut(RingCorner<N>),
) -> RingSums<N> {
    let positions = mesh.positions();
    let neighbors = topology.neighbors(v);
    let x = &positions[v];
    let RingScratch {
        edges,
        edge_len2,
        weights,
    } = scratch;
    edges.clear();
    edges.extend(neighbors.iter().map(|&j| sub(&positions[j as usize], x)));
    edge_len2.clear();
    edge_len2.extend(edges.iter().map(norm2));
    weights.clear();
    weights.resize(neighbors.len(), 0.0);
    let (edges, edge_len2) = (&edges[..], &edge_len2[..]);
    let mut sums = RingSums {
        area: 0.0,
        laplacian: [0.0; N],
        angle_sum: 0.0,
        touches_degenerate: false,
    };
    let mut turn = AngleSum::default();
    let slots = topology.corner_slots(v);
    for (&corner, &[next_slot, prev_slot]) in topology.corners(v).iter().zip(slots) {
        let k = corner as usize % 3;
        let [k1, k2] = NEXT_CORNERS[k];
        // Past 65534 neighbours the slot does not fit in u16: search (never on real meshes).
        let slot = |s: u16, local: usize| {
            if s == NO_SLOT {
                let j = mesh.faces()[corner as usize / 3][local];
                neighbors
                    .binary_search(&j)
                    .expect("corner neighbour is a neighbour")
            } else {
                s as usize
            }
        };
        let neighbor_slots = [slot(next_slot, k1), slot(prev_slot, k2)];
        let terms = &faces[corner as usize / 3];
        if terms.is_degenerate() {
            // The angle of a sliver still counts (from atan2 of its own dot and wedge).
            let mut p = [x; 3];
            p[k1] = &positions[neighbors[neighbor_slots[0]] as usize];
            p[k2] = &positions[neighbors[neighbor_slots[1]] as usize];
            let tri = TriangleGeometry::new(p, params.degenerate_tolerance);
            turn.add_corner(tri.corner_dots[k], tri.double_area, 0.0, true);
            sums.touches_degenerate = true;
            continue;
        }
        turn.add_factor(terms.cot[k], 1.0);
        let corner_len2 = [edge_len2[neighbor_slots[0]], edge_len2[neighbor_slots[1]]];
        sums.area += terms.corner_area(k, params.area, corner_len2[0], corner_len2[1]);
        // The edge to the next vertex is opposite corner k + 2, the edge to the previous one
        // opposite corner k + 1.
        weights[neighbor_slots[0]] += 0.5 * terms.cot[k2];
        weights[neighbor_slots[1]] += 0.5 * terms.cot[k1];
        visit(RingCorner {
            edges: [edges[neighbor_slots[0]], edges[neighbor_slots[1]]],
            edge_len2: corner_len2,
        });
    }
    // (L x)_i = sum_j w_ij (x_i - x_j), in the topology's sum order (around the fan where the
    // corners are in fan order, as the lane kernel sums).
    for p in topology.neighbor_sum_order(v) {
        axpy(&mut sums.laplacian, -weights[p], &edges[p]);
    }
    sums.angle_sum = turn.total();
    sums
}

/// `[k + 1, k + 2] mod 3` for corner `k`, without the divisions.
pub(crate) const NEXT_CORNERS: [[usize; 2]; 3] = [[1, 2], [2, 0], [0, 1]];

/// Asks the processor to start fetching the positions of vertex `v`'s neighbours and its faces'
/// terms, so that a pass over vertices can have the ring it will need in a few vertices arrive
/// while it computes the current one (the fetches of scattered positions were a fifth of the
/// per-vertex pass). A hint only: no effect on any result, and nothing on other architectures.
#[inline(always)]
pub fn prefetch_ring<const N: usize>(
    mesh: &SurfaceMesh<N>,
    topology: &Topology,
    faces: &[FaceTerms],
    v: usize,
) {
    let positions = mesh.positions();
    for &j in topology.neighbors(v) {
        prefetch(&positions[j as usize]);
    }
    for &c in topology.corners(v) {
        prefetch(&faces[c as usize / 3]);
    }
}

/// The exact sum of a fan's angles with one `atan2` per vertex instead of one per corner.
///
/// Corner angle `k` is `arg(c_k + i s_k)` with `c_k = a . b` and `s_k = |a ∧ b| >= 0`, so the
/// angle sum is the argument of the product of these complex numbers plus whole turns. Each
/// factor turns the product by an angle in `[0, pi]`, so a whole turn is completed exactly when
/// the product moves from the lower half-plane (or the negative real axis) to the upper one
/// (or the positive real axis); counting those moves on the computed product and adding the
/// final `atan2` gives the unwrapped sum, accurate to a few ulp per factor, as good as summing
/// per-corner `atan2`s and several times cheaper.
///
/// Non-degenerate factors are taken as `(cot, 1)`, scaled by `1 / s` for free from the
/// cotangent; degenerate ones (`s ~ 0`) as `(c, s) / max(|c|, s)`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct AngleSum {
    re: f64,
    im: f64,
    turns: u32,
}

impl Default for AngleSum {
    fn default() -> Self {
        Self {
            re: 1.0,
            im: 0.0,
            turns: 0,
        }
    }
}

impl AngleSum {
    /// Adds the angle `arg(re + i im)`, `im >= 0`, of a factor with modulus at least 1.
    #[inline(always)]
    pub(crate) fn add_factor(&mut self, re: f64, im: f64) {
        // Non-short-circuit `&` and `|`: flag arithmetic instead of branches, which the turn,
        // completed at a different corner of every vertex, would mispredict.
        let below = (self.im < 0.0) | ((self.im == 0.0) & (self.re < 0.0));
        let (r, i) = (self.re * re - self.im * im, self.re * im + self.im * re);
        let above = (i > 0.0) | ((i == 0.0) & (r > 0.0));
        self.turns += (below & above) as u32;
        // Every factor has modulus >= 1 (`(cot, 1)`, or `(c, s) / max(|c|, s)`), so the
        // product only grows: rescale it long before it could overflow.
        let size = r.abs() + i.abs();
        if size > 1e100 {
            let inv = 1.0 / size;
            (self.re, self.im) = (r * inv, i * inv);
        } else {
            (self.re, self.im) = (r, i);
        }
    }

    /// Adds the angle of a corner with dot product `c` and wedge norm `s`.
    #[inline(always)]
    pub(crate) fn add_corner(&mut self, c: f64, s: f64, cot: f64, degenerate: bool) {
        if !degenerate {
            self.add_factor(cot, 1.0);
        } else if s != 0.0 || c != 0.0 {
            let inv = 1.0 / c.abs().max(s);
            self.add_factor(c * inv, s * inv);
        }
        // c = s = 0: a corner between coincident points, atan2(0, 0) = 0.
    }

    /// The unwrapped sum in radians.
    pub(crate) fn total(&self) -> f64 {
        let lane = |x: f64| Lanes::splat(x);
        unwrap_turns(lane(self.im), lane(self.re), lane(self.turns as f64)).0[0]
    }
}

/// `arg(re + i im)` in `[0, 2 pi)` plus `turns` whole turns, per lane: [`AngleSum::total`] and
/// the lane kernel's four sums at once (the same operations, so the same bits), with the lane
/// `atan2` of [`super::curvature::lane_atan`].
#[inline(always)]
pub(crate) fn unwrap_turns(im: Lanes, re: Lanes, turns: Lanes) -> Lanes {
    let tau = Lanes::splat(std::f64::consts::TAU);
    let arg = atan2(im, re);
    // atan2 lies in [-pi, pi]; the product's argument in [0, 2 pi).
    let arg = select(arg.lt(Lanes::ZERO), arg + tau, arg);
    arg + turns * tau
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_sum_matches_per_corner_atan2() {
        // Many fans, including sums beyond 2 pi (saddles) and angles near 0 and pi.
        let mut rng = crate::engine::shapes::SplitMix64::new(5);
        for _ in 0..2000 {
            let corners = 3 + (rng.next_u64() % 12) as usize;
            let mut sum = AngleSum::default();
            let mut exact = 0.0;
            for _ in 0..corners {
                let t = rng.unit() * std::f64::consts::PI;
                let r = 10f64.powf(rng.symmetric(6.0));
                let (s, c) = ((r * t.sin()).abs(), r * t.cos());
                let degenerate = rng.unit() < 0.1;
                sum.add_corner(c, s, c / s, degenerate);
                exact += s.atan2(c);
            }
            // Exact angles 0 and pi too.
            sum.add_corner(-2.0, 0.0, f64::NEG_INFINITY, true);
            sum.add_corner(3.0, 0.0, f64::INFINITY, true);
            sum.add_corner(0.0, 0.0, f64::NAN, true);
            exact += std::f64::consts::PI;
            let got = sum.total();
            assert!(
                (got - exact).abs() < 1e-13 * exact.max(1.0),
                "{got} vs {exact}"
            );
        }
    }
}

//! Interpolated corrected curvature measures (Lachaud, Romon, Thibert and Coeurjolly 2020,
//! "Interpolated corrected curvature measures for polygonal surfaces"), as CGAL's
//! `interpolated_corrected_curvatures` and DGtal compute them.
//!
//! The normal is interpolated linearly over each triangle from its corners' unit normals `u_k`
//! (the normals of jets fitted through each vertex over two rings,
//! [`super::jet::nested_fitted_normals`]: the measures converge with the normals' accuracy;
//! the faces' angle-weighted normals cost 1.3 % in H on a regular sphere cap, the one-ring
//! jets' [`super::jet::fitted_normals`] made the regular meshes' error 2.5x `meyer`'s); with
//! `x_01 = x_1 - x_0`, `x_02 = x_2 - x_0`, `u_01 = u_1 - u_0`, `u_02 = u_2 - u_0` and
//! `u_m = (u_0 + u_1 + u_2) / 3`, the face's measures have closed forms:
//!
//! - `mu0 = 1/2 u_m . (x_01 x x_02)` (corrected area);
//! - `mu1 = 1/2 u_m . ((u_0 - u_2) x x_01 + (u_1 - u_0) x x_02)` (corrected mean curvature,
//!   `2 H` times area; the paper's `sum_k (u_{k+2} - u_{k+1}) x x_k` written relative to `x_0`);
//! - `mu2 = 1/2 u_0 . (u_1 x u_2)` (corrected Gaussian curvature, `K` times area);
//! - `muXY[i][j] = 1/2 u_m . (u_02[j] (e_i x x_01) - u_01[j] (e_i x x_02))` (anisotropic),
//!   of which only the symmetric part is kept (the estimate uses no other).
//!
//! At a vertex `p` they are summed over the faces of a ball of radius `r` around `p`, faces
//! the ball cuts weighted by CGAL's estimate of the fraction inside,
//! `(r - d_min) / (d_max - d_min)` with `d_min` the least distance from `p` of the face's
//! corners and centroid and `d_max` the largest corner distance. The faces are those with a
//! corner among the ball's vertices ([`super::neighbourhood`]); radius 0 takes the vertex's
//! own faces whole. Unlike CGAL, the ball's weights are then centred on the vertex
//! ([`Moments`]: each face's weight times `1 + a . d_f`, `d_f` its centroid's tangent offset,
//! `a` chosen so that the weighted measures' centroid is the vertex), which removes the
//! first-order error of a curvature varying across an irregular ball. Then
//! `H = mu1 / (2 mu0)`, `K = mu2 / mu0` (on a sphere wound outward both are positive: the
//! engine's sign), `k1, k2 = H +- sqrt(max(0, H^2 - K))` (flagged `clamped`
//! where the difference is negative, as the paper's eqs. 10-11), and `e1` is the eigenvector of
//! the larger eigenvalue of `-sym(muXY) / mu0` in the vertex's tangent plane (the direction of
//! largest normal curvature; CGAL's `max_direction`).

use crate::engine::estimators::dense::tangent_eigen;
use crate::engine::estimators::neighbourhood::Neighbourhood;
use crate::engine::estimators::{Estimate, EstimatorInput, VertexOutcome};
use crate::engine::operators::curvature::lane_math::{LANES, Lanes, select};
use crate::engine::simd::{avx2_or_portable, prefetch};
use crate::engine::vector::{cross, dot, norm2, sub, tangent_basis};

/// One face's measures: `[mu0, mu1, mu2]` and the symmetric part of `muXY` as
/// `[xx, xy, xz, yy, yz, zz]`.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct FaceMeasures {
    pub mu: [f64; 3],
    pub mu_xy: [f64; 6],
}

impl FaceMeasures {
    fn add_scaled(&mut self, s: f64, other: &FaceMeasures) {
        for (a, b) in self.mu.iter_mut().zip(&other.mu) {
            *a += s * b;
        }
        for (a, b) in self.mu_xy.iter_mut().zip(&other.mu_xy) {
            *a += s * b;
        }
    }
}

/// The measures of the triangle `x` with corner normals `u` (module docs); zero where a
/// normal is undefined.
pub(crate) fn face_measures(x: [&[f64; 3]; 3], u: [&[f64; 3]; 3]) -> FaceMeasures {
    if u.iter().any(|n| !n[0].is_finite()) {
        return FaceMeasures::default();
    }
    let (x01, x02) = (sub(x[1], x[0]), sub(x[2], x[0]));
    let (u01, u02) = (sub(u[1], u[0]), sub(u[2], u[0]));
    let um: [f64; 3] = std::array::from_fn(|k| (u[0][k] + u[1][k] + u[2][k]) / 3.0);
    let mu0 = 0.5 * dot(&um, &cross(&x01, &x02));
    let u20 = sub(u[0], u[2]);
    let mu1 = 0.5 * (dot(&um, &cross(&u20, &x01)) + dot(&um, &cross(&u01, &x02)));
    let mu2 = 0.5 * dot(u[0], &cross(u[1], u[2]));
    // u_m . (e_i x a) = (a x u_m)[i].
    let (a, b) = (cross(&x01, &um), cross(&x02, &um));
    let xy = |i: usize, j: usize| 0.5 * (u02[j] * a[i] - u01[j] * b[i]);
    let sym = |i: usize, j: usize| 0.5 * (xy(i, j) + xy(j, i));
    FaceMeasures {
        mu: [mu0, mu1, mu2],
        mu_xy: [
            sym(0, 0),
            sym(0, 1),
            sym(0, 2),
            sym(1, 1),
            sym(1, 2),
            sym(2, 2),
        ],
    }
}

/// The squared distances from `c` that CGAL's fraction of the triangle `x` inside a ball
/// around `c` reads: `(d_min^2, d_max^2)`, the least and the largest of its corners' and its
/// centroid's (`centroid_offset`, the centroid minus `c`, which the caller has).
fn squared_extent(x: [&[f64; 3]; 3], c: &[f64; 3], centroid_offset: &[f64; 3]) -> (f64, f64) {
    let mut d_min = norm2(centroid_offset);
    let mut d_max = d_min;
    for p in x {
        let d = norm2(&sub(p, c));
        d_min = d_min.min(d);
        d_max = d_max.max(d);
    }
    (d_min, d_max)
}

/// CGAL's fraction of a triangle inside the ball of radius `r`, from its
/// [`squared_extent`]: 1 when it is within the radius, 0 when the nearest of corners and
/// centroid is outside, `(r - d_min) / (d_max - d_min)` in between. The scalar form of
/// [`fractions_in_ball`].
fn fraction_in_ball(nearest2: f64, farthest2: f64, r: f64) -> f64 {
    let r2 = r * r;
    if farthest2 <= r2 {
        1.0
    } else if r2 <= nearest2 {
        0.0
    } else {
        let (d_min, d_max) = (nearest2.sqrt(), farthest2.sqrt());
        (r - d_min) / (d_max - d_min)
    }
}

/// [`fraction_in_ball`] of every face `reached`, four at a time (the same IEEE operations, so
/// the same bits): each cut face costs two square roots and a division (with them in lanes,
/// and the faces' measures prefetched, the CLI's `icc` on a million vertices took 7 % less
/// wall time).
fn fractions_in_ball(reached: &mut ReachedFaces, r: f64) {
    avx2_or_portable!(
        fractions_in_ball_avx2,
        fractions_in_ball_portable(reached, r)
    )
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn fractions_in_ball_avx2(reached: &mut ReachedFaces, r: f64) {
    fractions_in_ball_portable(reached, r)
}

#[inline(always)]
fn fractions_in_ball_portable(reached: &mut ReachedFaces, r: f64) {
    let ReachedFaces {
        nearest2,
        farthest2,
        fraction,
        ..
    } = reached;
    let count = nearest2.len();
    fraction.clear();
    fraction.resize(count.next_multiple_of(LANES), 0.0);
    let (r_lanes, r2) = (Lanes::splat(r), Lanes::splat(r * r));
    let chunks = nearest2
        .chunks_exact(LANES)
        .zip(farthest2.chunks_exact(LANES));
    for ((near2, far2), out) in chunks.zip(fraction.chunks_exact_mut(LANES)) {
        let (near2, far2) = (Lanes::from_fn(|l| near2[l]), Lanes::from_fn(|l| far2[l]));
        let (near, far) = (near2.sqrt(), far2.sqrt());
        let cut = (r_lanes - near) / (far - near);
        let inside = select(near2.ge(r2), Lanes::ZERO, cut);
        out.copy_from_slice(&select(r2.ge(far2), Lanes::splat(1.0), inside).0);
    }
    let tail = count - count % LANES;
    for k in tail..count {
        fraction[k] = fraction_in_ball(nearest2[k], farthest2[k], r);
    }
    fraction.truncate(count);
}

/// One rayon task's buffers: the ball, the faces it reaches, and the faces it sums with their
/// weights.
struct Scratch {
    ball: Neighbourhood,
    reached: ReachedFaces,
    faces: Vec<BallFace>,
}

/// The faces a ball reaches, each once, before their fractions are known: columns, so that
/// [`fractions_in_ball`] reads them four at a time.
#[derive(Default)]
struct ReachedFaces {
    face: Vec<u32>,
    /// The centroid's offset from the vertex in the vertex's tangent basis (mesh units).
    offset: Vec<[f64; 2]>,
    /// [`squared_extent`]'s `d_min^2`, 0 for a face whose corners are all in the ball.
    nearest2: Vec<f64>,
    /// [`squared_extent`]'s `d_max^2`, 0 for a face whose corners are all in the ball (the
    /// whole face: the ball's vertices are within the radius).
    farthest2: Vec<f64>,
    /// [`fraction_in_ball`] of each.
    fraction: Vec<f64>,
}

impl ReachedFaces {
    fn clear(&mut self) {
        self.face.clear();
        self.offset.clear();
        self.nearest2.clear();
        self.farthest2.clear();
    }
}

/// A face of a vertex's ball: its index, CGAL's fraction inside the ball, and its centroid's
/// offset from the vertex in the vertex's tangent basis (mesh units).
struct BallFace {
    face: u32,
    fraction: f64,
    offset: [f64; 2],
}

/// The estimates of every vertex `computed` accepts: see the module docs. `radius` in mesh
/// units (0: the vertex's own faces).
pub(crate) fn estimate(input: &EstimatorInput) -> Vec<Option<VertexOutcome>> {
    let (mesh, topology, radius) = (input.mesh, input.topology, input.radius);
    let positions = mesh.positions();
    let faces = mesh.faces();
    let measures = input.per_face(face_measures);
    let h = input.mean_edge_length;
    let new_scratch = |vertex_count| Scratch {
        ball: Neighbourhood::new(vertex_count),
        reached: ReachedFaces::default(),
        faces: Vec::new(),
    };
    input.per_vertex(new_scratch, |scratch, v| {
        let (t1, t2) = tangent_basis(&input.normals[v]);
        let (sum, face_count) = if radius > 0.0 {
            let Scratch {
                ball,
                reached,
                faces: ball_faces,
            } = scratch;
            let c = &positions[v];
            // First pass: the faces the ball reaches, their offsets and extents.
            reached.clear();
            ball.gather_ball(mesh, topology, v as u32, radius);
            for &w in &ball.vertices {
                for &corner in topology.corners(w as usize) {
                    let face = corner as usize / 3;
                    let f = &faces[face];
                    // Each face once: from its least-indexed corner in the ball (`w` is one).
                    let (mut every_corner_inside, mut owned) = (true, true);
                    for &i in f {
                        if i != w {
                            let inside = ball.contains(i);
                            every_corner_inside &= inside;
                            owned &= !(inside && i < w);
                        }
                    }
                    if !owned {
                        continue;
                    }
                    // Read a pass later, at faces scattered over the mesh.
                    prefetch(&measures[face]);
                    let x = f.map(|i| &positions[i as usize]);
                    // The centroid's offset (times 1/3 rather than three divisions: this loop
                    // is the estimator's hot path).
                    let offset: [f64; 3] =
                        std::array::from_fn(|k| (x[0][k] + x[1][k] + x[2][k]) * (1.0 / 3.0) - c[k]);
                    let (nearest2, farthest2) = if every_corner_inside {
                        (0.0, 0.0)
                    } else {
                        squared_extent(x, c, &offset)
                    };
                    reached.face.push(face as u32);
                    reached.offset.push([dot(&offset, &t1), dot(&offset, &t2)]);
                    reached.nearest2.push(nearest2);
                    reached.farthest2.push(farthest2);
                }
            }
            fractions_in_ball(reached, radius);
            // Second pass: the faces inside, and the moments of the corrected area that give
            // the centring's shift.
            let mut moments = Moments::default();
            ball_faces.clear();
            for ((&face, &d), &fraction) in reached
                .face
                .iter()
                .zip(&reached.offset)
                .zip(&reached.fraction)
            {
                if fraction > 0.0 {
                    moments.add(fraction * measures[face as usize].mu[0], d);
                    ball_faces.push(BallFace {
                        face,
                        fraction,
                        offset: d,
                    });
                }
            }
            // Third pass: the measures with the centred weights.
            let sum = centred_sum(ball_faces, &measures, moments.shift());
            (sum, ball_faces.len())
        } else {
            let mut sum = FaceMeasures::default();
            for &corner in topology.corners(v) {
                sum.add_scaled(1.0, &measures[corner as usize / 3]);
            }
            (sum, topology.corners(v).len())
        };
        Some((measures_to_estimate(&sum, (&t1, &t2), h), face_count))
    })
}

/// The sum of the measures of `ball_faces` with the weights `fraction (1 + a . offset)`
/// (`a` from [`Moments::shift`]).
fn centred_sum(ball_faces: &[BallFace], measures: &[FaceMeasures], a: [f64; 2]) -> FaceMeasures {
    let mut sum = FaceMeasures::default();
    for b in ball_faces {
        let weight = b.fraction * (1.0 + a[0] * b.offset[0] + a[1] * b.offset[1]);
        sum.add_scaled(weight, &measures[b.face as usize]);
    }
    sum
}

/// The first and second moments, in the vertex's tangent plane, of the corrected area a ball
/// sums: what centres the ball's weights on the vertex. A face's measures sit, to first order,
/// at its centroid `c_f`; with `d_f` its offset from the vertex `p` in the tangent basis
/// `(t1, t2)` of the vertex normal, the ball's sum of `w_f mu_f` estimates a measure about the
/// point `sum w_f mu0_f d_f / sum w_f mu0_f`, off `p` where the faces are irregular or the ball
/// cuts them unevenly (CGAL's fractions), so that a curvature varying across the ball is read
/// there: a first-order error of `grad H . offset` (on the accuracy harness's paraboloid
/// jittered by 0.2 h, `icc`'s median H error was 1.27x libigl's quadric with CGAL's weights,
/// 0.57x with these). The weights `w_f (1 + a . d_f)`
/// with `a` chosen so that `sum w_f (1 + a . d_f) mu0_f d_f = 0` (`a = -M2^-1 M1`, `M1` and
/// `M2` the first and second moments of `w mu0`) put the estimate at `p`: exact for `H` and
/// `K` varying linearly over the ball (a moving-least-squares linear correction of the
/// kernel). On a symmetric ball (a regular mesh) `M1 = 0` and nothing changes. Where the
/// ball is one-sided (at and near a boundary) the shift would extrapolate: `a` is shortened
/// so that no weight turns negative, `|a| max |d_f| <= 1` (a bound of 1/2 changed `icc`'s
/// medians on the harness's irregular rows by 1 to 3 % and made one of its cells fail).
#[derive(Default)]
struct Moments {
    /// `M1 = sum w mu0 d`.
    first: [f64; 2],
    /// `M2 = sum w mu0 d d^T`, as `(xx, xy, yy)`.
    second: [f64; 3],
    /// `max |d|^2`.
    reach2: f64,
}

impl Moments {
    /// Adds a face of weighted corrected area `w mu0` at tangent offset `d` (mesh units).
    fn add(&mut self, weighted_area: f64, d: [f64; 2]) {
        self.first[0] += weighted_area * d[0];
        self.first[1] += weighted_area * d[1];
        self.second[0] += weighted_area * d[0] * d[0];
        self.second[1] += weighted_area * d[0] * d[1];
        self.second[2] += weighted_area * d[1] * d[1];
        self.reach2 = self.reach2.max(d[0] * d[0] + d[1] * d[1]);
    }

    /// The shift `a = -M2^-1 M1` (1 / mesh units) of the weights `w (1 + a . d)`, shortened to
    /// `|a| max |d| <= 1`; zero where `M2` is singular to rounding (the faces' centroids on a
    /// line).
    fn shift(&self) -> [f64; 2] {
        // By Cramer's rule.
        let [xx, xy, yy] = self.second;
        let det = xx * yy - xy * xy;
        if !(det > 1e-12 * (xx + yy) * (xx + yy)) {
            return [0.0; 2];
        }
        let [m0, m1] = self.first;
        let shift = [-(yy * m0 - xy * m1) / det, -(xx * m1 - xy * m0) / det];
        let largest_change2 = (shift[0] * shift[0] + shift[1] * shift[1]) * self.reach2;
        if largest_change2 > 1.0 {
            let shorten = 1.0 / largest_change2.sqrt();
            return shift.map(|x| x * shorten);
        }
        shift
    }
}

/// `H`, `K`, `k1`, `k2` and `e1` from a vertex's summed measures (module docs), `(t1, t2)` the
/// tangent basis of its normal; `None` when the corrected area is not positive.
fn measures_to_estimate(
    m: &FaceMeasures,
    (t1, t2): (&[f64; 3], &[f64; 3]),
    length_scale: f64,
) -> Option<Estimate> {
    let [mu0, mu1, mu2] = m.mu;
    if !(mu0 > 0.0) {
        return None;
    }
    let mean_curvature = mu1 / (2.0 * mu0);
    let gaussian_curvature = mu2 / mu0;
    let [xx, xy, xz, yy, yz, zz] = m.mu_xy.map(|s| -s / mu0);
    let tensor = [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]];
    let (_, _, e1) = tangent_eigen(&tensor, t1, t2);
    Estimate::from_mean_and_gaussian(mean_curvature, gaussian_curvature, e1, length_scale)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fractions four at a time are the scalar ones, bit for bit, at every count (the
    /// tail too): faces inside, outside, cut, on the radius, degenerate (`d_min = d_max`), the
    /// whole faces' zeros, and NaN; and the scalar form is CGAL's fraction: 1 inside, 0
    /// outside, `(r - d_min) / (d_max - d_min)` between.
    #[test]
    fn the_fractions_in_lanes_are_the_scalar_ones() {
        use crate::engine::shapes::SplitMix64;
        let r = 1.3;
        assert_eq!(fraction_in_ball(0.0, 0.0, r), 1.0);
        assert_eq!(fraction_in_ball(0.25, r * r, r), 1.0);
        assert_eq!(fraction_in_ball(r * r, 4.0, r), 0.0);
        assert_eq!(fraction_in_ball(2.0, 2.0, r), 0.0);
        let cut = fraction_in_ball(1.0, 4.0, r);
        assert!((cut - 0.3).abs() < 1e-15, "{cut}");
        let mut rng = SplitMix64::new(11);
        let pick = |rng: &mut SplitMix64| match rng.below(8) {
            0 => 0.0,
            1 => r * r,
            2 => f64::NAN,
            _ => rng.symmetric(1.0).abs() * 4.0 * r * r,
        };
        for count in 0..40 {
            let mut reached = ReachedFaces::default();
            for _ in 0..count {
                let (a, b) = (pick(&mut rng), pick(&mut rng));
                let (near, far) = if rng.below(6) == 0 {
                    (a, a)
                } else {
                    (a.min(b), a.max(b))
                };
                reached.face.push(0);
                reached.offset.push([0.0; 2]);
                reached.nearest2.push(near);
                reached.farthest2.push(far);
            }
            fractions_in_ball(&mut reached, r);
            assert_eq!(reached.fraction.len(), count);
            for k in 0..count {
                let scalar = fraction_in_ball(reached.nearest2[k], reached.farthest2[k], r);
                assert_eq!(
                    reached.fraction[k].to_bits(),
                    scalar.to_bits(),
                    "face {k} of {count}: {} {}",
                    reached.nearest2[k],
                    reached.farthest2[k]
                );
            }
        }
    }

    /// Faces whose measures are those of a curvature varying linearly in the tangent plane,
    /// `mu1 = 2 H(d) mu0` and `mu2 = K(d) mu0`, at offsets that are not centred on the vertex:
    /// the plain sum reads `H` and `K` at the offsets' mean, the corrected one at the vertex,
    /// to rounding.
    #[test]
    fn the_first_moment_correction_is_exact_for_linear_curvature() {
        let (h0, grad_h, k0, grad_k) = (0.7, [0.3, -0.2], 0.45, [-0.1, 0.25]);
        let (mut measures, mut ball_faces) = (Vec::new(), Vec::new());
        let mut moments = Moments::default();
        // A ring of six faces of growing distance and area, and falling weight (a cut ball's).
        for i in 0..6 {
            let (angle, distance) = (1.05 * i as f64 + 0.2, 0.8 + 0.1 * i as f64);
            let d = [distance * angle.cos(), distance * angle.sin()];
            let (area, w) = (0.4 + 0.1 * i as f64, 1.0 - 0.12 * i as f64);
            let h = h0 + grad_h[0] * d[0] + grad_h[1] * d[1];
            let k = k0 + grad_k[0] * d[0] + grad_k[1] * d[1];
            measures.push(FaceMeasures {
                mu: [area, 2.0 * h * area, k * area],
                mu_xy: [0.0; 6],
            });
            moments.add(w * area, d);
            ball_faces.push(BallFace {
                face: i,
                fraction: w,
                offset: d,
            });
        }
        let plain = centred_sum(&ball_faces, &measures, [0.0; 2]);
        let plain_h = plain.mu[1] / (2.0 * plain.mu[0]);
        assert!(
            (plain_h - h0).abs() > 0.01,
            "the offsets are not centred: {plain_h}"
        );
        let sum = centred_sum(&ball_faces, &measures, moments.shift());
        let (h, k) = (sum.mu[1] / (2.0 * sum.mu[0]), sum.mu[2] / sum.mu[0]);
        assert!((h - h0).abs() < 1e-14 && (k - k0).abs() < 1e-14, "{h} {k}");
        // A one-sided ball (a boundary's): the shift is shortened, no weight negative and at
        // most doubled, so the corrected area stays positive.
        let mut one_sided = Moments::default();
        let unit = [FaceMeasures {
            mu: [1.0, 1.0, 1.0],
            mu_xy: [0.0; 6],
        }];
        let mut ball_faces = Vec::new();
        for d in [[1.0, 0.1], [1.2, -0.1], [0.9, 0.0], [2.0, 0.05]] {
            one_sided.add(1.0, d);
            ball_faces.push(BallFace {
                face: 0,
                fraction: 1.0,
                offset: d,
            });
        }
        let a = one_sided.shift();
        for b in &ball_faces {
            let change = a[0] * b.offset[0] + a[1] * b.offset[1];
            assert!((-1.0..=1.0).contains(&change), "{a:?} {b:?}", b = b.offset);
        }
        let sum = centred_sum(&ball_faces, &unit, a);
        assert!(sum.mu[0] > 0.0 && sum.mu[0] <= 2.0 * 4.0, "{:?}", sum.mu);
        // Offsets on a line: the correction is undetermined, and there is none.
        let mut collinear = Moments::default();
        collinear.add(1.0, [1.0, 0.0]);
        collinear.add(1.0, [2.0, 0.0]);
        assert_eq!(collinear.shift(), [0.0; 2]);
    }
}

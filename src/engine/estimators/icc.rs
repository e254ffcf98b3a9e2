//! Interpolated corrected curvature measures (Lachaud, Romon, Thibert and Coeurjolly 2020,
//! "Interpolated corrected curvature measures for polygonal surfaces"), as CGAL's
//! `interpolated_corrected_curvatures` and DGtal compute them.
//!
//! The normal is interpolated linearly over each triangle from its corners' unit normals `u_k`
//! (the one-ring jets' normals, [`super::jet::fitted_normals`]: the measures converge with the
//! normals' accuracy, and the faces' angle-weighted normals cost 1.3 % in H on a regular sphere
//! cap); with `x_01 = x_1 - x_0`, `x_02 = x_2 - x_0`,
//! `u_01 = u_1 - u_0`, `u_02 = u_2 - u_0` and `u_m = (u_0 + u_1 + u_2) / 3`, the face's
//! measures have closed forms:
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
//! own faces whole. Then `H = mu1 / (2 mu0)`, `K = mu2 / mu0` (on a sphere wound outward both
//! are positive: the engine's sign), `k1, k2 = H +- sqrt(max(0, H^2 - K))` (flagged `clamped`
//! where the difference is negative, as the paper's eqs. 10-11), and `e1` is the eigenvector of
//! the larger eigenvalue of `-sym(muXY) / mu0` in the vertex's tangent plane (the direction of
//! largest normal curvature; CGAL's `max_direction`).

use crate::engine::estimators::dense::tangent_eigen;
use crate::engine::estimators::neighbourhood::Neighbourhood;
use crate::engine::estimators::{Estimate, EstimatorInput, VertexOutcome};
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

/// CGAL's fraction of the triangle `x` inside the ball of radius `r` around `c`: 1 when every
/// corner is inside, 0 when the nearest of corners and centroid is outside, linear in between.
fn face_in_ball_ratio(x: [&[f64; 3]; 3], r: f64, c: &[f64; 3]) -> f64 {
    let centroid: [f64; 3] = std::array::from_fn(|k| (x[0][k] + x[1][k] + x[2][k]) / 3.0);
    let mut d_min = norm2(&sub(&centroid, c));
    let mut d_max = d_min;
    for p in x {
        let d = norm2(&sub(p, c));
        d_min = d_min.min(d);
        d_max = d_max.max(d);
    }
    let r2 = r * r;
    if d_max <= r2 {
        1.0
    } else if r2 <= d_min {
        0.0
    } else {
        let (d_min, d_max) = (d_min.sqrt(), d_max.sqrt());
        (r - d_min) / (d_max - d_min)
    }
}

/// The estimates of every vertex `computed` accepts: see the module docs. `radius` in mesh
/// units (0: the vertex's own faces).
pub(crate) fn estimate(input: &EstimatorInput) -> Vec<Option<VertexOutcome>> {
    let (mesh, topology, radius) = (input.mesh, input.topology, input.radius);
    let positions = mesh.positions();
    let faces = mesh.faces();
    let measures = input.per_face(face_measures);
    let h = input.mean_edge_length;
    input.per_vertex(Neighbourhood::new, |ball, v| {
        let mut sum = FaceMeasures::default();
        let mut face_count = 0;
        if radius > 0.0 {
            let c = &positions[v];
            ball.gather_ball(mesh, topology, v as u32, radius);
            for &w in &ball.vertices {
                for &corner in topology.corners(w as usize) {
                    let face = corner as usize / 3;
                    let f = &faces[face];
                    // Each face once: from its least-indexed corner in the ball.
                    let owner = f.iter().copied().filter(|&i| ball.contains(i)).min();
                    if owner != Some(w) {
                        continue;
                    }
                    let ratio = face_in_ball_ratio(f.map(|i| &positions[i as usize]), radius, c);
                    if ratio > 0.0 {
                        sum.add_scaled(ratio, &measures[face]);
                        face_count += 1;
                    }
                }
            }
        } else {
            for &corner in topology.corners(v) {
                sum.add_scaled(1.0, &measures[corner as usize / 3]);
                face_count += 1;
            }
        }
        (measures_to_estimate(&sum, &input.normals[v], h), face_count)
    })
}

/// `H`, `K`, `k1`, `k2` and `e1` from a vertex's summed measures (module docs); `None` when
/// the corrected area is not positive.
fn measures_to_estimate(m: &FaceMeasures, n: &[f64; 3], length_scale: f64) -> Option<Estimate> {
    let [mu0, mu1, mu2] = m.mu;
    if !(mu0 > 0.0) {
        return None;
    }
    let mean_curvature = mu1 / (2.0 * mu0);
    let gaussian_curvature = mu2 / mu0;
    let [xx, xy, xz, yy, yz, zz] = m.mu_xy.map(|s| -s / mu0);
    let tensor = [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]];
    let (t1, t2) = tangent_basis(n);
    let (_, _, e1) = tangent_eigen(&tensor, &t1, &t2);
    Estimate::from_mean_and_gaussian(mean_curvature, gaussian_curvature, e1, length_scale)
}

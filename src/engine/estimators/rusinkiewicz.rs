//! Rusinkiewicz (2004), "Estimating curvatures and their derivatives on triangle meshes".
//!
//! Per face, with unit vertex normals `n_k` (the one-ring jets', [`super::jet::fitted_normals`])
//! and
//! an orthonormal face frame `(u, v)`, the second fundamental form `II = [[a, b], [b, c]]` is
//! the least-squares solution of `II (e . u, e . v)^T = (dn . u, dn . v)^T` over the three
//! edges `e = p_{k+2} - p_{k+1}` and their normal differences `dn = n_{k+2} - n_{k+1}` (six
//! equations, three unknowns). On a sphere of radius `r` with outward normals `dn = e / r`, so
//! `II = I / r`: the engine's sign (`H > 0` bending away from the normal) with no flip.
//!
//! Each face's tensor, as the symmetric 3x3 `T_f = a u u^T + b (u v^T + v u^T) + c v v^T`, is
//! rotated into each corner vertex's tangent plane by the smallest rotation taking the face
//! normal to the vertex normal, and averaged with the corners' mixed-area shares (Meyer's
//! `A_mixed`, the paper's Voronoi weights made safe on obtuse faces). With a radius `r > 0`
//! the vertex tensors are averaged again over the ball of [`super::neighbourhood`], weighted
//! by their areas and rotated the same way. `k1 >= k2` and `e1` are the tangent eigenpairs.

use crate::engine::estimators::dense::tangent_eigen;
use crate::engine::estimators::neighbourhood::Neighbourhood;
use crate::engine::estimators::{Estimate, EstimatorInput, VertexOutcome};
use crate::engine::geometry::{AreaKind, DEFAULT_DEGENERATE_TOLERANCE, TriangleGeometry};
use crate::engine::vector::{cross, dot, normalized, sub, tangent_basis};
use rayon::prelude::*;

/// A symmetric 3x3 tensor.
pub(crate) type Tensor = [[f64; 3]; 3];

/// The face's second fundamental form as a 3x3 tensor in its plane, `None` on a degenerate
/// face or where the normals are undefined.
fn face_tensor(p: [&[f64; 3]; 3], n: [&[f64; 3]; 3]) -> Option<Tensor> {
    let tri = TriangleGeometry::new(p, DEFAULT_DEGENERATE_TOLERANCE);
    if tri.degenerate || n.iter().any(|n| !n[0].is_finite()) {
        return None;
    }
    let nf = normalized(&tri.area_vector())?;
    let u = normalized(&sub(p[1], p[0]))?;
    let v = cross(&nf, &u);
    // Normal equations of the six equations in (a, b, c).
    let mut m = [[0.0; 3]; 3];
    let mut rhs = [0.0; 3];
    for k in 0..3 {
        let (from, to) = ((k + 1) % 3, (k + 2) % 3);
        let e = sub(p[to], p[from]);
        let dn = sub(n[to], n[from]);
        let (eu, ev) = (dot(&e, &u), dot(&e, &v));
        let (du, dv) = (dot(&dn, &u), dot(&dn, &v));
        // Row (eu, ev, 0) = du and row (0, eu, ev) = dv.
        for (row, value) in [([eu, ev, 0.0], du), ([0.0, eu, ev], dv)] {
            for r in 0..3 {
                for c in 0..3 {
                    m[r][c] += row[r] * row[c];
                }
                rhs[r] += row[r] * value;
            }
        }
    }
    let [a, b, c] = solve_3x3(&m, &rhs)?;
    Some(std::array::from_fn(|r| {
        std::array::from_fn(|s| a * u[r] * u[s] + b * (u[r] * v[s] + v[r] * u[s]) + c * v[r] * v[s])
    }))
}

/// `m x = rhs` by Cramer's rule; `None` when `m` is singular.
fn solve_3x3(m: &[[f64; 3]; 3], rhs: &[f64; 3]) -> Option<[f64; 3]> {
    let det = dot(&m[0], &cross(&m[1], &m[2]));
    if !(det.abs() > 0.0) {
        return None;
    }
    let column = |k: usize, mm: &[[f64; 3]; 3]| -> [[f64; 3]; 3] {
        let mut out = *mm;
        for r in 0..3 {
            out[r][k] = rhs[r];
        }
        out
    };
    let x: [f64; 3] = std::array::from_fn(|k| {
        let mk = column(k, m);
        dot(&mk[0], &cross(&mk[1], &mk[2])) / det
    });
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// `R T R^T` with `R` the smallest rotation taking the unit `from` to the unit `to`
/// (Rodrigues: `R = I + [w]x + [w]x^2 / (1 + c)`, `w = from x to`, `c = from . to`). Normals
/// more than about 179 degrees apart have no smallest rotation; `T` is returned as it is.
pub(crate) fn rotate_tensor(t: &Tensor, from: &[f64; 3], to: &[f64; 3]) -> Tensor {
    let c = dot(from, to);
    if c < -0.9999 {
        return *t;
    }
    let w = cross(from, to);
    let wx = [[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]];
    let k = 1.0 / (1.0 + c);
    let r: Tensor = std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            let wx2: f64 = (0..3).map(|l| wx[i][l] * wx[l][j]).sum();
            f64::from(u8::from(i == j)) + wx[i][j] + k * wx2
        })
    });
    let rt: Tensor =
        std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|l| r[i][l] * t[l][j]).sum()));
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|l| rt[i][l] * r[j][l]).sum()))
}

fn add_scaled(acc: &mut Tensor, s: f64, t: &Tensor) {
    for (row, t_row) in acc.iter_mut().zip(t) {
        for (a, b) in row.iter_mut().zip(t_row) {
            *a += s * b;
        }
    }
}

/// The estimates of every vertex `computed` accepts: see the module docs. `radius` in mesh
/// units (0: the vertex's own faces only).
pub(crate) fn estimate(input: &EstimatorInput) -> Vec<Option<VertexOutcome>> {
    let (mesh, topology, normals) = (input.mesh, input.topology, input.normals);
    let positions = mesh.positions();
    let face_tensors = input.per_face(face_tensor);
    // Each vertex's tensor in its own tangent plane and the area it was averaged over.
    let vertex_tensors: Vec<Option<(Tensor, f64)>> = (0..mesh.vertex_count())
        .into_par_iter()
        .with_min_len(1024)
        .map(|v| {
            let n = &normals[v];
            if !n[0].is_finite() {
                return None;
            }
            let mut sum = [[0.0; 3]; 3];
            let mut area = 0.0;
            for &corner in topology.corners(v) {
                let face = corner as usize / 3;
                let Some(t) = &face_tensors[face] else {
                    continue;
                };
                let p = mesh.faces()[face].map(|i| &positions[i as usize]);
                let tri = TriangleGeometry::new(p, DEFAULT_DEGENERATE_TOLERANCE);
                let w = tri.corner_area(corner as usize % 3, AreaKind::Mixed);
                let nf = normalized(&tri.area_vector())?;
                add_scaled(&mut sum, w, &rotate_tensor(t, &nf, n));
                area += w;
            }
            (area > 0.0).then(|| {
                sum.iter_mut().flatten().for_each(|x| *x /= area);
                (sum, area)
            })
        })
        .collect();
    let h = input.mean_edge_length;
    input.per_vertex(Neighbourhood::new, |ball, v| {
        let n = &normals[v];
        let tensor = if input.radius > 0.0 {
            ball.gather_ball(mesh, topology, v as u32, input.radius);
            let mut sum = [[0.0; 3]; 3];
            let mut area = 0.0;
            for &j in &ball.vertices {
                if let Some((t, a)) = &vertex_tensors[j as usize] {
                    add_scaled(&mut sum, *a, &rotate_tensor(t, &normals[j as usize], n));
                    area += a;
                }
            }
            (area > 0.0).then(|| {
                sum.iter_mut().flatten().for_each(|x| *x /= area);
                sum
            })
        } else {
            vertex_tensors[v].map(|(t, _)| t)
        };
        let size = if input.radius > 0.0 {
            ball.vertices.len()
        } else {
            1 + topology.neighbors(v).len()
        };
        let estimate = tensor.map(|t| {
            let (t1, t2) = tangent_basis(n);
            let (k1, k2, e1) = tangent_eigen(&t, &t1, &t2);
            Estimate::from_principal(k1, k2, e1, h)
        });
        Some((estimate, size))
    })
}

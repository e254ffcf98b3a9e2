//! 3-manifolds in R^n: the tetrahedral operator against P1 finite elements built from
//! basis-function gradients, the dihedral cotangent formula, invariants, linear fields.

use std::f64::consts::PI;

use proptest::prelude::*;

use super::{
    apply, default_laplacian_of, dot3, limits, orthonormal_frame, random_values, sub3, tet_grid,
};
use crate::engine::mesh::VertexKind;
use crate::engine::nd::*;
use crate::engine::operators::laplacian::CsrMatrix;
use crate::engine::operators::ring::RingParams;
use crate::engine::shapes::SplitMix64;
use crate::engine::status::VertexStatus;
use crate::engine::vector::cross;

/// The P1 finite-element stiffness `V grad(l_a) . grad(l_b)` of a tetrahedron in R^3, with
/// `grad(l_a) = c / (c . (x_a - x_k))`, `c` the cross product of the opposite face's edges.
fn fem_stiffness_r3(p: [[f64; 3]; 4]) -> [[f64; 4]; 4] {
    let volume = dot3(
        &sub3(&p[1], &p[0]),
        &cross(&sub3(&p[2], &p[0]), &sub3(&p[3], &p[0])),
    )
    .abs()
        / 6.0;
    let gradients: Vec<[f64; 3]> = (0..4)
        .map(|a| {
            let [j, k, l] = [(a + 1) % 4, (a + 2) % 4, (a + 3) % 4];
            let c = cross(&sub3(&p[j], &p[k]), &sub3(&p[l], &p[k]));
            let s = dot3(&c, &sub3(&p[a], &p[k]));
            [c[0] / s, c[1] / s, c[2] / s]
        })
        .collect();
    std::array::from_fn(|a| std::array::from_fn(|b| volume * dot3(&gradients[a], &gradients[b])))
}

/// The same in R^n: an explicit orthonormal frame of the tetrahedron's span, local 3D
/// coordinates, barycentric gradients from the inverse of the local edge matrix by Gaussian
/// elimination.
fn fem_stiffness_rn(p: &[Vec<f64>]) -> [[f64; 4]; 4] {
    let n = p[0].len();
    let edges: Vec<Vec<f64>> = (1..4)
        .map(|i| (0..n).map(|r| p[i][r] - p[0][r]).collect())
        .collect();
    let mut frame: Vec<Vec<f64>> = Vec::new();
    for e in &edges {
        let mut v = e.clone();
        for _ in 0..2 {
            for q in &frame {
                let d: f64 = v.iter().zip(q).map(|(a, b)| a * b).sum();
                v.iter_mut().zip(q).for_each(|(a, b)| *a -= d * b);
            }
        }
        let norm = v.iter().map(|a| a * a).sum::<f64>().sqrt();
        frame.push(v.iter().map(|a| a / norm).collect());
    }
    // local[r][c] = frame_r . edge_c
    let local: Vec<Vec<f64>> = (0..3)
        .map(|r| {
            (0..3)
                .map(|c| frame[r].iter().zip(&edges[c]).map(|(a, b)| a * b).sum())
                .collect()
        })
        .collect();
    // Invert by Gauss-Jordan with partial pivoting.
    let mut m: Vec<Vec<f64>> = local
        .iter()
        .enumerate()
        .map(|(r, row)| {
            let mut row = row.clone();
            row.extend((0..3).map(|c| if c == r { 1.0 } else { 0.0 }));
            row
        })
        .collect();
    for col in 0..3 {
        let pivot = (col..3)
            .max_by(|&a, &b| m[a][col].abs().total_cmp(&m[b][col].abs()))
            .unwrap();
        m.swap(col, pivot);
        let d = m[col][col];
        m[col].iter_mut().for_each(|v| *v /= d);
        for r in 0..3 {
            if r != col {
                let f = m[r][col];
                let pivot_row = m[col].clone();
                m[r].iter_mut()
                    .zip(&pivot_row)
                    .for_each(|(v, p)| *v -= f * p);
            }
        }
    }
    let det = local[0][0] * (local[1][1] * local[2][2] - local[1][2] * local[2][1])
        - local[0][1] * (local[1][0] * local[2][2] - local[1][2] * local[2][0])
        + local[0][2] * (local[1][0] * local[2][1] - local[1][1] * local[2][0]);
    let volume = det.abs() / 6.0;
    // grad(l_i) for i = 1..3 is row i-1 of local^-1; grad(l_0) = -sum.
    let mut gradients = [[0.0; 3]; 4];
    for i in 0..3 {
        gradients[i + 1] = [m[i][3], m[i][4], m[i][5]];
    }
    gradients[0] = std::array::from_fn(|k| -(gradients[1][k] + gradients[2][k] + gradients[3][k]));
    std::array::from_fn(|a| std::array::from_fn(|b| volume * dot3(&gradients[a], &gradients[b])))
}

/// Assembles the element matrices `element(c)` into a dense `#V x #V` matrix.
fn assemble_dense(
    vertices: usize,
    cells: &[[u32; 4]],
    element: impl Fn(usize) -> [[f64; 4]; 4],
) -> Vec<Vec<f64>> {
    let mut dense = vec![vec![0.0; vertices]; vertices];
    for (c, cell) in cells.iter().enumerate() {
        let e = element(c);
        for a in 0..4 {
            for b in 0..4 {
                dense[cell[a] as usize][cell[b] as usize] += e[a][b];
            }
        }
    }
    dense
}

fn assert_matches_dense(l: &CsrMatrix, dense: &[Vec<f64>]) {
    let largest = dense.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()));
    for (r, row) in dense.iter().enumerate() {
        for (c, &expected) in row.iter().enumerate() {
            let got = l.get(r, c);
            assert!(
                (got - expected).abs() <= 1e-11 * largest,
                "L[{r}][{c}] = {got}, FEM {expected}"
            );
        }
    }
}

#[test]
fn tet_stiffness_equals_p1_finite_elements_in_r3_and_r5() {
    let (points, cells) = tet_grid(4, 0.2, 9);
    let r3 = TetComplex::new(3, points.concat(), cells.clone(), &limits()).unwrap();
    let (l, masses) = stiffness_and_masses(&r3, &r3.topology(), &RingParams::default());
    let dense = assemble_dense(points.len(), &cells, |c| {
        fem_stiffness_r3(cells[c].map(|v| points[v as usize]))
    });
    assert_matches_dense(&l, &dense);
    assert!((masses.iter().sum::<f64>() - r3.total_measure(&RingParams::default())).abs() < 1e-12);
    // A curved 3-manifold in R^5: the graph of a nonlinear map.
    let lifted: Vec<Vec<f64>> = points
        .iter()
        .map(|&[x, y, z]| {
            vec![
                x,
                y,
                z,
                (0.7 * x).sin() + 0.2 * y * z,
                0.3 * x * y - (0.5 * z).cos(),
            ]
        })
        .collect();
    let r5 = TetComplex::new(5, lifted.concat(), cells.clone(), &limits()).unwrap();
    let (l5, _) = stiffness_and_masses(&r5, &r5.topology(), &RingParams::default());
    let dense5 = assemble_dense(points.len(), &cells, |c| {
        let p: Vec<Vec<f64>> = cells[c]
            .iter()
            .map(|&v| lifted[v as usize].clone())
            .collect();
        fem_stiffness_rn(&p)
    });
    assert_matches_dense(&l5, &dense5);
}

#[test]
fn tet_weights_are_the_dihedral_cotangent_formula() {
    let (points, cells) = tet_grid(3, 0.25, 4);
    for cell in &cells {
        let p = cell.map(|v| points[v as usize]);
        let flat: [&[f64]; 4] = std::array::from_fn(|a| &p[a][..]);
        let terms = cell::tet_terms(flat, 1e-12);
        for i in 0..4 {
            for j in i + 1..4 {
                let (k, l) = {
                    let mut rest = (0..4).filter(|&v| v != i && v != j);
                    (rest.next().unwrap(), rest.next().unwrap())
                };
                let e = sub3(&p[l], &p[k]);
                let e2 = dot3(&e, &e);
                let project = |x: [f64; 3]| {
                    let t = dot3(&x, &e) / e2;
                    [x[0] - t * e[0], x[1] - t * e[1], x[2] - t * e[2]]
                };
                let u = project(sub3(&p[i], &p[k]));
                let v = project(sub3(&p[j], &p[k]));
                let theta = cross(&u, &v)
                    .iter()
                    .map(|c| c * c)
                    .sum::<f64>()
                    .sqrt()
                    .atan2(dot3(&u, &v));
                assert!(theta > 0.0 && theta < PI);
                let expected = e2.sqrt() / 6.0 / theta.tan();
                assert!(
                    (terms.weights[i][j] - expected).abs() < 1e-12,
                    "w_{i}{j} = {} vs {expected}",
                    terms.weights[i][j]
                );
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// On random tetrahedral grids in random R^n: L = L^T bit for bit, L 1 = 0, L PSD, equal
    /// to the P1 stiffness, masses summing to the volume.
    #[test]
    fn tet_operator_invariants(seed in any::<u64>(), extra in 0usize..4, jitter in 0.0f64..0.25) {
        let (points, cells) = tet_grid(3, jitter, seed);
        let mut rng = SplitMix64::new(seed ^ 0x5eed);
        let n = 3 + extra;
        let frame = orthonormal_frame(n, 3, &mut rng);
        let lifted: Vec<Vec<f64>> = points.iter().map(|p| {
            (0..n).map(|r| (0..3).map(|c| frame[r][c] * p[c]).sum::<f64>() + if r >= 3 { 0.3 * (p[0] * p[1]).sin() } else { 0.0 }).collect()
        }).collect();
        let complex = TetComplex::new(n, lifted.concat(), cells.clone(), &limits()).unwrap();
        let (l, masses) = stiffness_and_masses(&complex, &complex.topology(), &RingParams::default());
        for r in 0..l.dimension() {
            let (cols, vals) = l.row(r);
            let magnitude: f64 = vals.iter().map(|v| v.abs()).sum();
            prop_assert!(vals.iter().sum::<f64>().abs() <= 1e-13 * magnitude);
            for (&c, &v) in cols.iter().zip(vals) {
                prop_assert_eq!(v.to_bits(), l.get(c as usize, r).to_bits());
            }
        }
        let x = random_values(l.dimension(), &mut rng);
        let lx = apply(&l, &x);
        let energy: f64 = x.iter().zip(&lx).map(|(a, b)| a * b).sum();
        prop_assert!(energy >= -1e-12);
        let dense = assemble_dense(points.len(), &cells, |c| {
            let p: Vec<Vec<f64>> = cells[c].iter().map(|&v| lifted[v as usize].clone()).collect();
            fem_stiffness_rn(&p)
        });
        assert_matches_dense(&l, &dense);
        let total = complex.total_measure(&RingParams::default());
        prop_assert!((masses.iter().sum::<f64>() - total).abs() <= 1e-12 * total);
    }
}

#[test]
fn linear_fields_have_zero_laplacian_on_tetrahedra() {
    let (points, cells) = tet_grid(5, 0.2, 21);
    // A flat 3-manifold in R^5: the graph of a linear map.
    let graph: Vec<f64> = points
        .iter()
        .flat_map(|&[x, y, z]| [x, y, z, x - 2.0 * y + 0.5 * z, 3.0 * z + 1.0])
        .collect();
    let complex = TetComplex::new(5, graph, cells, &limits()).unwrap();
    let topology = complex.topology();
    let f: Vec<f64> = points
        .iter()
        .map(|&[x, y, z]| 0.4 * x + 1.1 * y - 0.8 * z + 2.0)
        .collect();
    let lf = default_laplacian_of(&complex, &topology, &f);
    let c = volume_curvatures(&complex, &topology, &RingParams::default());
    let mut interior = 0;
    for v in 0..complex.vertex_count() {
        if topology.vertex_kind(v) == VertexKind::Interior {
            interior += 1;
            assert!(lf[v].abs() < 1e-12, "(L f)_{v} = {}", lf[v]);
            assert!(
                c.mean_curvature_norms[v] < 1e-11,
                "|K| = {}",
                c.mean_curvature_norms[v]
            );
        } else {
            assert!(
                c.status[v].contains(VertexStatus::BOUNDARY) && c.mean_curvature_norms[v].is_nan()
            );
        }
    }
    assert_eq!(interior, 27);
}

#[test]
fn a_curved_3_manifold_has_nonzero_beltrami_operator() {
    // The graph of f = (x^2 + y^2 + z^2) / 2: at the origin (zero slope) the 3-manifold's mean
    // curvature normal is -(trace of the Hessian) e_f = -3 e_f.
    let size = 9;
    let h = 0.05;
    let (points, cells) = tet_grid(size, 0.0, 0);
    let graph: Vec<f64> = points
        .iter()
        .flat_map(|p| {
            let q = p.map(|c| (c - 4.0) * h);
            [
                q[0],
                q[1],
                q[2],
                0.5 * (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]),
            ]
        })
        .collect();
    let complex = TetComplex::new(4, graph, cells, &limits()).unwrap();
    let c = volume_curvatures(&complex, &complex.topology(), &RingParams::default());
    let centre = (4 * size + 4) * size + 4;
    let k = &c.mean_curvature_normals[4 * centre..4 * centre + 4];
    assert!(k[..3].iter().all(|v| v.abs() < 1e-9), "{k:?}");
    // O(h^2) discretisation error.
    assert!((k[3] + 3.0).abs() < 1e-2, "{k:?}");
}

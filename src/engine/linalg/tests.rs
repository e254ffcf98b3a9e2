//! The solvers against dense arithmetic on small systems, and their failure reports.

use super::*;
use crate::engine::mesh::Topology;
use crate::engine::operators::laplacian::cotan_laplacian;
use crate::engine::operators::ring::RingParams;
use crate::engine::shapes::{SplitMix64, octahedron_sphere};

/// A random sparse-pattern matrix with a dominant diagonal: tridiagonal plus a few far entries,
/// stored as CSR with sorted columns.
fn banded(n: usize, symmetric: bool, rng: &mut SplitMix64) -> CsrMatrix {
    let mut dense = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in [i.wrapping_sub(1), i + 1, (i * 7 + 3) % n] {
            if j < n && j != i {
                let v = rng.unit() - 0.5;
                dense[i][j] += v;
                if symmetric {
                    dense[j][i] += v;
                } else {
                    dense[j][i] += rng.unit() - 0.5;
                }
            }
        }
    }
    for (i, row) in dense.iter_mut().enumerate() {
        row[i] = 1.0 + row.iter().map(|v: &f64| v.abs()).sum::<f64>();
    }
    let mut m = CsrMatrix {
        row_offsets: vec![0],
        columns: vec![],
        values: vec![],
    };
    for row in &dense {
        for (j, &v) in row.iter().enumerate() {
            if v != 0.0 {
                m.columns.push(j as u32);
                m.values.push(v);
            }
        }
        m.row_offsets.push(m.columns.len());
    }
    m
}

fn residual<const N: usize>(a: &CsrMatrix, x: &[[f64; N]], b: &[[f64; N]]) -> f64 {
    a.multiply(x)
        .iter()
        .zip(b)
        .flat_map(|(ax, b)| (0..N).map(move |k| (ax[k] - b[k]).abs()))
        .fold(0.0, f64::max)
}

fn random_rhs<const N: usize>(n: usize, rng: &mut SplitMix64) -> Vec<[f64; N]> {
    (0..n)
        .map(|_| std::array::from_fn(|_| rng.symmetric(1.0)))
        .collect()
}

#[test]
fn cholesky_solves_symmetric_positive_definite_systems() {
    let mut rng = SplitMix64::new(3);
    let a = banded(200, true, &mut rng);
    let solver = SymmetricSolver::new(&a).unwrap();
    let b = random_rhs::<3>(200, &mut rng);
    let mut x = b.clone();
    solver.factor(&a.values).unwrap().solve(&mut x).unwrap();
    assert!(residual(&a, &x, &b) < 1e-12, "{}", residual(&a, &x, &b));
}

#[test]
fn lu_solves_non_symmetric_systems_not_their_transposes() {
    let mut rng = SplitMix64::new(5);
    let a = banded(150, false, &mut rng);
    let solver = GeneralSolver::new(&a).unwrap();
    let b = random_rhs::<2>(150, &mut rng);
    let mut x = b.clone();
    solver.factor(&a.values).unwrap().solve(&mut x).unwrap();
    assert!(residual(&a, &x, &b) < 1e-12, "{}", residual(&a, &x, &b));
}

#[test]
fn one_analysis_serves_many_value_sets() {
    let mut rng = SplitMix64::new(8);
    let mut a = banded(120, true, &mut rng);
    let solver = SymmetricSolver::new(&a).unwrap();
    for step in 0..3 {
        for v in &mut a.values {
            *v *= 1.0 + 0.1 * step as f64;
        }
        let b = random_rhs::<4>(120, &mut rng);
        let mut flat: Vec<f64> = b.as_flattened().to_vec();
        solver
            .factor(&a.values)
            .unwrap()
            .solve_rows(&mut flat, 4)
            .unwrap();
        let x: Vec<[f64; 4]> = flat
            .chunks_exact(4)
            .map(|c| c.try_into().unwrap())
            .collect();
        assert!(residual(&a, &x, &b) < 1e-12);
    }
}

#[test]
fn implicit_fairing_system_of_a_sphere_is_positive_definite() {
    let mesh = octahedron_sphere(3);
    let topology = Topology::new(&mesh);
    let params = RingParams::default();
    let mut a = cotan_laplacian(&mesh, &topology, &params);
    let areas = crate::engine::operators::laplacian::vertex_areas(&mesh, &topology, &params);
    for (i, &area) in areas.iter().enumerate() {
        let d = a.row_offsets[i] + a.row(i).0.binary_search(&(i as u32)).unwrap();
        for v in &mut a.values[a.row_offsets[i]..a.row_offsets[i + 1]] {
            *v *= 0.01;
        }
        a.values[d] += area;
    }
    let b = mesh.positions().to_vec();
    let mut x = b.clone();
    SymmetricSolver::new(&a)
        .unwrap()
        .factor(&a.values)
        .unwrap()
        .solve(&mut x)
        .unwrap();
    assert!(residual(&a, &x, &b) < 1e-12);
}

#[test]
fn indefinite_matrix_is_reported_not_solved() {
    let mut rng = SplitMix64::new(1);
    let mut a = banded(50, true, &mut rng);
    for v in &mut a.values {
        *v = -*v;
    }
    let err = SymmetricSolver::new(&a)
        .unwrap()
        .factor(&a.values)
        .unwrap_err();
    assert!(
        matches!(err, SolveError::NotPositiveDefinite { dimension: 50, .. }),
        "{err:?}"
    );
}

#[test]
fn singular_matrix_is_reported_not_solved() {
    // Row 1 is all zero: no pivot exists for column 1 of A^T.
    let a = CsrMatrix {
        row_offsets: vec![0, 2, 4, 5],
        columns: vec![0, 1, 0, 1, 2],
        values: vec![1.0, 1.0, 0.0, 0.0, 1.0],
    };
    let solver = GeneralSolver::new(&a).unwrap();
    let result = solver.factor(&a.values).and_then(|f| {
        let mut x = vec![[1.0]; 3];
        f.solve(&mut x)
    });
    assert!(
        matches!(
            result,
            Err(SolveError::Singular { .. } | SolveError::NonFinite { .. })
        ),
        "{result:?}"
    );
}

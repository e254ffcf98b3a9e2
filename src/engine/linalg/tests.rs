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

/// The largest `|v|` of `values`.
fn max_abs(values: &[f64]) -> f64 {
    values.iter().map(|v| v.abs()).fold(0.0, f64::max)
}

/// The largest `|x_i - y_i|`.
fn max_abs_difference(x: &[f64], y: &[f64]) -> f64 {
    x.iter()
        .zip(y)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

/// [`super::cg::conjugate_gradient`] and [`super::bicgstab::bicgstab`].
type IterativeSolve = fn(
    &CsrMatrix,
    &[f64],
    &mut [f64],
    usize,
    &super::cg::CgParams,
) -> Result<super::cg::CgReport, SolveError>;

/// What every iterative solver reports on `a` with `b` (`width` columns): a zero right-hand
/// side converges at once to zero, and a cap of `max_iterations`, too few for a tolerance of
/// 1e-14, is a typed error after exactly that many.
fn assert_zero_and_capped_solves(
    solve: IterativeSolve,
    a: &CsrMatrix,
    b: &[f64],
    width: usize,
    max_iterations: usize,
) {
    use super::cg::CgParams;
    let mut zero = vec![0.0; b.len()];
    let report = solve(
        a,
        &vec![0.0; b.len()],
        &mut zero,
        width,
        &CgParams::default(),
    );
    assert_eq!(report.map(|r| r.iterations), Ok(0));
    assert!(zero.iter().all(|&v| v == 0.0));
    let tight = CgParams {
        tolerance: 1e-14,
        max_iterations,
    };
    let mut y = vec![0.0; b.len()];
    let capped = solve(a, b, &mut y, width, &tight);
    assert!(
        matches!(capped, Err(SolveError::NotConverged { iterations, .. }) if iterations == max_iterations),
        "{capped:?}"
    );
}

fn random_rhs<const N: usize>(n: usize, rng: &mut SplitMix64) -> Vec<[f64; N]> {
    (0..n)
        .map(|_| std::array::from_fn(|_| rng.symmetric(1.0)))
        .collect()
}

/// Solves `a x = b` in place with `solve` for a random `b` of `N` columns drawn from `rng`,
/// and checks the residual; `label` names the case in a failure.
fn assert_solves<const N: usize>(
    label: &str,
    a: &CsrMatrix,
    rng: &mut SplitMix64,
    solve: impl FnOnce(&mut [[f64; N]]) -> Result<(), SolveError>,
) {
    let b = random_rhs::<N>(a.dimension(), rng);
    let mut x = b.clone();
    solve(&mut x).unwrap();
    let residual = residual(a, &x, &b);
    assert!(residual < 1e-12, "{label}: residual {residual}");
}

#[test]
fn cholesky_and_lu_solve_their_systems() {
    // Cholesky: a symmetric positive definite system.
    let mut rng = SplitMix64::new(3);
    let a = banded(200, true, &mut rng);
    let cholesky = SymmetricSolver::new(&a).unwrap().factor(&a.values).unwrap();
    assert_solves::<3>("cholesky", &a, &mut rng, |x| cholesky.solve(x));
    // LU: a non-symmetric system, solved with A and not with its transpose.
    let mut rng = SplitMix64::new(5);
    let a = banded(150, false, &mut rng);
    let lu = GeneralSolver::new(&a).unwrap().factor(&a.values).unwrap();
    assert_solves::<2>("lu", &a, &mut rng, |x| lu.solve(x));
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

/// `M + dt L` of a 3-level octahedron sphere (the implicit-fairing system) and the sphere.
fn fairing_system(dt: f64) -> (CsrMatrix, crate::engine::mesh::TriMesh) {
    let mesh = octahedron_sphere(3);
    let topology = Topology::new(&mesh);
    let params = RingParams::default();
    let mut a = cotan_laplacian(&mesh, &topology, &params);
    let areas = crate::engine::operators::laplacian::vertex_areas(&mesh, &topology, &params);
    for (i, &area) in areas.iter().enumerate() {
        let d = a.row_offsets[i] + a.row(i).0.binary_search(&(i as u32)).unwrap();
        for v in &mut a.values[a.row_offsets[i]..a.row_offsets[i + 1]] {
            *v *= dt;
        }
        a.values[d] += area;
    }
    (a, mesh)
}

#[test]
fn implicit_fairing_system_of_a_sphere_is_positive_definite() {
    let (a, mesh) = fairing_system(0.01);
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

#[test]
fn conjugate_gradients_agree_with_cholesky_and_report_failures() {
    use super::cg::{CgParams, conjugate_gradient};
    let (a, _) = fairing_system(0.05);
    let mut rng = SplitMix64::new(3);
    let b: Vec<[f64; 2]> = random_rhs(a.dimension(), &mut rng);
    let b = b.as_flattened();
    let mut direct = b.to_vec();
    let solver = SymmetricSolver::new(&a).unwrap();
    solver
        .factor(&a.values)
        .unwrap()
        .solve_rows(&mut direct, 2)
        .unwrap();
    let mut x = vec![0.0; b.len()];
    let report = conjugate_gradient(&a, b, &mut x, 2, &CgParams::default()).unwrap();
    assert!(report.iterations > 0 && report.relative_residual <= 1e-8);
    let error = max_abs_difference(&x, &direct);
    let size = max_abs(&direct);
    assert!(error < 1e-6 * size, "{error} vs {size}");
    // Wider right-hand sides take the general loop: the same solution column by column.
    let wide: Vec<f64> = b
        .chunks(2)
        .flat_map(|r| [r[0], r[1], r[0], r[1], r[0]])
        .collect();
    let mut y = vec![0.0; wide.len()];
    conjugate_gradient(&a, &wide, &mut y, 5, &CgParams::default()).unwrap();
    for (row, five) in y.chunks(5).enumerate() {
        assert!(
            (five[0] - x[2 * row]).abs() < 1e-6 * size
                && (five[3] - x[2 * row + 1]).abs() < 1e-6 * size
        );
    }
    // A zero right-hand side converges at once to zero; too few iterations: a typed error.
    assert_zero_and_capped_solves(conjugate_gradient, &a, b, 2, 2);
    // An indefinite matrix is reported.
    let mut negative = a.clone();
    negative.values.iter_mut().for_each(|v| *v = -*v);
    let mut w = vec![0.0; b.len()];
    assert!(matches!(
        conjugate_gradient(&negative, b, &mut w, 2, &CgParams::default()),
        Err(SolveError::NotPositiveDefinite { .. })
    ));
}

/// Solves `a x = b` for a random `b` of three columns drawn from `rng` by BiCGSTAB (from
/// zero) and by sparse LU, and checks that they agree to 1e-6 of the solution's size; returns
/// BiCGSTAB's report and `b` (row-major).
fn bicgstab_against_lu(a: &CsrMatrix, rng: &mut SplitMix64) -> (super::cg::CgReport, Vec<f64>) {
    use super::bicgstab::bicgstab;
    let b: Vec<[f64; 3]> = random_rhs(a.dimension(), rng);
    let mut direct = b.clone();
    GeneralSolver::new(a)
        .unwrap()
        .factor(&a.values)
        .unwrap()
        .solve(&mut direct)
        .unwrap();
    let b = b.as_flattened();
    let mut x = vec![0.0; b.len()];
    let report = bicgstab(a, b, &mut x, 3, &super::cg::CgParams::default()).unwrap();
    let direct = direct.as_flattened();
    let size = max_abs(direct);
    let error = max_abs_difference(&x, direct);
    assert!(error < 1e-6 * size, "{error} vs {size}");
    (report, b.to_vec())
}

#[test]
fn bicgstab_agrees_with_lu_and_reports_failures() {
    use super::bicgstab::bicgstab;
    use super::cg::CgParams;
    let mut rng = SplitMix64::new(11);
    // A non-symmetric, diagonally dominant system (the kind the anisotropic flow solves) and
    // three right-hand side columns, against sparse LU.
    let a = banded(300, false, &mut rng);
    let (report, b) = bicgstab_against_lu(&a, &mut rng);
    let b = b.as_slice();
    assert!(
        report.iterations > 0 && report.relative_residual <= 1e-8,
        "{report:?}"
    );
    // The anisotropic step's own matrix: M + dt W L on a sphere, weights in [-0.1, 1].
    let mesh = octahedron_sphere(3);
    let topology = Topology::new(&mesh);
    let ring = RingParams::default();
    let mut weighted = cotan_laplacian(&mesh, &topology, &ring);
    let areas = crate::engine::operators::laplacian::vertex_areas(&mesh, &topology, &ring);
    let dt = 0.05;
    for i in 0..weighted.dimension() {
        let w = if i % 5 == 0 {
            -0.1
        } else {
            (i % 7) as f64 / 6.0
        };
        for k in weighted.row_offsets[i]..weighted.row_offsets[i + 1] {
            weighted.values[k] *= dt * w;
            if weighted.columns[k] as usize == i {
                weighted.values[k] += areas[i];
            }
        }
    }
    bicgstab_against_lu(&weighted, &mut rng);
    // A zero right-hand side converges at once to zero; too few iterations: a typed error.
    assert_zero_and_capped_solves(bicgstab, &a, b, 3, 1);
    // A zero on the diagonal cannot be preconditioned: reported, not divided by.
    let mut hollow = a.clone();
    let at = hollow.row_offsets[4]
        + hollow.columns[hollow.row_offsets[4]..hollow.row_offsets[5]]
            .iter()
            .position(|&c| c == 4)
            .unwrap();
    hollow.values[at] = 0.0;
    let mut w = vec![0.0; b.len()];
    assert!(matches!(
        bicgstab(&hollow, b, &mut w, 3, &CgParams::default()),
        Err(SolveError::Singular { step: 4, .. })
    ));
}

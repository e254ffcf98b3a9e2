//! Cells of the accuracy harness (`benches/accuracy/`, the table of docs/accuracy.md) asserted
//! in `cargo test`, on meshes of the harness's kinds generated in code: the unit sphere from
//! the octahedron (regular; jittered, each vertex moved within a tangent disc of 0.2 h and put
//! back on the sphere; then noise along the exact normal, Gaussian with a standard deviation
//! of 1 % or 5 % of the mean edge length h) and the torus R = 1, r = 0.4 (its angles jittered
//! by up to 0.4 grid steps, on the torus; then noise of 5 % h), every random draw seeded. The
//! error measure is the harness's: the median over the vertices of `|H - H*| / kappa_rms`
//! (`kappa_rms = sqrt((k1*^2 + k2*^2) / 2)`) and of `|K - K*| / |K*|` (the torus:
//! `/ max |K*|`). `cargo test --release --lib harness_cells -- --nocapture` prints every cell.

use crate::engine::estimators::{Estimator, EstimatorParams};
use crate::engine::shapes::{SplitMix64, octahedron_sphere, torus};
use crate::engine::tests::accuracy::{MAJOR, MINOR, torus_angles};
use crate::engine::vector::{cross, norm, normalized};
use crate::engine::{AnalysisParams, TriMesh, analyze_curvature};

/// A mesh of the table and its exact `(H, K, kappa_rms, K scale)` at a vertex.
struct Surface {
    name: &'static str,
    mesh: TriMesh,
    truth: fn(&[f64; 3]) -> [f64; 4],
}

/// The sphere's truth at any point of the noisy meshes: measured against the unit sphere.
fn unit_sphere_truth(_: &[f64; 3]) -> [f64; 4] {
    [1.0, 1.0, 1.0, 1.0]
}

/// The torus's, from the angles of the point (its nearest on the torus for a noisy one).
fn torus_truth(p: &[f64; 3]) -> [f64; 4] {
    let (_, t) = torus_angles(p);
    let ring = MAJOR + MINOR * t.cos();
    let (k1, k2) = (1.0 / MINOR, t.cos() / ring);
    let k_max = 1.0 / (MINOR * (MAJOR - MINOR));
    [
        0.5 * (k1 + k2),
        k1 * k2,
        (0.5 * (k1 * k1 + k2 * k2)).sqrt(),
        k_max,
    ]
}

/// `mesh` with every vertex `p` at `moved(p)`, the vertices taken in order.
fn with_vertices_moved(mesh: &TriMesh, moved: impl FnMut(&[f64; 3]) -> [f64; 3]) -> TriMesh {
    let positions = mesh.positions().iter().map(moved).collect();
    TriMesh::new(positions, mesh.faces().to_vec()).expect("the same faces")
}

/// A standard normal draw (Box-Muller on two uniform draws).
fn gaussian(rng: &mut SplitMix64) -> f64 {
    let (u, v) = (1.0 - rng.unit(), rng.unit());
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// `mesh` with each vertex moved along `normal(p)` by a Gaussian of standard deviation
/// `level * h`.
fn with_gaussian_noise(
    mesh: &TriMesh,
    normal: impl Fn(&[f64; 3]) -> [f64; 3],
    level: f64,
    seed: u64,
) -> TriMesh {
    let sigma = level * mesh.mean_edge_length();
    let mut rng = SplitMix64::new(seed);
    with_vertices_moved(mesh, |p| {
        let (n, s) = (normal(p), sigma * gaussian(&mut rng));
        std::array::from_fn(|k| p[k] + s * n[k])
    })
}

/// The unit sphere's vertices each moved within a tangent disc of radius `amount * h`
/// (uniform in the disc, as the harness's `tangential_jitter`), then back onto the sphere.
fn tangentially_jittered_sphere(levels: u32, amount: f64, seed: u64) -> TriMesh {
    let sphere = octahedron_sphere(levels);
    let reach = amount * sphere.mean_edge_length();
    let mut rng = SplitMix64::new(seed);
    with_vertices_moved(&sphere, |p| {
        let helper = if p[0].abs() < 0.9 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let t1 = normalized(&cross(p, &helper)).expect("not along the helper");
        let t2 = cross(p, &t1);
        let (angle, radius) = (
            std::f64::consts::TAU * rng.unit(),
            reach * rng.unit().sqrt(),
        );
        let q: [f64; 3] =
            std::array::from_fn(|k| p[k] + radius * (angle.cos() * t1[k] + angle.sin() * t2[k]));
        let l = norm(&q);
        q.map(|c| c / l)
    })
}

/// The torus's outward normal at (near) `p`.
fn torus_normal(p: &[f64; 3]) -> [f64; 3] {
    let (u, t) = torus_angles(p);
    [t.cos() * u.cos(), t.cos() * u.sin(), t.sin()]
}

fn surfaces() -> Vec<Surface> {
    let jittered_sphere = tangentially_jittered_sphere(4, 0.2, 5);
    let jittered_torus = torus(MAJOR, MINOR, 60, 24, 0.4, 9);
    let sphere_noise = |level, seed| {
        with_gaussian_noise(&jittered_sphere, |p| normalized(p).unwrap(), level, seed)
    };
    vec![
        Surface {
            name: "sphere, regular",
            mesh: octahedron_sphere(4),
            truth: unit_sphere_truth,
        },
        Surface {
            name: "sphere, jittered 0.2 h",
            mesh: jittered_sphere.clone(),
            truth: unit_sphere_truth,
        },
        Surface {
            name: "sphere, jittered, noise 1 % h",
            mesh: sphere_noise(0.01, 13),
            truth: unit_sphere_truth,
        },
        Surface {
            name: "sphere, jittered, noise 5 % h",
            mesh: sphere_noise(0.05, 17),
            truth: unit_sphere_truth,
        },
        Surface {
            name: "torus, jittered 0.4",
            mesh: jittered_torus.clone(),
            truth: torus_truth,
        },
        Surface {
            name: "torus, jittered, noise 5 % h",
            mesh: with_gaussian_noise(&jittered_torus, torus_normal, 0.05, 19),
            truth: torus_truth,
        },
    ]
}

/// The median of `values` (the mean of the two middle ones for an even count, as numpy's).
fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// The harness's median errors `(H, K)` of `estimator` at its default radius on `surface`, in
/// percent.
fn median_errors(surface: &Surface, estimator: Estimator) -> (f64, f64) {
    let params = AnalysisParams {
        estimator: EstimatorParams {
            estimator,
            ..Default::default()
        },
        ..Default::default()
    };
    let a = analyze_curvature(surface.mesh.clone(), &params).expect("valid mesh");
    let r = &a.vertices;
    let (mut h_errors, mut k_errors) = (Vec::new(), Vec::new());
    for (v, p) in surface.mesh.positions().iter().enumerate() {
        let [h, k, rms, k_scale] = (surface.truth)(p);
        let (h_est, k_est) = (r.mean_curvatures[v], r.gaussian_curvatures[v]);
        assert!(
            h_est.is_finite() && k_est.is_finite(),
            "{} {}: vertex {v} undefined, {:?}",
            surface.name,
            estimator.name(),
            r.status[v]
        );
        h_errors.push(100.0 * (h_est - h).abs() / rms);
        k_errors.push(100.0 * (k_est - k).abs() / k_scale);
    }
    (median(h_errors), median(k_errors))
}

/// One asserted cell: the median H and K errors (percent) of an estimator on a surface stay
/// below these ceilings, about 1.5x the figures measured when they were set (printed by the
/// test).
struct Cell {
    surface: &'static str,
    estimator: Estimator,
    h_ceiling: f64,
    k_ceiling: f64,
}

/// On the irregular and noisy meshes `icc`'s medians (H and K) are at most this fraction of
/// the paper's operator's on the same mesh.
const FRACTION_OF_MEYER: f64 = 0.5;

/// Measured on 2026-12-23 (H / K medians, %): the regular sphere meyer 0.0002 / 0.27;
/// jittered meyer 0.58 / 0.51, rusinkiewicz 0.021 / 0.041; the jittered torus jet 4.4 / 3.9
/// (meyer 9.9 / 8.1); with noise 5 % jet 7.6 / 10.5 (meyer 69 / 78). `icc` on 2026-12-24, with
/// the normals of jets through the vertex and the ball's weights centred (before: the one-ring
/// jets' normals, CGAL's weights): the regular sphere 0.0017 / 0.0033 (0.0064 / 0.013),
/// jittered 0.0016 / 0.0031 (0.014 / 0.029), noise 1 % 2.0 / 4.0 (1.8 / 3.7), noise 5 %
/// 10.2 / 21 (9.6 / 19); the jittered torus 0.44 / 0.75 (0.88 / 1.4), with noise 5 % 5.8 / 8.3
/// (6.9 / 10.8). The clean cells' ceilings are 1.5x today's figures, below the old ones.
const CELLS: &[Cell] = &[
    Cell {
        surface: "sphere, regular",
        estimator: Estimator::Meyer,
        h_ceiling: 0.0005,
        k_ceiling: 0.41,
    },
    Cell {
        surface: "sphere, regular",
        estimator: Estimator::Icc,
        h_ceiling: 0.0026,
        k_ceiling: 0.005,
    },
    Cell {
        surface: "sphere, jittered 0.2 h",
        estimator: Estimator::Meyer,
        h_ceiling: 0.86,
        k_ceiling: 0.77,
    },
    Cell {
        surface: "sphere, jittered 0.2 h",
        estimator: Estimator::Rusinkiewicz,
        h_ceiling: 0.031,
        k_ceiling: 0.062,
    },
    Cell {
        surface: "sphere, jittered 0.2 h",
        estimator: Estimator::Icc,
        h_ceiling: 0.0024,
        k_ceiling: 0.0047,
    },
    Cell {
        surface: "sphere, jittered, noise 1 % h",
        estimator: Estimator::Icc,
        h_ceiling: 2.7,
        k_ceiling: 5.5,
    },
    Cell {
        surface: "sphere, jittered, noise 5 % h",
        estimator: Estimator::Icc,
        h_ceiling: 14.0,
        k_ceiling: 28.0,
    },
    Cell {
        surface: "torus, jittered 0.4",
        estimator: Estimator::Jet,
        h_ceiling: 6.6,
        k_ceiling: 5.9,
    },
    Cell {
        surface: "torus, jittered 0.4",
        estimator: Estimator::Icc,
        h_ceiling: 0.66,
        k_ceiling: 1.13,
    },
    Cell {
        surface: "torus, jittered, noise 5 % h",
        estimator: Estimator::Jet,
        h_ceiling: 11.0,
        k_ceiling: 16.0,
    },
    Cell {
        surface: "torus, jittered, noise 5 % h",
        estimator: Estimator::Icc,
        h_ceiling: 10.0,
        k_ceiling: 16.0,
    },
];

#[test]
fn harness_cells_on_generated_surfaces() {
    let estimators = [
        Estimator::Meyer,
        Estimator::Rusinkiewicz,
        Estimator::Jet,
        Estimator::Icc,
    ];
    println!("| surface | estimator | H median % | K median % |");
    let (mut failures, mut checked) = (Vec::new(), 0);
    for surface in surfaces() {
        let measured: Vec<(Estimator, (f64, f64))> = estimators
            .iter()
            .map(|&e| (e, median_errors(&surface, e)))
            .collect();
        let (meyer_h, meyer_k) = measured[0].1;
        for &(estimator, (h, k)) in &measured {
            println!(
                "| {} | {} | {h:.4} | {k:.4} |",
                surface.name,
                estimator.name()
            );
            let label = format!("{} {}", surface.name, estimator.name());
            for cell in CELLS
                .iter()
                .filter(|c| c.surface == surface.name && c.estimator == estimator)
            {
                if h > cell.h_ceiling || k > cell.k_ceiling {
                    failures.push(format!(
                        "{label}: H median {h} % (ceiling {}), K median {k} % (ceiling {})",
                        cell.h_ceiling, cell.k_ceiling
                    ));
                }
                checked += 1;
            }
            let irregular = surface.name != "sphere, regular";
            if irregular
                && estimator == Estimator::Icc
                && (h > FRACTION_OF_MEYER * meyer_h || k > FRACTION_OF_MEYER * meyer_k)
            {
                failures.push(format!(
                    "{label}: H {h} %, K {k} % against meyer's {meyer_h} %, {meyer_k} %"
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert_eq!(
        checked,
        CELLS.len(),
        "every cell names a surface of the table"
    );
}

//! The estimators on analytic surfaces (the accuracy tests' height fields and tori) and their
//! invariants. `cargo test --release --lib estimators -- --nocapture` prints the table of
//! docs/accuracy.md; each bound sits about 1.5x above the figure measured when it was set.
//! `harness_cells` asserts cells of the accuracy harness's table on meshes of its kinds.

mod harness_cells;

use crate::engine::estimators::{Estimator, EstimatorParams};
use crate::engine::shapes::{
    height_field, monge_curvatures, octahedron_sphere, torus, with_normal_noise,
};
use crate::engine::status::VertexStatus;
use crate::engine::tests::accuracy::{MAJOR, MINOR, height_fields, torus_angles};
use crate::engine::vector::{dot, norm};
use crate::engine::{AnalysisParams, CurvatureAnalysis, TriMesh, analyze_curvature};

const ESTIMATORS: [Estimator; 4] = [
    Estimator::Meyer,
    Estimator::Rusinkiewicz,
    Estimator::Jet,
    Estimator::Icc,
];

fn analyse(mesh: &TriMesh, estimator: Estimator, radius: Option<f64>) -> CurvatureAnalysis {
    let params = AnalysisParams {
        estimator: EstimatorParams {
            estimator,
            radius,
            jet_degree: None,
        },
        ..Default::default()
    };
    analyze_curvature(mesh.clone(), &params).expect("valid mesh")
}

/// Mean errors of one analysis: H and K relative to the given scales, and the mean angle (in
/// degrees) between `e1` and the expected direction where one is given.
#[derive(Debug, Clone, Copy)]
struct Errors {
    h: f64,
    k: f64,
    direction: Option<f64>,
}

/// A function of a surface point.
type PointFn<T> = Box<dyn Fn(&[f64; 3]) -> T>;

/// The surfaces of the table: name, mesh, exact `(H, K)`, H and K scales, expected `e1`.
struct Case {
    name: String,
    mesh: TriMesh,
    exact: PointFn<(f64, f64)>,
    h_scale: PointFn<f64>,
    k_scale: PointFn<f64>,
    /// The expected `e1` (up to sign) at a point, `None` where it is not determined.
    direction: Option<PointFn<Option<[f64; 3]>>>,
}

fn cases() -> Vec<Case> {
    let mut cases = Vec::new();
    for field in height_fields() {
        let (name, f, derivatives) = (field.name, field.f, field.derivatives);
        for jitter in [0.0, 0.2] {
            let exact = move |p: &[f64; 3]| {
                let [fx, fy, fxx, fxy, fyy] = derivatives(p[0], p[1]);
                monge_curvatures(fx, fy, fxx, fxy, fyy)
            };
            let rms = move |p: &[f64; 3]| {
                let (h, k) = exact(p);
                (2.0 * h * h - k).sqrt()
            };
            // The paraboloid's e1 (larger signed curvature, -1/(1+r^2)^(3/2)) is radial; the
            // cap is umbilic and the saddle's directions turn, so only the paraboloid's count.
            let direction: Option<PointFn<Option<[f64; 3]>>> = (name == "paraboloid").then(|| {
                Box::new(|p: &[f64; 3]| {
                    let r = p[0].hypot(p[1]);
                    (r > 0.3).then(|| {
                        let radial = [p[0] / r, p[1] / r, r];
                        let l = norm(&radial);
                        radial.map(|c| c / l)
                    })
                }) as PointFn<Option<[f64; 3]>>
            });
            cases.push(Case {
                name: format!(
                    "{name}, {}",
                    if jitter > 0.0 { "jittered" } else { "regular" }
                ),
                mesh: height_field(f, 41, 0.8, jitter, false, 7),
                exact: Box::new(exact),
                h_scale: Box::new(rms),
                k_scale: Box::new(move |p| exact(p).1.abs()),
                direction,
            });
        }
    }
    for (jitter, noise) in [(0.0, 0.0), (0.25, 0.0), (0.25, 0.05)] {
        let exact = |p: &[f64; 3]| {
            let (_, t) = torus_angles(p);
            let ring = MAJOR + MINOR * t.cos();
            (
                (MAJOR + 2.0 * MINOR * t.cos()) / (2.0 * MINOR * ring),
                t.cos() / (MINOR * ring),
            )
        };
        let k_max = 1.0 / (MINOR * (MAJOR - MINOR));
        let mut mesh = torus(MAJOR, MINOR, 120, 60, jitter, 3);
        if noise > 0.0 {
            // Noise along the normals, 5 % of the mean edge length: a scan's.
            mesh = with_normal_noise(&mesh, noise * mesh.mean_edge_length(), 11);
        }
        cases.push(Case {
            name: format!(
                "torus, {}",
                match (jitter > 0.0, noise > 0.0) {
                    (false, _) => "regular",
                    (true, false) => "jittered",
                    (true, true) => "jittered, noise 5 % h",
                }
            ),
            mesh,
            exact: Box::new(exact),
            h_scale: Box::new(move |p| exact(p).0.abs()),
            k_scale: Box::new(move |_| k_max),
            // e1 belongs to k1 = 1/r: the meridian.
            direction: Some(Box::new(|p: &[f64; 3]| {
                let (u, t) = torus_angles(p);
                Some([-t.sin() * u.cos(), -t.sin() * u.sin(), t.cos()])
            })),
        });
    }
    cases
}

/// The errors over the interior vertices (boundary ones excluded for every estimator, as in
/// the paper's table; they are checked for definedness separately).
fn errors(case: &Case, a: &CurvatureAnalysis) -> Errors {
    let r = &a.vertices;
    let (mut h_sum, mut k_sum, mut d_sum, mut count, mut d_count) = (0.0, 0.0, 0.0, 0, 0);
    for v in 0..r.len() {
        if r.status[v].intersects(VertexStatus::LAPLACIAN_UNDEFINED) {
            continue;
        }
        let p = &case.mesh.positions()[v];
        let (h, k) = (case.exact)(p);
        assert!(
            r.mean_curvatures[v].is_finite() && r.gaussian_curvatures[v].is_finite(),
            "{}: vertex {v} undefined with status {:?}",
            case.name,
            r.status[v]
        );
        h_sum += (r.mean_curvatures[v] - h).abs() / (case.h_scale)(p);
        k_sum += (r.gaussian_curvatures[v] - k).abs() / (case.k_scale)(p);
        count += 1;
        if let Some(expected) = case.direction.as_ref().and_then(|d| d(p)) {
            let e1 = r.principal_directions_1[v];
            d_sum += dot(&e1, &expected).abs().min(1.0).acos().to_degrees();
            d_count += 1;
        }
    }
    Errors {
        h: 100.0 * h_sum / count as f64,
        k: 100.0 * k_sum / count as f64,
        direction: (d_count > 0).then(|| d_sum / d_count as f64),
    }
}

/// Checks what every estimator promises on any mesh: `k1 >= k2`, unit and orthogonal
/// directions, no NaN without a flag, the paper's area, normal and mean curvature normal
/// untouched.
fn check_invariants(
    name: &str,
    estimator: Estimator,
    a: &CurvatureAnalysis,
    paper: &CurvatureAnalysis,
) {
    let r = &a.vertices;
    for v in 0..r.len() {
        let status = r.status[v];
        assert_eq!(r.areas[v].to_bits(), paper.vertices.areas[v].to_bits());
        assert_eq!(r.normals[v], paper.vertices.normals[v]);
        assert_eq!(
            r.mean_curvature_normals[v].map(f64::to_bits),
            paper.vertices.mean_curvature_normals[v].map(f64::to_bits)
        );
        let values = [
            r.mean_curvatures[v],
            r.gaussian_curvatures[v],
            r.k1[v],
            r.k2[v],
        ];
        if estimator != Estimator::Meyer && !status.intersects(VertexStatus::NON_MANIFOLD) {
            // Boundary vertices too: the estimators are defined there.
            assert!(
                values.iter().all(|x| x.is_finite()),
                "{name} {}: vertex {v} {values:?} {status:?}",
                estimator.name()
            );
        }
        if values.iter().all(|x| x.is_finite()) {
            assert!(r.k1[v] >= r.k2[v], "{name}: vertex {v}");
            let (e1, e2) = (r.principal_directions_1[v], r.principal_directions_2[v]);
            if e1[0].is_finite() {
                assert!((norm(&e1) - 1.0).abs() < 1e-9 && (norm(&e2) - 1.0).abs() < 1e-9);
                assert!(dot(&e1, &e2).abs() < 1e-9 && dot(&e1, &r.normals[v]).abs() < 1e-9);
            }
        } else {
            assert!(!status.is_ok(), "{name}: unexplained NaN at {v}");
        }
        assert_eq!(
            status.contains(VertexStatus::BOUNDARY),
            paper.vertices.status[v].contains(VertexStatus::BOUNDARY)
        );
    }
}

/// Ceilings on the mean % errors of H and K and on the mean direction error (degrees) of
/// each estimator at its default radius, over every case but the noisy one (whose errors,
/// measured in docs/accuracy.md, are the noise's): about 1.5x the worst figure measured.
fn ceilings(estimator: Estimator) -> (f64, f64, f64) {
    match estimator {
        Estimator::Meyer => unreachable!("the paper's bounds are in engine/tests/accuracy.rs"),
        Estimator::Rusinkiewicz => (1.2, 1.3, 1.6),
        Estimator::Jet => (3.1, 1.7, 1.5),
        // Since 2026-12-24 (normals through the vertex, centred weights): worst 0.27 % (H,
        // the jittered torus), 0.21 % (K), 0.94 degrees; before, 1.2 / 1.4 / 1.4.
        Estimator::Icc => (0.4, 0.31, 1.4),
    }
}

/// The goal direction: on the irregular rows, `jet` and `icc` at their default radius
/// are clearly better than the paper's operator, at most this fraction of its H and K errors.
const JITTERED_FRACTION_OF_MEYER: f64 = 0.75;

#[test]
fn estimators_on_analytic_surfaces() {
    let cases = cases();
    let radii: [Option<f64>; 5] = [None, Some(0.0), Some(1.0), Some(2.0), Some(3.0)];
    println!("| surface | estimator | radius (h) | H % | K % | e1 degrees |");
    for case in &cases {
        let paper = analyse(&case.mesh, Estimator::Meyer, None);
        let meyer = errors(case, &paper);
        let fmt = |e: &Errors| {
            format!(
                "{:.3} | {:.3} | {}",
                e.h,
                e.k,
                e.direction.map_or("-".into(), |d| format!("{d:.2}"))
            )
        };
        println!("| {} | meyer | 0 | {} |", case.name, fmt(&meyer));
        for estimator in &ESTIMATORS[1..] {
            for radius in radii {
                let a = analyse(&case.mesh, *estimator, radius);
                check_invariants(&case.name, *estimator, &a, &paper);
                let e = errors(case, &a);
                let shown = radius.unwrap_or(estimator.default_radius());
                println!(
                    "| {} | {} | {}{shown} | {} |",
                    case.name,
                    estimator.name(),
                    if radius.is_none() { "default " } else { "" },
                    fmt(&e)
                );
                if radius.is_none() && !case.name.contains("noise") {
                    let (h_bound, k_bound, d_bound) = ceilings(*estimator);
                    let label = format!("{} {}", case.name, estimator.name());
                    assert!(e.h <= h_bound, "{label}: H {} % > {h_bound}", e.h);
                    assert!(e.k <= k_bound, "{label}: K {} % > {k_bound}", e.k);
                    if let Some(d) = e.direction {
                        assert!(d <= d_bound, "{label}: e1 {d} degrees > {d_bound}");
                    }
                    let goal = matches!(estimator, Estimator::Jet | Estimator::Icc);
                    if goal && case.name.contains("jittered") {
                        let f = JITTERED_FRACTION_OF_MEYER;
                        assert!(
                            e.h <= f * meyer.h,
                            "{label}: H {} vs meyer {}",
                            e.h,
                            meyer.h
                        );
                        assert!(
                            e.k <= f * meyer.k,
                            "{label}: K {} vs meyer {}",
                            e.k,
                            meyer.k
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn spheres_have_positive_mean_curvature_and_keep_vertex_order() {
    let mesh = octahedron_sphere(4);
    // The same sphere with its vertices in reverse order.
    let n = mesh.vertex_count() as u32;
    let positions: Vec<[f64; 3]> = mesh.positions().iter().rev().copied().collect();
    let faces: Vec<[u32; 3]> = mesh.faces().iter().map(|f| f.map(|i| n - 1 - i)).collect();
    let reversed = TriMesh::new(positions, faces).unwrap();
    for estimator in &ESTIMATORS[1..] {
        let a = analyse(&mesh, *estimator, None);
        let b = analyse(&reversed, *estimator, None);
        let summary = a.estimator.as_ref().expect("an estimator summary");
        assert_eq!(summary.estimator, *estimator);
        let (min, median, max) = summary.neighbourhood_sizes().unwrap();
        assert!(min <= median && median <= max && min > 0);
        for v in 0..mesh.vertex_count() {
            let (h, g) = (
                a.vertices.mean_curvatures[v],
                a.vertices.gaussian_curvatures[v],
            );
            assert!((h - 1.0).abs() < 0.05, "{}: H {h}", estimator.name());
            assert!((g - 1.0).abs() < 0.1, "{}: K {g}", estimator.name());
            let w = mesh.vertex_count() - 1 - v;
            let hb = b.vertices.mean_curvatures[w];
            assert!(
                (h - hb).abs() <= 1e-12,
                "{}: vertex order: {h} vs {hb}",
                estimator.name()
            );
        }
    }
    assert!(analyse(&mesh, Estimator::Meyer, None).estimator.is_none());
}

#[test]
fn a_component_too_small_for_a_jet_is_flagged_with_the_papers_values() {
    // A tetrahedron: 4 vertices, fewer than the 6 a quadric needs.
    let positions = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    let faces = vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
    let mesh = TriMesh::new(positions, faces).unwrap();
    let paper = analyse(&mesh, Estimator::Meyer, None);
    let a = analyse(&mesh, Estimator::Jet, None);
    for v in 0..4 {
        assert!(a.vertices.status[v].contains(VertexStatus::SPARSE_NEIGHBOURHOOD));
        assert_eq!(
            a.vertices.mean_curvatures[v].to_bits(),
            paper.vertices.mean_curvatures[v].to_bits()
        );
        assert!(a.vertices.mean_curvatures[v].is_finite());
    }
    assert_eq!(a.vertices.status[0].primary_name(), "sparse_neighbourhood");
}

/// The nested jets' normals (through the vertex, degree 4 or 3 over two rings, by the F-test)
/// against the one-ring degree-2 jets' on the unit sphere and a jittered torus: the mean angle
/// to the exact normal, printed. Measured 2026-12-24 (degrees, one-ring / nested): sphere
/// 0.00213 / 0.00029, torus 0.122 / 0.0121 (degree 4 is chosen on clean surfaces); with noise
/// of 5 % h along the normals, sphere 1.357 / 1.556, torus 2.039 / 1.868 (degree 3: its cubic
/// terms inflate the slope's variance about as much as its 19 points average the noise). The
/// bounds: a quarter of the one-ring's without noise, 1.25x with it. `nested_fitted_normals`
/// are `icc`'s (docs/estimators-log.md, "Jets through the vertex and centred weights").
#[test]
fn nested_jet_normals_on_clean_and_noisy_surfaces() {
    use crate::engine::estimators::jet::{fitted_normals, nested_fitted_normals};
    use crate::engine::estimators::vertex_normals_by_angle;
    use crate::engine::mesh::Topology;
    let sphere = octahedron_sphere(4);
    let torus_mesh = torus(MAJOR, MINOR, 90, 36, 0.25, 5);
    let sphere_normal = |p: &[f64; 3]| p.map(|c| c / norm(p));
    let torus_normal = |p: &[f64; 3]| {
        let (u, t) = torus_angles(p);
        [t.cos() * u.cos(), t.cos() * u.sin(), t.sin()]
    };
    type Normal<'a> = &'a dyn Fn(&[f64; 3]) -> [f64; 3];
    let cases: [(&str, TriMesh, Normal, f64); 4] = [
        ("sphere", sphere.clone(), &sphere_normal, 0.25),
        (
            "sphere, noise 5 % h",
            with_normal_noise(&sphere, 0.05 * sphere.mean_edge_length(), 3),
            &sphere_normal,
            1.25,
        ),
        ("torus, jittered", torus_mesh.clone(), &torus_normal, 0.25),
        (
            "torus, jittered, noise 5 % h",
            with_normal_noise(&torus_mesh, 0.05 * torus_mesh.mean_edge_length(), 7),
            &torus_normal,
            1.25,
        ),
    ];
    let mut results = Vec::new();
    for (name, mesh, exact, fraction) in cases {
        let topology = Topology::new(&mesh);
        let by_angle = vertex_normals_by_angle(&mesh, &topology);
        let mean_angle = |normals: &[[f64; 3]]| {
            let sum: f64 = mesh
                .positions()
                .iter()
                .zip(normals)
                .map(|(p, n)| dot(n, &exact(p)).clamp(-1.0, 1.0).acos().to_degrees())
                .sum();
            sum / mesh.vertex_count() as f64
        };
        let one_ring = mean_angle(&fitted_normals(&mesh, &topology, &by_angle));
        let nested = mean_angle(&nested_fitted_normals(&mesh, &topology, &by_angle));
        println!(
            "{name}: mean normal angle, one-ring jets {one_ring:.5} degrees, nested {nested:.5}"
        );
        results.push((name, one_ring, nested, fraction));
    }
    for (name, one_ring, nested, fraction) in results {
        assert!(
            nested <= fraction * one_ring,
            "{name}: {nested} against {one_ring}"
        );
    }
}

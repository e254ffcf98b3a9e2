//! Accuracy on analytic surfaces with known curvature (section 6.1 of the paper). Each bound
//! sits about 1.5x above the figure measured when it was written (README, "Accuracy"): headroom
//! for rounding differences across platforms, not for regressions.

use super::{analyze, mean_relative_error};
use crate::engine::CurvatureAnalysis;
use crate::engine::shapes::{
    height_field, monge_curvatures, octahedron_sphere, torus, torus_graded,
};
use crate::engine::status::VertexStatus;
use crate::engine::vector::{dot, norm};

const UNDEFINED: VertexStatus = VertexStatus::LAPLACIAN_UNDEFINED;

#[test]
fn octahedron_spheres_beat_the_papers_bounds() {
    // The paper's sequence: 258, 1026, 4098, 16386 vertices; its bounds: 0.07 % for H and
    // 1.3 % for K (mean percent error). Per-level bounds in percent, measured x ~1.5.
    let bounds: [(u32, f64, f64); 4] = [
        (3, 0.025, 1.3),
        (4, 0.0036, 0.46),
        (5, 0.0005, 0.12),
        (6, 0.00007, 0.03),
    ];
    for (levels, h_bound, k_bound) in bounds {
        let mesh = octahedron_sphere(levels);
        let a = analyze(&mesh);
        let r = &a.vertices;
        let (h_err, n) =
            mean_relative_error(&a, |v| r.mean_curvatures[v], |_| 1.0, |_| 1.0, UNDEFINED);
        let (k_err, _) = mean_relative_error(
            &a,
            |v| r.gaussian_curvatures[v],
            |_| 1.0,
            |_| 1.0,
            UNDEFINED,
        );
        let normal_err = (0..n)
            .map(|v| {
                dot(&r.normals[v], &mesh.positions()[v])
                    .clamp(-1.0, 1.0)
                    .acos()
            })
            .fold(0.0f64, f64::max);
        println!(
            "sphere {:>6} vertices: mean |H - 1| = {:.2e} %, mean |K - 1| = {:.2e} %, max normal angle {:.2e} rad",
            mesh.vertex_count(),
            100.0 * h_err,
            100.0 * k_err,
            normal_err
        );
        assert_eq!(
            n,
            mesh.vertex_count(),
            "every vertex of a sphere is interior"
        );
        assert!(
            100.0 * h_err <= h_bound.min(0.07),
            "{levels} levels: H error {h_err}"
        );
        assert!(
            100.0 * k_err <= k_bound.min(1.3),
            "{levels} levels: K error {k_err}"
        );
        assert!(normal_err < 0.05);
        assert!(
            r.mean_curvatures.iter().all(|h| *h > 0.0),
            "outward winding gives H > 0"
        );
        let total_k: f64 = r.angle_defects.iter().sum();
        assert!(
            (total_k - 4.0 * std::f64::consts::PI).abs() < 1e-9,
            "Gauss-Bonnet"
        );
    }
}

/// A height field test case: `f`, its derivatives `(fx, fy, fxx, fxy, fyy)`, name (also the
/// estimators' accuracy table's, `engine::estimators::tests`).
pub(crate) struct HeightField {
    pub name: &'static str,
    pub f: fn(f64, f64) -> f64,
    pub derivatives: fn(f64, f64) -> [f64; 5],
    /// Bounds on the mean relative errors of (H, K), regular and jittered, in percent.
    bounds: [(f64, f64); 2],
}

const R_CAP: f64 = 2.0;

pub(crate) fn height_fields() -> [HeightField; 3] {
    [
        HeightField {
            name: "sphere cap (R = 2)",
            f: |x, y| (R_CAP * R_CAP - x * x - y * y).sqrt(),
            derivatives: |x, y| {
                let w = (R_CAP * R_CAP - x * x - y * y).sqrt();
                let w3 = w * w * w;
                [
                    -x / w,
                    -y / w,
                    -(R_CAP * R_CAP - y * y) / w3,
                    -x * y / w3,
                    -(R_CAP * R_CAP - x * x) / w3,
                ]
            },
            bounds: [(0.012, 0.012), (6.6, 6.6)],
        },
        HeightField {
            name: "paraboloid z = (x^2 + y^2) / 2",
            f: |x, y| 0.5 * (x * x + y * y),
            derivatives: |x, y| [x, y, 1.0, 0.0, 1.0],
            bounds: [(0.05, 0.04), (6.6, 6.8)],
        },
        HeightField {
            name: "saddle z = (x^2 - y^2) / 2",
            f: |x, y| 0.5 * (x * x - y * y),
            derivatives: |x, y| [x, -y, 1.0, 0.0, -1.0],
            bounds: [(0.014, 0.074), (3.0, 6.6)],
        },
    ]
}

/// The mean relative errors of `H` and `K_G` against `exact(v) = (H, K_G)`, relative to
/// `h_scale(v)` and `k_scale(v)`, over the vertices where both are defined, and their count.
fn h_and_k_errors(
    a: &CurvatureAnalysis,
    exact: impl Fn(usize) -> (f64, f64),
    h_scale: impl Fn(usize) -> f64,
    k_scale: impl Fn(usize) -> f64,
) -> (f64, f64, usize) {
    let r = &a.vertices;
    let (h_err, n) = mean_relative_error(
        a,
        |v| r.mean_curvatures[v],
        |v| exact(v).0,
        h_scale,
        UNDEFINED,
    );
    let (k_err, _) = mean_relative_error(
        a,
        |v| r.gaussian_curvatures[v],
        |v| exact(v).1,
        k_scale,
        UNDEFINED,
    );
    (h_err, k_err, n)
}

#[test]
fn height_fields_regular_and_jittered() {
    for field in height_fields() {
        for (jittered, (h_bound, k_bound)) in [(false, field.bounds[0]), (true, field.bounds[1])] {
            let jitter = if jittered { 0.2 } else { 0.0 };
            let mesh = height_field(field.f, 41, 0.8, jitter, false, 7);
            let a = analyze(&mesh);
            let exact = |v: usize| {
                let [x, y, _] = mesh.positions()[v];
                let [fx, fy, fxx, fxy, fyy] = (field.derivatives)(x, y);
                monge_curvatures(fx, fy, fxx, fxy, fyy)
            };
            // H errors relative to the RMS principal curvature (H vanishes on the saddle).
            let rms = |v: usize| {
                let (h, k) = exact(v);
                (2.0 * h * h - k).sqrt()
            };
            let (h_err, k_err, n) = h_and_k_errors(&a, exact, rms, |v| exact(v).1.abs());
            println!(
                "{:<32} {:<9} {n:>5} interior vertices: H {:.3} %, K {:.3} %",
                field.name,
                if jittered { "jittered" } else { "regular" },
                100.0 * h_err,
                100.0 * k_err
            );
            assert_eq!(n, 39 * 39, "exactly the boundary vertices are excluded");
            assert!(100.0 * h_err <= h_bound, "{}: H error {h_err}", field.name);
            assert!(100.0 * k_err <= k_bound, "{}: K error {k_err}", field.name);
        }
    }
}

/// Torus with R = 1, r = 0.4: principal curvatures 1/r (meridian) and cos v / (R + r cos v).
pub(crate) const MAJOR: f64 = 1.0;
pub(crate) const MINOR: f64 = 0.4;

/// The angles `(u, v)` of a point of that torus.
pub(crate) fn torus_angles(p: &[f64; 3]) -> (f64, f64) {
    let u = p[1].atan2(p[0]);
    let v = p[2].atan2((p[0] * p[0] + p[1] * p[1]).sqrt() - MAJOR);
    (u, v)
}

#[test]
fn torus_regular_and_irregular_with_principal_directions() {
    use crate::engine::operators::directions::DirectionFit;
    use crate::engine::{AnalysisParams, analyze_curvature};
    // (name, mesh, H bound %, K bound % of max |K|, mean e1 error bounds in degrees for the
    // paper's fit and the robust fit)
    let cases = [
        (
            "regular",
            torus(MAJOR, MINOR, 120, 60, 0.0, 3),
            0.083,
            0.054,
            [0.08, 0.11],
        ),
        (
            "graded",
            torus_graded(MAJOR, MINOR, 120, 60),
            1.3,
            0.5,
            [21.0, 10.7],
        ),
        (
            "jittered",
            torus(MAJOR, MINOR, 120, 60, 0.25, 3),
            14.0,
            5.6,
            [17.0, 4.0],
        ),
    ];
    for (name, mesh, h_bound, k_bound, angle_bounds) in cases {
        let a = analyze(&mesh);
        let r = &a.vertices;
        let exact = |v: usize| {
            let (_, t) = torus_angles(&mesh.positions()[v]);
            let ring = MAJOR + MINOR * t.cos();
            let h = (MAJOR + 2.0 * MINOR * t.cos()) / (2.0 * MINOR * ring);
            let k = t.cos() / (MINOR * ring);
            (h, k)
        };
        let k_max = 1.0 / (MINOR * (MAJOR - MINOR));
        let (h_err, k_err, n) = h_and_k_errors(&a, exact, |v| exact(v).0.abs(), |_| k_max);
        assert_eq!(n, mesh.vertex_count());
        assert!(100.0 * h_err <= h_bound, "{name}: H error {h_err}");
        assert!(100.0 * k_err <= k_bound, "{name}: K error {k_err}");
        assert!((0..n).all(|v| r.k1[v] >= r.k2[v]));
        // e1 belongs to k1 = 1/r: the meridian direction d/dv.
        let mut angle_errors = [0.0; 2];
        for (fit, error) in [DirectionFit::Paper, DirectionFit::Robust]
            .into_iter()
            .zip(&mut angle_errors)
        {
            let mut params = AnalysisParams::default();
            params.curvature.direction_fit = fit;
            let b = analyze_curvature(mesh.clone(), &params).unwrap();
            let mut sum = 0.0;
            for v in 0..n {
                let (u, t) = torus_angles(&mesh.positions()[v]);
                let meridian = [-t.sin() * u.cos(), -t.sin() * u.sin(), t.cos()];
                let e1 = b.vertices.principal_directions_1[v];
                assert!((norm(&e1) - 1.0).abs() < 1e-12);
                sum += dot(&e1, &meridian).abs().min(1.0).acos().to_degrees();
            }
            *error = sum / n as f64;
        }
        println!(
            "torus {name}: {n} vertices, H {:.3} %, K {:.3} % of max |K|, e1 mean angle error {:.3} deg (paper fit), {:.3} deg (robust fit)",
            100.0 * h_err,
            100.0 * k_err,
            angle_errors[0],
            angle_errors[1]
        );
        assert!(
            angle_errors[0] <= angle_bounds[0],
            "{name}: paper fit {}",
            angle_errors[0]
        );
        assert!(
            angle_errors[1] <= angle_bounds[1],
            "{name}: robust fit {}",
            angle_errors[1]
        );
    }
}

#[test]
fn half_edge_normal_curvatures_on_a_sphere_are_one() {
    use crate::engine::operators::directions::half_edge_normal_curvatures;
    let mesh = octahedron_sphere(4);
    let a = analyze(&mesh);
    let kappa = half_edge_normal_curvatures(&mesh, &a.topology, &a.vertices.normals);
    assert_eq!(kappa.len(), a.topology.half_edge_count());
    assert_eq!(kappa.len(), 2 * a.summary.topology.edges);
    // With our normals (K/|K|, within 0.017 rad here) the samples scatter by 2 dn / |e|, but
    // their mean is 1; with the exact normals every chord of the unit sphere gives exactly 1.
    let mean: f64 = kappa.iter().sum::<f64>() / kappa.len() as f64;
    assert!((mean - 1.0).abs() < 5e-3, "mean kappa {mean}");
    let exact = half_edge_normal_curvatures(&mesh, &a.topology, mesh.positions());
    let worst = exact.iter().map(|k| (k - 1.0).abs()).fold(0.0, f64::max);
    assert!(
        worst < 1e-12,
        "worst |kappa - 1| with exact normals = {worst}"
    );
}

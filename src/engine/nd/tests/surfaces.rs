//! 2-manifolds in R^n: agreement with the 3D path, isometric embeddings, flat complexes and
//! linear fields.

use proptest::prelude::*;

use super::{default_laplacian_of, limits, orthonormal_frame};
use crate::engine::mesh::{Topology, TriMesh, VertexKind};
use crate::engine::nd::*;
use crate::engine::operators::curvature::{CurvatureParams, vertex_curvatures};
use crate::engine::operators::ring::RingParams;
use crate::engine::shapes::{SplitMix64, height_field, octahedron_sphere, torus};
use crate::engine::status::VertexStatus;

/// `#V x n` coordinates of `mesh` mapped by `x -> Q x + t` with `Q` the `n x 3` matrix `frame`.
fn embed(mesh: &TriMesh, frame: &[Vec<f64>], shift: &[f64]) -> TriangleComplex {
    let n = shift.len();
    let mut coordinates = Vec::with_capacity(mesh.vertex_count() * n);
    for p in mesh.positions() {
        for r in 0..n {
            coordinates.push(shift[r] + (0..3).map(|c| frame[r][c] * p[c]).sum::<f64>());
        }
    }
    TriangleComplex::new(n, coordinates, mesh.faces().to_vec(), &limits()).unwrap()
}

fn analyse_surface(c: &TriangleComplex) -> SurfaceCurvatures {
    surface_curvatures(c, &c.topology(), &RingParams::default())
}

fn close(a: f64, b: f64, tolerance: f64) -> bool {
    (a.is_nan() && b.is_nan()) || (a - b).abs() <= tolerance
}

fn test_meshes() -> Vec<TriMesh> {
    vec![
        octahedron_sphere(3),
        torus(1.0, 0.4, 24, 12, 0.2, 7),
        height_field(|x, y| 0.4 * x * x - 0.3 * x * y, 12, 1.0, 0.2, true, 3),
    ]
}

#[test]
fn surface_in_r3_matches_the_3d_path() {
    for mesh in test_meshes() {
        let topology = Topology::new(&mesh);
        let reference = vertex_curvatures(&mesh, &topology, &CurvatureParams::default());
        let identity = vec![
            vec![1.0, 0.0, 0.0],
            vec![0.0, 1.0, 0.0],
            vec![0.0, 0.0, 1.0],
        ];
        let nd = analyse_surface(&embed(&mesh, &identity, &[0.0; 3]));
        let laplacian_flags = VertexStatus::LAPLACIAN_UNDEFINED;
        for v in 0..mesh.vertex_count() {
            let scale = reference.areas[v];
            assert!(
                close(nd.areas[v], reference.areas[v], 1e-13 * scale),
                "area {v}"
            );
            assert!(close(
                nd.angle_defects[v],
                reference.angle_defects[v],
                1e-13
            ));
            let kg = reference.gaussian_curvatures[v];
            assert!(close(
                nd.gaussian_curvatures[v],
                kg,
                1e-12 * kg.abs().max(1.0)
            ));
            for k in 0..3 {
                let r = reference.mean_curvature_normals[v][k];
                let got = nd.mean_curvature_normals[3 * v + k];
                assert!(
                    close(got, r, 1e-11 * r.abs().max(1.0)),
                    "K {v}.{k}: {got} vs {r}"
                );
            }
            let h = reference.mean_curvatures[v];
            assert!(close(
                nd.mean_curvature_norms[v],
                2.0 * h.abs(),
                1e-11 * h.abs().max(1.0)
            ));
            let only = |s: VertexStatus| s.bits() & laplacian_flags.bits();
            assert_eq!(only(nd.status[v]), only(reference.status[v]));
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    /// A 3D mesh isometrically embedded in R^5 (random orthonormal frame and shift) has the
    /// same areas, angle defects, Gaussian curvature and |K|, and K maps by the frame.
    #[test]
    fn isometric_embedding_in_r5_keeps_intrinsic_values(kind in 0usize..3, seed in any::<u64>()) {
        let mesh = test_meshes().swap_remove(kind);
        let identity = vec![vec![1.0, 0.0, 0.0], vec![0.0, 1.0, 0.0], vec![0.0, 0.0, 1.0]];
        let r3 = analyse_surface(&embed(&mesh, &identity, &[0.0; 3]));
        let mut rng = SplitMix64::new(seed);
        let frame = orthonormal_frame(5, 3, &mut rng);
        let shift: Vec<f64> = (0..5).map(|_| rng.symmetric(10.0)).collect();
        let r5 = analyse_surface(&embed(&mesh, &frame, &shift));
        prop_assert_eq!(&r5.status, &r3.status);
        for v in 0..mesh.vertex_count() {
            prop_assert!(close(r5.areas[v], r3.areas[v], 1e-11 * r3.areas[v]));
            prop_assert!(close(r5.angle_defects[v], r3.angle_defects[v], 1e-10));
            let kg = r3.gaussian_curvatures[v];
            prop_assert!(close(r5.gaussian_curvatures[v], kg, 1e-9 * kg.abs().max(1.0)));
            let k = r3.mean_curvature_norms[v];
            prop_assert!(close(r5.mean_curvature_norms[v], k, 1e-8 * k.max(1.0)), "|K| {} vs {}", r5.mean_curvature_norms[v], k);
            if k.is_finite() {
                for r in 0..5 {
                    let mapped: f64 = (0..3).map(|c| frame[r][c] * r3.mean_curvature_normals[3 * v + c]).sum();
                    prop_assert!((r5.mean_curvature_normals[5 * v + r] - mapped).abs() <= 1e-8 * k.max(1.0));
                }
            }
        }
    }
}

/// A jittered planar grid in R^2 as `(x, y)` rows and its triangles.
fn planar_triangulation(n: usize, seed: u64) -> (Vec<[f64; 2]>, Vec<[u32; 3]>) {
    let (p, f) = height_field(|_, _| 0.0, n, 1.0, 0.3, true, seed).into_parts();
    (p.iter().map(|q| [q[0], q[1]]).collect(), f)
}

#[test]
fn planar_triangulation_in_r2_has_zero_curvature() {
    let (points, faces) = planar_triangulation(10, 11);
    let complex = TriangleComplex::new(2, points.concat(), faces, &limits()).unwrap();
    let c = analyse_surface(&complex);
    let mut interior = 0;
    for v in 0..complex.vertex_count() {
        if c.status[v].is_ok() {
            interior += 1;
            assert!(
                c.mean_curvature_norms[v] < 1e-12,
                "|K| = {}",
                c.mean_curvature_norms[v]
            );
            assert!(c.angle_defects[v].abs() < 1e-13);
            assert!(c.gaussian_curvatures[v].abs() < 1e-10);
        } else {
            assert!(c.status[v].contains(VertexStatus::BOUNDARY));
            assert!(c.mean_curvature_norms[v].is_nan() && c.gaussian_curvatures[v].is_nan());
        }
    }
    assert_eq!(interior, 64);
    let total: f64 = c.areas.iter().sum();
    assert!(
        (total - 4.0).abs() < 1e-12,
        "mixed areas tile the square: {total}"
    );
}

#[test]
fn linear_fields_have_zero_laplacian_on_triangles() {
    let (points, faces) = planar_triangulation(9, 5);
    // The graph of a linear map R^2 -> R^3 is a flat 2-manifold in R^5.
    let graph: Vec<f64> = points
        .iter()
        .flat_map(|&[x, y]| [x, y, 2.0 * x - y, 0.5 * y + 3.0, -x])
        .collect();
    let complex = TriangleComplex::new(5, graph, faces, &limits()).unwrap();
    let topology = complex.topology();
    let f: Vec<f64> = points
        .iter()
        .map(|&[x, y]| 1.5 * x - 0.7 * y + 0.3)
        .collect();
    let lf = default_laplacian_of(&complex, &topology, &f);
    let c = analyse_surface(&complex);
    for v in 0..complex.vertex_count() {
        if topology.vertex_kind(v) == VertexKind::Interior {
            assert!(lf[v].abs() < 1e-13, "(L f)_{v} = {}", lf[v]);
            assert!(c.mean_curvature_norms[v] < 1e-11);
            assert!(c.angle_defects[v].abs() < 1e-13);
        }
    }
}

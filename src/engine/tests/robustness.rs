//! Messy meshes: boundaries, degenerate faces, duplicate vertices, non-manifold edges and
//! vertices, isolated vertices, several components, triangle soups. Every result must be finite
//! or NaN-with-a-reason, never a panic.

use proptest::prelude::*;

use super::UNIT_SQUARE;
use crate::engine::mesh::weld::weld;
use crate::engine::mesh::{Topology, TriMesh, VertexKind, WeldMode};
use crate::engine::operators::curvature::{CurvatureParams, vertex_curvatures};
use crate::engine::shapes::{SplitMix64, octahedron_sphere};
use crate::engine::status::VertexStatus;
use crate::engine::vector::norm;
use crate::engine::{AnalysisParams, CurvatureAnalysis, analyze_curvature};

/// The NaN convention: a value is NaN exactly when the vertex's status says it is undefined.
fn assert_consistent(a: &CurvatureAnalysis) {
    let r = &a.vertices;
    for v in 0..r.len() {
        let s = r.status[v];
        let kind = a.topology.vertex_kind(v);
        assert!(
            r.areas[v].is_finite() && r.areas[v] >= 0.0,
            "vertex {v}: area {}",
            r.areas[v]
        );
        let laplacian_defined = !s.intersects(VertexStatus::LAPLACIAN_UNDEFINED);
        for (name, x) in [
            ("H", r.mean_curvatures[v]),
            ("k1", r.k1[v]),
            ("k2", r.k2[v]),
        ] {
            assert_eq!(
                x.is_finite(),
                laplacian_defined,
                "vertex {v} ({s:?}): {name} = {x}"
            );
        }
        for (name, x) in [
            ("K", r.mean_curvature_normals[v]),
            ("e1", r.principal_directions_1[v]),
            ("e2", r.principal_directions_2[v]),
        ] {
            assert!(
                x.iter().all(|c| c.is_finite()) == laplacian_defined,
                "vertex {v} ({s:?}): {name} = {x:?}"
            );
        }
        if laplacian_defined {
            // The contract's |K| = 2|H| (docs/api.md), exactly: H is |K| / 2 with the normal's sign.
            assert_eq!(
                norm(&r.mean_curvature_normals[v]),
                2.0 * r.mean_curvatures[v].abs(),
                "vertex {v}"
            );
            assert!(r.k1[v] >= r.k2[v]);
            assert!((norm(&r.principal_directions_1[v]) - 1.0).abs() < 1e-9);
        }
        let interior = kind == VertexKind::Interior && r.areas[v] > 0.0;
        assert_eq!(
            r.gaussian_curvatures[v].is_finite(),
            interior,
            "vertex {v} ({s:?}) K_G"
        );
        assert_eq!(
            r.angle_defects[v].is_finite(),
            matches!(kind, VertexKind::Interior | VertexKind::Boundary),
            "vertex {v} angle defect"
        );
        let n = r.normals[v];
        if n.iter().all(|c| c.is_finite()) {
            assert!((norm(&n) - 1.0).abs() < 1e-9);
        } else {
            assert!(
                s.intersects(
                    VertexStatus::ISOLATED
                        .union(VertexStatus::DEGENERATE)
                        .union(VertexStatus::FOLDED)
                ),
                "vertex {v}: no normal but {s:?}"
            );
        }
    }
    assert!(a.summary.total_area.is_finite());
}

fn analyze(positions: Vec<[f64; 3]>, faces: Vec<[u32; 3]>) -> CurvatureAnalysis {
    let a = analyze_curvature(
        TriMesh::new(positions, faces).unwrap(),
        &AnalysisParams::default(),
    )
    .unwrap();
    assert_consistent(&a);
    a
}

#[test]
fn open_boundary_is_flagged_and_left_undefined() {
    // A hemisphere: the sphere's faces with all three vertices at z >= 0.
    let sphere = octahedron_sphere(3);
    let faces: Vec<[u32; 3]> = sphere
        .faces()
        .iter()
        .copied()
        .filter(|f| {
            f.iter()
                .all(|&v| sphere.positions()[v as usize][2] >= -1e-12)
        })
        .collect();
    let a = analyze(sphere.positions().to_vec(), faces);
    assert_eq!(a.summary.topology.boundary_loops, 1);
    assert_eq!(a.summary.euler_characteristic, 1);
    assert!(a.summary.gauss_bonnet_residual.unwrap().abs() < 1e-9);
    let boundary = (0..a.vertices.len())
        .filter(|&v| a.vertices.status[v].contains(VertexStatus::BOUNDARY))
        .count();
    assert!(boundary > 0);
    // Vertices below the equator are unused: isolated.
    assert!(a.summary.topology.isolated_vertices > 0);
}

#[test]
fn degenerate_faces_contribute_nothing_and_are_flagged() {
    // A square split into two triangles plus a zero-area sliver on a collinear midpoint (4).
    let mut positions = UNIT_SQUARE.to_vec();
    positions.push([0.5, 0.0, 0.0]);
    let faces = vec![[0, 4, 2], [4, 1, 2], [0, 2, 3], [0, 1, 4]];
    let a = analyze(positions, faces);
    assert_eq!(a.summary.degenerate_faces, 1);
    assert!(a.vertices.status[4].contains(VertexStatus::DEGENERATE));
    assert!((a.summary.total_area - 1.0).abs() < 1e-15);
    let area_sum: f64 = a.vertices.areas.iter().sum();
    assert!((area_sum - 1.0).abs() < 1e-12);
}

#[test]
fn duplicate_vertices_are_welded_and_every_copy_gets_values() {
    // The sphere as a triangle soup: three fresh vertices per face.
    let sphere = octahedron_sphere(3);
    let mut positions = Vec::new();
    let mut faces = Vec::new();
    for f in sphere.faces() {
        let base = positions.len() as u32;
        positions.extend(f.iter().map(|&v| sphere.positions()[v as usize]));
        faces.push([base, base + 1, base + 2]);
    }
    let soup = analyze(positions.clone(), faces.clone());
    assert_eq!(soup.welded.mesh.vertex_count(), sphere.vertex_count());
    assert_eq!(soup.input_vertex_count(), positions.len());
    let clean = analyze(sphere.positions().to_vec(), sphere.faces().to_vec());
    for v in 0..positions.len() {
        let w = soup.welded_vertex(v);
        assert_eq!(soup.welded.mesh.positions()[w], positions[v]);
        assert!(soup.vertices.mean_curvatures[w] > 0.9);
    }
    let mean = |a: &CurvatureAnalysis| {
        a.vertices.mean_curvatures.iter().sum::<f64>() / a.vertices.len() as f64
    };
    assert!((mean(&soup) - mean(&clean)).abs() < 1e-12);
    // Without welding the soup is all boundary: no curvature anywhere, but no panic.
    let unwelded = analyze_curvature(
        TriMesh::new(positions, faces).unwrap(),
        &AnalysisParams {
            weld: WeldMode::None,
            ..Default::default()
        },
    )
    .unwrap();
    assert_consistent(&unwelded);
    assert!(unwelded.vertices.mean_curvatures.iter().all(|h| h.is_nan()));
}

#[test]
fn non_manifold_edges_vertices_and_components() {
    // Two tetrahedra sharing one vertex (a pinch), a fin of three faces on one edge, a flipped
    // face and an isolated vertex, in one mesh.
    let mut positions = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [-1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, -1.0],
    ];
    let mut faces = vec![
        [0, 2, 1],
        [0, 1, 3],
        [1, 2, 3],
        [0, 3, 2],
        [0, 4, 5],
        [0, 6, 4],
        [4, 6, 5],
        [0, 5, 6],
    ];
    positions.extend([
        [5.0, 0.0, 0.0],
        [6.0, 0.0, 0.0],
        [5.0, 1.0, 0.0],
        [5.0, -1.0, 0.0],
        [5.0, 0.0, 1.0],
    ]);
    faces.extend([[7, 8, 9], [8, 7, 10], [7, 8, 11]]);
    positions.extend([
        [9.0, 0.0, 0.0],
        [10.0, 0.0, 0.0],
        [9.0, 1.0, 0.0],
        [10.0, 1.0, 0.0],
    ]);
    faces.extend([[12, 13, 14], [13, 14, 15]]);
    positions.push([42.0, 42.0, 42.0]);
    let a = analyze(positions, faces);
    let t = &a.summary.topology;
    assert_eq!(t.non_manifold_edges, 1);
    assert!(
        a.vertices.status[0].contains(VertexStatus::NON_MANIFOLD),
        "pinch"
    );
    assert!(
        a.vertices.status[7].contains(VertexStatus::NON_MANIFOLD),
        "fin"
    );
    assert_eq!(t.inconsistent_edges, 1);
    assert!(a.vertices.status[13].contains(VertexStatus::INCONSISTENT_ORIENTATION));
    assert!(a.vertices.status[16].contains(VertexStatus::ISOLATED));
    assert_eq!(t.components, 3);
    assert!(a.summary.gauss_bonnet_residual.is_none());
}

#[test]
fn voronoi_area_option_stays_finite_or_flagged() {
    let sphere = octahedron_sphere(2);
    let mut params = CurvatureParams::default();
    params.ring.area = crate::engine::geometry::AreaKind::Voronoi;
    let topology = Topology::new(&sphere);
    let r = vertex_curvatures(&sphere, &topology, &params);
    assert!(r.mean_curvatures.iter().all(|h| (h - 1.0).abs() < 0.05));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    /// Random index soups over random (often coincident or collinear) points: anything that
    /// validates must analyse without panicking, with the NaN convention intact.
    #[test]
    fn random_soups_never_panic(seed in any::<u64>(), vertices in 3usize..30, faces in 1usize..60, grid in 1u32..4) {
        let mut rng = SplitMix64::new(seed);
        // Points on a coarse grid, so coincident and collinear points are common.
        let positions: Vec<[f64; 3]> = (0..vertices)
            .map(|_| std::array::from_fn(|_| (rng.next_u64() % (grid as u64 + 1)) as f64))
            .collect();
        let faces: Vec<[u32; 3]> = (0..faces)
            .map(|_| std::array::from_fn(|_| (rng.next_u64() % vertices as u64) as u32))
            .filter(|f: &[u32; 3]| f[0] != f[1] && f[1] != f[2] && f[0] != f[2])
            .collect();
        prop_assume!(!faces.is_empty());
        let mesh = TriMesh::new(positions, faces).unwrap();
        for mode in [WeldMode::Exact, WeldMode::None, WeldMode::Tolerance(0.5)] {
            match analyze_curvature(mesh.clone(), &AnalysisParams { weld: mode, ..Default::default() }) {
                Ok(a) => assert_consistent(&a),
                Err(e) => prop_assert!(weld(mesh.clone(), mode).is_err(), "unexpected error {}", e),
            }
        }
    }
}

#[test]
fn mean_curvature_is_half_the_mean_curvature_normal_where_the_normal_comes_from_the_faces() {
    // A noisy cube (noise 0.4 of an edge): at some vertices K leans more than 60 degrees away
    // from the faces' normal, so the normal is the angle-weighted face normal, not K / |K|;
    // H = K . n / 2 (the earlier rule) was then shorter than |K| / 2 at those vertices.
    let noisy =
        crate::engine::shapes::with_normal_noise(&crate::engine::shapes::cube(8, 1.0), 0.1, 3);
    let (positions, faces) = noisy.into_parts();
    let a = analyze(positions, faces);
    assert_consistent(&a);
    let r = &a.vertices;
    let from_faces = (0..r.len())
        .filter(|&v| {
            let k = r.mean_curvature_normals[v];
            let n = r.normals[v];
            let along = crate::engine::vector::dot(&k, &n).abs();
            along.is_finite() && along < 0.99 * norm(&k)
        })
        .count();
    assert!(from_faces > 0, "no vertex took the faces' normal");
}

#[test]
fn meshes_of_extreme_extent_get_the_scaled_results_of_a_normal_one() {
    // Beyond about 1e70 (or below 1e-70) the products of four lengths over- or underflow; the
    // analysis then works on the mesh scaled by a power of two. Before, a sphere scaled by
    // 1e78 came back all "degenerate" with a total Gaussian curvature of -60 pi.
    let unit = octahedron_sphere(2);
    let reference = analyze(unit.positions().to_vec(), unit.faces().to_vec());
    for scale in [1e-150, 1e-80, 1e78, 1e150] {
        let positions: Vec<[f64; 3]> = unit
            .positions()
            .iter()
            .map(|x| x.map(|c| c * scale))
            .collect();
        let a = analyze(positions, unit.faces().to_vec());
        assert_consistent(&a);
        let close = |x: f64, y: f64| (x - y).abs() <= 1e-12 * y.abs().max(1e-300);
        for v in 0..a.vertices.len() {
            let (r, s) = (&reference.vertices, &a.vertices);
            assert_eq!(s.status[v], r.status[v], "scale {scale}, vertex {v}");
            assert!(
                close(s.mean_curvatures[v] * scale, r.mean_curvatures[v]),
                "scale {scale}"
            );
            assert!(close(
                s.gaussian_curvatures[v] * scale * scale,
                r.gaussian_curvatures[v]
            ));
            assert!(
                close(s.areas[v] / (scale * scale), r.areas[v]),
                "scale {scale}"
            );
        }
        assert!(close(
            a.summary.total_gaussian_curvature,
            reference.summary.total_gaussian_curvature
        ));
        assert!(close(
            a.summary.total_area / (scale * scale),
            reference.summary.total_area
        ));
    }
}

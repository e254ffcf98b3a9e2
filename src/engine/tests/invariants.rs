//! Invariants of the discrete operators as property tests on random meshes: `L 1 = 0`,
//! `L = L^T`, areas tile the surface, Gauss-Bonnet, rigid-motion and scaling laws, and
//! independence from vertex and face order.

use std::f64::consts::TAU;

use proptest::prelude::*;

use super::{analyze, jittered};
use crate::engine::geometry::AreaKind;
use crate::engine::mesh::{Topology, TriMesh};
use crate::engine::operators::curvature::{
    CurvatureParams, vertex_curvatures, vertex_curvatures_and_laplacian,
};
use crate::engine::operators::laplacian::{cotan_laplacian, vertex_areas};
use crate::engine::operators::ring::RingParams;
use crate::engine::shapes::{SplitMix64, height_field, octahedron_sphere, torus};
use crate::engine::vector::{add, dot, norm, sub};

/// A random mesh: a noisy sphere, a jittered torus or a jittered open height field.
fn random_mesh(kind: u8, size: usize, seed: u64, noise: f64) -> TriMesh {
    let base = match kind % 3 {
        0 => octahedron_sphere(1 + (size % 3) as u32),
        1 => torus(1.0, 0.35, 8 + size, 5 + size / 2, 0.3, seed),
        _ => height_field(
            |x, y| 0.3 * (2.0 * x).sin() * y,
            4 + size,
            1.0,
            0.3,
            true,
            seed,
        ),
    };
    jittered(base, noise, seed)
}

fn relative_difference(a: f64, b: f64, scale: f64) -> f64 {
    if a.is_nan() && b.is_nan() {
        0.0
    } else {
        (a - b).abs() / scale
    }
}

/// A rotation matrix from three angles.
fn rotation(a: f64, b: f64, c: f64) -> [[f64; 3]; 3] {
    let (sa, ca) = a.sin_cos();
    let (sb, cb) = b.sin_cos();
    let (sc, cc) = c.sin_cos();
    let rz = [[ca, -sa, 0.0], [sa, ca, 0.0], [0.0, 0.0, 1.0]];
    let ry = [[cb, 0.0, sb], [0.0, 1.0, 0.0], [-sb, 0.0, cb]];
    let rx = [[1.0, 0.0, 0.0], [0.0, cc, -sc], [0.0, sc, cc]];
    let mul = |m: [[f64; 3]; 3], n: [[f64; 3]; 3]| -> [[f64; 3]; 3] {
        std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| m[i][k] * n[k][j]).sum()))
    };
    mul(rz, mul(ry, rx))
}

fn apply(m: &[[f64; 3]; 3], p: &[f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| dot(&m[i], p))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn laplacian_is_symmetric_with_zero_row_sums(kind in 0u8..3, size in 0usize..6, seed in any::<u64>(), noise in 0.0f64..0.05) {
        let mesh = random_mesh(kind, size, seed, noise);
        let topology = Topology::new(&mesh);
        let l = cotan_laplacian(&mesh, &topology, &RingParams::default());
        for r in 0..l.dimension() {
            let (cols, vals) = l.row(r);
            let magnitude: f64 = vals.iter().map(|v| v.abs()).sum();
            let sum: f64 = vals.iter().sum();
            prop_assert!(sum.abs() <= 1e-13 * magnitude.max(1e-300), "row {} sums to {}", r, sum);
            for (&c, &v) in cols.iter().zip(vals) {
                // Bit-identical: both sides add the same canonical cotangents in face order.
                prop_assert_eq!(v.to_bits(), l.get(c as usize, r).to_bits());
            }
        }
    }

    #[test]
    fn curvature_pass_assembles_the_same_laplacian(kind in 0u8..3, size in 0usize..6, seed in any::<u64>(), noise in 0.0f64..0.05) {
        // The L written by the curvature pass is fill_cotan_laplacian's, bit for bit, and the
        // per-vertex results are those of the pass without it.
        let mesh = random_mesh(kind, size, seed, noise);
        let topology = Topology::new(&mesh);
        let params = CurvatureParams::default();
        let (vertices, l) = vertex_curvatures_and_laplacian(&mesh, &topology, &params);
        let reference = cotan_laplacian(&mesh, &topology, &params.ring);
        prop_assert_eq!(&l.row_offsets, &reference.row_offsets);
        prop_assert_eq!(&l.columns, &reference.columns);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        prop_assert_eq!(bits(&l.values), bits(&reference.values));
        let alone = vertex_curvatures(&mesh, &topology, &params);
        prop_assert_eq!(bits(&vertices.mean_curvatures), bits(&alone.mean_curvatures));
        prop_assert_eq!(bits(&vertices.k2), bits(&alone.k2));
        prop_assert_eq!(vertices.status, alone.status);
    }

    #[test]
    fn mixed_and_barycentric_areas_tile_the_surface(kind in 0u8..3, size in 0usize..6, seed in any::<u64>(), noise in 0.0f64..0.08) {
        let mesh = random_mesh(kind, size, seed, noise);
        let topology = Topology::new(&mesh);
        let a = analyze(&mesh);
        for area in [AreaKind::Mixed, AreaKind::Barycentric] {
            let params = RingParams { area, ..RingParams::default() };
            let total: f64 = vertex_areas(&mesh, &topology, &params).iter().sum();
            prop_assert!((total - a.summary.total_area).abs() <= 1e-12 * total, "{:?}: {} vs {}", area, total, a.summary.total_area);
        }
    }

    #[test]
    fn angle_defects_sum_to_two_pi_chi(kind in 0u8..3, size in 0usize..6, seed in any::<u64>(), noise in 0.0f64..0.08) {
        let mesh = random_mesh(kind, size, seed, noise);
        let a = analyze(&mesh);
        let chi = a.summary.euler_characteristic as f64;
        let residual = a.summary.gauss_bonnet_residual.unwrap();
        prop_assert!(residual.abs() < 1e-9, "residual {} (chi {})", residual, chi);
        let total: f64 = a.vertices.angle_defects.iter().sum();
        prop_assert!((total - TAU * chi).abs() < 1e-9);
    }

    #[test]
    fn rigid_motions_and_scaling(kind in 0u8..3, size in 0usize..5, seed in any::<u64>(),
                                 angles in (0.0f64..TAU, 0.0f64..TAU, 0.0f64..TAU),
                                 shift in (-10.0f64..10.0, -10.0f64..10.0, -10.0f64..10.0),
                                 s in 0.01f64..100.0) {
        let mesh = random_mesh(kind, size, seed, 0.02);
        let rot = rotation(angles.0, angles.1, angles.2);
        let t = [shift.0, shift.1, shift.2];
        let moved = TriMesh::new(
            mesh.positions().iter().map(|p| scale_point(&add(&apply(&rot, p), &t), s)).collect(),
            mesh.faces().to_vec(),
        ).unwrap();
        let a = analyze(&mesh);
        let b = analyze(&moved);
        let (ra, rb) = (&a.vertices, &b.vertices);
        let k_scale = ra.k1.iter().chain(&ra.k2).filter(|x| x.is_finite()).fold(1e-3f64, |m, x| m.max(x.abs()));
        for v in 0..mesh.vertex_count() {
            prop_assert_eq!(ra.status[v].intersects(crate::engine::VertexStatus::LAPLACIAN_UNDEFINED),
                            rb.status[v].intersects(crate::engine::VertexStatus::LAPLACIAN_UNDEFINED));
            // H ~ 1/s, K ~ 1/s^2, A ~ s^2; rotations change nothing intrinsic.
            prop_assert!(relative_difference(ra.mean_curvatures[v], s * rb.mean_curvatures[v], k_scale) < 1e-7, "H at {}", v);
            prop_assert!(relative_difference(ra.gaussian_curvatures[v], s * s * rb.gaussian_curvatures[v], k_scale * k_scale) < 1e-7, "K at {}", v);
            prop_assert!(relative_difference(ra.areas[v], rb.areas[v] / (s * s), ra.areas[v].max(1e-300)) < 1e-9);
            if ra.normals[v][0].is_finite() {
                let rotated = apply(&rot, &ra.normals[v]);
                prop_assert!(norm(&sub(&rotated, &rb.normals[v])) < 1e-6, "normal at {}", v);
            }
        }
    }

    #[test]
    fn results_do_not_depend_on_vertex_or_face_order(kind in 0u8..3, size in 0usize..5, seed in any::<u64>()) {
        let mesh = random_mesh(kind, size, seed, 0.03);
        let n = mesh.vertex_count();
        let mut rng = SplitMix64::new(seed ^ 0x5eed);
        // A random vertex permutation, face permutation and cyclic rotation of each face.
        let mut new_of_old: Vec<u32> = (0..n as u32).collect();
        for i in (1..n).rev() {
            new_of_old.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
        }
        let mut positions = vec![[0.0; 3]; n];
        for (old, &new) in new_of_old.iter().enumerate() {
            positions[new as usize] = mesh.positions()[old];
        }
        let mut faces: Vec<[u32; 3]> = mesh.faces().iter().map(|f| {
            let g = f.map(|v| new_of_old[v as usize]);
            let r = (rng.next_u64() % 3) as usize;
            [g[r], g[(r + 1) % 3], g[(r + 2) % 3]]
        }).collect();
        for i in (1..faces.len()).rev() {
            faces.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
        }
        let permuted = TriMesh::new(positions, faces).unwrap();
        let a = analyze(&mesh);
        let b = analyze(&permuted);
        let (ra, rb) = (&a.vertices, &b.vertices);
        let k_scale = ra.k1.iter().filter(|x| x.is_finite()).fold(1e-3f64, |m, x| m.max(x.abs()));
        for old in 0..n {
            let new = new_of_old[old] as usize;
            prop_assert_eq!(ra.status[old], rb.status[new]);
            for (x, y) in [(ra.mean_curvatures[old], rb.mean_curvatures[new]), (ra.k1[old], rb.k1[new]), (ra.k2[old], rb.k2[new])] {
                prop_assert!(relative_difference(x, y, k_scale) < 1e-9, "vertex {}: {} vs {}", old, x, y);
            }
            prop_assert!(relative_difference(ra.gaussian_curvatures[old], rb.gaussian_curvatures[new], k_scale * k_scale) < 1e-9);
            prop_assert!(relative_difference(ra.areas[old], rb.areas[new], ra.areas[old].max(1e-300)) < 1e-12);
            if ra.principal_directions_1[old][0].is_finite() && !ra.status[old].contains(crate::engine::VertexStatus::UMBILIC) {
                let c = dot(&ra.principal_directions_1[old], &rb.principal_directions_1[new]).abs();
                prop_assert!(c > 1.0 - 1e-6, "e1 at {}: |cos| = {}", old, c);
            }
        }
    }
}

fn scale_point(p: &[f64; 3], s: f64) -> [f64; 3] {
    p.map(|c| c * s)
}

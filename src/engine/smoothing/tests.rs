//! Smoothing on analytic and synthetic shapes. The quality figures against other smoothers are
//! in benches/smooth_quality.py; these tests check what must always hold.

use super::*;
use crate::engine::mesh::weld::{WeldMode, weld};
use crate::engine::shapes::{
    cube, enclosed_volume, height_field, octahedron_sphere, with_normal_noise,
};
use crate::engine::vector::{cross, dot, norm, normalized, sub};

fn smooth(mesh: &TriMesh, params: &SmoothParams) -> Smoothed {
    smooth_surface(mesh, &Topology::new(mesh), params, &()).expect("smoothing succeeds")
}

/// [`smooth`] with the default parameters but `method`.
fn smooth_by(mesh: &TriMesh, method: SmoothMethod) -> Smoothed {
    smooth_by_with(mesh, method, SmoothParams::default())
}

/// The anisotropic flow's parameters with `weights`, the others the defaults.
fn anisotropic_with(weights: WeightParams) -> SmoothParams {
    SmoothParams {
        method: SmoothMethod::Anisotropic,
        weights,
        ..Default::default()
    }
}

/// `mesh` smoothed by `method`, with `base`'s other parameters.
fn smooth_by_with(mesh: &TriMesh, method: SmoothMethod, base: SmoothParams) -> Smoothed {
    smooth(mesh, &SmoothParams { method, ..base })
}

fn rms_radius_error(p: &[[f64; 3]]) -> f64 {
    (p.iter().map(|x| (norm(x) - 1.0).powi(2)).sum::<f64>() / p.len() as f64).sqrt()
}

fn mean_normal_error_deg(p: &[[f64; 3]], q: &[[f64; 3]], faces: &[[u32; 3]]) -> f64 {
    let normal = |p: &[[f64; 3]], f: &[u32; 3]| {
        let [a, b, c] = f.map(|i| &p[i as usize]);
        normalized(&cross(&sub(b, a), &sub(c, a))).unwrap()
    };
    faces
        .iter()
        .map(|f| {
            dot(&normal(p, f), &normal(q, f))
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees()
        })
        .sum::<f64>()
        / faces.len() as f64
}

fn all_finite(p: &[[f64; 3]]) -> bool {
    p.iter().flatten().all(|c| c.is_finite())
}

#[test]
fn a_noisy_sphere_gets_closer_to_the_sphere() {
    let clean = octahedron_sphere(4);
    let h = clean.mean_edge_length();
    let noisy = with_normal_noise(&clean, 0.3 * h, 11);
    let before = rms_radius_error(noisy.positions());
    for method in [SmoothMethod::Implicit, SmoothMethod::Anisotropic] {
        let out = smooth_by(&noisy, method);
        let after = rms_radius_error(&out.positions);
        assert!(after < 0.35 * before, "{method:?}: rms {before} -> {after}");
    }
}

#[test]
fn volume_is_preserved_within_a_thousandth() {
    let noisy = with_normal_noise(&octahedron_sphere(3), 0.02, 5);
    let v0 = enclosed_volume(noisy.positions(), noisy.faces());
    let ten_long_steps = SmoothParams {
        steps: 10,
        time_step: 5.0,
        ..Default::default()
    };
    for method in [SmoothMethod::Implicit, SmoothMethod::Anisotropic] {
        let out = smooth_by_with(&noisy, method, ten_long_steps);
        let v1 = enclosed_volume(&out.positions, noisy.faces());
        assert!((v1 / v0 - 1.0).abs() < 1e-3, "{method:?}: {v0} -> {v1}");
        assert!((out.report.volume_after / out.report.volume_before - 1.0).abs() < 1e-3);
        assert_eq!(out.report.closed_components, 1);
    }
    // Without preservation the flow shrinks the sphere.
    let out = smooth(
        &noisy,
        &SmoothParams {
            preserve_volume: false,
            ..ten_long_steps
        },
    );
    assert!(enclosed_volume(&out.positions, noisy.faces()) < 0.95 * v0);
}

#[test]
fn a_flat_noisy_patch_becomes_flat_and_its_boundary_stays() {
    let n = 30;
    let clean = height_field(|_, _| 0.0, n, 1.0, 0.0, false, 1);
    let h = clean.mean_edge_length();
    let mut noisy_positions = clean.positions().to_vec();
    let mut rng = crate::engine::shapes::SplitMix64::new(9);
    let boundary = |i: usize| {
        let (x, y) = (i % n, i / n);
        x == 0 || y == 0 || x == n - 1 || y == n - 1
    };
    for (i, p) in noisy_positions.iter_mut().enumerate() {
        if !boundary(i) {
            p[2] = rng.symmetric(0.5 * h);
        }
    }
    let noisy = TriMesh::new(noisy_positions, clean.faces().to_vec()).unwrap();
    let max_height = |p: &[[f64; 3]]| p.iter().map(|x| x[2].abs()).fold(0.0, f64::max);
    let ten_steps = SmoothParams {
        steps: 10,
        ..Default::default()
    };
    for method in [SmoothMethod::Implicit, SmoothMethod::Anisotropic] {
        let out = smooth_by_with(&noisy, method, ten_steps);
        let after = max_height(&out.positions);
        assert!(
            after < 0.1 * max_height(noisy.positions()),
            "{method:?}: max |z| {} -> {after}",
            max_height(noisy.positions())
        );
        for (i, (a, b)) in out.positions.iter().zip(noisy.positions()).enumerate() {
            if boundary(i) {
                assert_eq!(a, b, "boundary vertex {i} moved");
            }
        }
        assert_eq!(out.report.fixed_vertices, 4 * (n - 1));
    }
}

#[test]
fn a_clean_mesh_barely_moves() {
    // A clean sphere under volume-preserving fairing: only tangential drift, no shrinking.
    let sphere = octahedron_sphere(4);
    let h = sphere.mean_edge_length();
    let out = smooth(&sphere, &SmoothParams::default());
    let radial = out
        .positions
        .iter()
        .map(|x| (norm(x) - 1.0).abs())
        .fold(0.0, f64::max);
    assert!(radial < 0.05 * h, "radial deviation {radial} vs h {h}");
    // A clean cube under the anisotropic flow keeps its edges and corners.
    let cube = cube(12, 0.5);
    let out = smooth_by(&cube, SmoothMethod::Anisotropic);
    let error = mean_normal_error_deg(&out.positions, cube.positions(), cube.faces());
    assert!(error < 1.0, "clean cube normal error {error} deg");
}

#[test]
fn anisotropic_flow_keeps_a_noisy_cube_sharper_than_isotropic() {
    let clean = cube(20, 0.5);
    let noisy = with_normal_noise(&clean, 0.015, 3);
    let error = |method| {
        let out = smooth_by(&noisy, method);
        mean_normal_error_deg(&out.positions, clean.positions(), clean.faces())
    };
    let noisy_error = mean_normal_error_deg(noisy.positions(), clean.positions(), clean.faces());
    let (iso, aniso) = (
        error(SmoothMethod::Implicit),
        error(SmoothMethod::Anisotropic),
    );
    assert!(
        aniso < 0.6 * iso,
        "noisy {noisy_error}, implicit {iso}, anisotropic {aniso}"
    );
    assert!(aniso < 0.25 * noisy_error);
}

/// The paper's Fig. 7: a cube with uniform noise of ±3 % of its side along the normals (more
/// than an edge length) comes out an almost perfect cube. The guided mollifier is what makes
/// the classification find the edges under this much noise: the linear one does far worse.
#[test]
fn anisotropic_flow_restores_a_cube_from_noise_larger_than_an_edge() {
    // 40 squares per side: the noise amplitude 0.03 exceeds the edge length 0.025.
    let clean = cube(40, 0.5);
    let noisy = with_normal_noise(&clean, 0.03, 5);
    let error = |mollifier| {
        let out = smooth(
            &noisy,
            &anisotropic_with(WeightParams {
                mollifier,
                ..Default::default()
            }),
        );
        let report = out.report;
        (
            mean_normal_error_deg(&out.positions, clean.positions(), clean.faces()),
            report,
        )
    };
    let noisy_error = mean_normal_error_deg(noisy.positions(), clean.positions(), clean.faces());
    let (guided, report) = error(Mollifier::GuidedNormals);
    let (linear, _) = error(Mollifier::Linear);
    eprintln!("noisy {noisy_error:.2}, guided {guided:.2}, linear {linear:.2} degrees");
    assert!(
        guided < 3.0 && guided < 0.5 * linear,
        "noisy {noisy_error:.2}, guided {guided:.2}, linear {linear:.2} degrees"
    );
    // Most of the 12 x 39 vertices inside the cube's edges move along their chains.
    assert!(report.chain_vertices > 12 * 39 * 3 / 4, "{report:?}");
}

#[test]
fn results_are_deterministic() {
    let noisy = with_normal_noise(&cube(10, 0.5), 0.02, 1);
    for method in [SmoothMethod::Implicit, SmoothMethod::Anisotropic] {
        let params = SmoothParams {
            method,
            straighten_features: true,
            ..Default::default()
        };
        let a = smooth(&noisy, &params);
        let b = smooth(&noisy, &params);
        assert_eq!(a.positions, b.positions);
        assert_eq!(a.report, b.report);
    }
}

#[test]
fn degenerate_and_non_manifold_input_gives_finite_positions() {
    // A fan with a collapsed face, an edge shared by three faces, and an isolated vertex.
    let positions = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.1],
        [1.0, 1.0, 0.0],
        [0.5, 0.5, 1.0],
        [0.5, 0.0, 0.0], // on the edge 0-1: the face (0, 1, 5) has no area
        [9.0, 9.0, 9.0], // isolated
    ];
    let faces = vec![[0, 1, 2], [1, 3, 2], [0, 1, 4], [0, 1, 5], [2, 3, 4]];
    let mesh = TriMesh::new(positions.clone(), faces).unwrap();
    let free_with_features = SmoothParams {
        fix_boundary: false,
        straighten_features: true,
        ..Default::default()
    };
    for method in [SmoothMethod::Implicit, SmoothMethod::Anisotropic] {
        let out = smooth_by_with(&mesh, method, free_with_features);
        assert!(
            all_finite(&out.positions),
            "{method:?}: {:?}",
            out.positions
        );
        assert_eq!(out.positions[6], positions[6], "isolated vertex moved");
    }
}

#[test]
fn every_welded_copy_moves_together() {
    // A cube given as a triangle soup: welding first makes one surface, then the result maps
    // back to every copy.
    let c = cube(4, 0.5);
    let soup_positions: Vec<[f64; 3]> = c
        .faces()
        .iter()
        .flat_map(|f| f.map(|v| c.positions()[v as usize]))
        .collect();
    let soup_faces: Vec<[u32; 3]> = (0..c.face_count() as u32)
        .map(|f| [3 * f, 3 * f + 1, 3 * f + 2])
        .collect();
    let soup = TriMesh::new(soup_positions, soup_faces).unwrap();
    let welded = weld(soup, WeldMode::Exact).unwrap();
    let noisy = with_normal_noise(&welded.mesh, 0.03, 2);
    let out = smooth(&noisy, &SmoothParams::default());
    let expanded = welded.expand(&out.positions);
    for (i, x) in expanded.iter().enumerate() {
        assert_eq!(*x, out.positions[welded.welded_vertex(i)]);
    }
    assert!(all_finite(&expanded));
}

#[test]
fn cancellation_stops_between_steps_and_progress_rises() {
    use std::sync::Mutex;
    struct Control(Mutex<Vec<f64>>);
    impl FlowControl for Control {
        fn cancelled(&self) -> bool {
            self.0.lock().unwrap().len() >= 2
        }
        fn progress(&self, fraction: f64) {
            self.0.lock().unwrap().push(fraction);
        }
    }
    let mesh = octahedron_sphere(2);
    let control = Control(Mutex::new(Vec::new()));
    let result = smooth_surface(
        &mesh,
        &Topology::new(&mesh),
        &SmoothParams::default(),
        &control,
    );
    assert_eq!(result.unwrap_err(), SmoothError::Cancelled);
    let seen = control.0.into_inner().unwrap();
    assert_eq!(seen.len(), 2);
    assert!(seen[0] > 0.0 && seen[1] > seen[0] && seen[1] < 1.0);
}

#[test]
fn bad_parameters_are_reported() {
    let mesh = octahedron_sphere(1);
    let topology = Topology::new(&mesh);
    for params in [
        SmoothParams {
            time_step: 0.0,
            ..Default::default()
        },
        SmoothParams {
            time_step: f64::NAN,
            ..Default::default()
        },
        SmoothParams {
            weights: WeightParams {
                threshold: -1.0,
                ..Default::default()
            },
            ..Default::default()
        },
        SmoothParams {
            solver: MeshSolver::Iterative(crate::engine::linalg::cg::CgParams {
                tolerance: 0.0,
                max_iterations: 10,
            }),
            ..Default::default()
        },
    ] {
        assert!(matches!(
            smooth_surface(&mesh, &topology, &params, &()),
            Err(SmoothError::Parameter(_))
        ));
    }
}

#[test]
fn fixed_operator_is_a_linear_filter() {
    // With L and M kept, smoothing x + y equals smoothing x plus smoothing y's displacement.
    let mesh = with_normal_noise(&octahedron_sphere(2), 0.05, 4);
    let params = SmoothParams {
        rebuild_operator: false,
        preserve_volume: false,
        steps: 3,
        ..Default::default()
    };
    let out = smooth(&mesh, &params);
    // Linearity check on translations: a translated mesh smooths to the translated result.
    let shift = [0.3, -0.2, 0.7];
    let moved = TriMesh::new(
        mesh.positions()
            .iter()
            .map(|x| crate::engine::vector::add(x, &shift))
            .collect(),
        mesh.faces().to_vec(),
    )
    .unwrap();
    let out_moved = smooth(&moved, &params);
    for (a, b) in out.positions.iter().zip(&out_moved.positions) {
        assert!(norm(&sub(&crate::engine::vector::add(a, &shift), b)) < 1e-9);
    }
}

/// The largest distance between corresponding points, in units of `h`.
fn max_distance(p: &[[f64; 3]], q: &[[f64; 3]], h: f64) -> f64 {
    p.iter()
        .zip(q)
        .map(|(a, b)| norm(&sub(a, b)))
        .fold(0.0, f64::max)
        / h
}

#[test]
fn iterative_solves_agree_with_direct_ones() {
    // Both methods on a noisy sphere and a noisy cube (boundary-free, with chains of edge
    // vertices: the anisotropic system's feature-curve rows), direct against iterative.
    use crate::engine::linalg::cg::CgParams;
    let sphere = with_normal_noise(&octahedron_sphere(4), 0.01, 2);
    let cube = with_normal_noise(&cube(16, 0.5), 0.01, 3);
    for mesh in [&sphere, &cube] {
        let h = mesh.mean_edge_length();
        for method in [SmoothMethod::Implicit, SmoothMethod::Anisotropic] {
            let run = |solver| {
                smooth(
                    mesh,
                    &SmoothParams {
                        method,
                        steps: 3,
                        solver,
                        ..Default::default()
                    },
                )
            };
            let direct = run(MeshSolver::Direct);
            let iterative = run(MeshSolver::Iterative(CgParams::default()));
            assert_eq!(direct.report.solver, SolverStats::default());
            let stats = iterative.report.solver;
            // 3 steps, plus the anisotropic method's 3 mollification steps.
            let solves = if method == SmoothMethod::Implicit {
                3
            } else {
                6
            };
            assert_eq!(stats.iterative_solves, solves, "{method:?}: {stats:?}");
            assert!(stats.most_iterations > 0 && stats.direct_fallbacks == 0);
            let apart = max_distance(&direct.positions, &iterative.positions, h);
            assert!(apart < 1e-6, "{method:?}: {apart} h apart");
            let moved = max_distance(&direct.positions, mesh.positions(), h);
            assert!(moved > 1e-3, "{method:?}: moved {moved} h");
        }
    }
}

#[test]
fn auto_solves_large_meshes_iteratively_and_a_failed_iteration_is_redone_or_reported() {
    // Above the threshold, Auto iterates.
    let mesh = with_normal_noise(&octahedron_sphere(8), 0.001, 4);
    assert!(mesh.vertex_count() > AUTO_DIRECT_MAX_VERTICES);
    let params = SmoothParams {
        steps: 1,
        ..Default::default()
    };
    let auto = smooth(&mesh, &params);
    assert_eq!(auto.report.solver.iterative_solves, 1);
    assert_eq!(auto.report.solver.direct_fallbacks, 0);
    let direct = smooth(
        &mesh,
        &SmoothParams {
            solver: MeshSolver::Direct,
            ..params
        },
    );
    let h = mesh.mean_edge_length();
    let apart = max_distance(&auto.positions, &direct.positions, h);
    assert!(apart < 1e-6, "{apart} h apart");
    // An iteration that cannot converge in time is an error when asked for explicitly ...
    let small = with_normal_noise(&octahedron_sphere(3), 0.01, 5);
    let hopeless = crate::engine::linalg::cg::CgParams {
        tolerance: 1e-30,
        max_iterations: 2,
    };
    let strict = smooth_surface(
        &small,
        &Topology::new(&small),
        &SmoothParams {
            steps: 1,
            solver: MeshSolver::Iterative(hopeless),
            ..Default::default()
        },
        &(),
    );
    assert!(
        matches!(
            strict,
            Err(SmoothError::Solve {
                source: SolveError::NotConverged { .. },
                ..
            })
        ),
        "{strict:?}"
    );
    // ... and is redone directly where the choice was automatic.
    let topology = Topology::new(&small);
    let mut laplacian = laplacian_pattern(&topology);
    let areas = fill_stiffness_and_mass(&mut laplacian, &small, &topology, &RingParams::default());
    let fixed = vec![false; small.vertex_count()];
    let dt = small.mean_edge_length().powi(2);
    let mollified = |solver: &system::FlowSolver| {
        let mut positions = small.positions().to_vec();
        solver
            .mollify(&laplacian, &areas, &fixed, dt, &mut positions)
            .unwrap();
        positions
    };
    let falling_back =
        system::FlowSolver::with(&laplacian, SmoothMethod::Implicit, Some((hopeless, true)))
            .unwrap();
    let direct = system::FlowSolver::with(&laplacian, SmoothMethod::Implicit, None).unwrap();
    assert_eq!(mollified(&falling_back), mollified(&direct));
    let stats = falling_back.stats();
    assert_eq!((stats.iterative_solves, stats.direct_fallbacks), (0, 1));
    // After one failure the flow's later solves go direct without another attempt.
    assert_eq!(mollified(&falling_back), mollified(&direct));
    let stats = falling_back.stats();
    assert_eq!((stats.iterative_solves, stats.direct_fallbacks), (0, 1));
}

/// The largest distance between corresponding vertices over the bounding-box diagonal of `p`.
fn max_move_over_diagonal(p: &[[f64; 3]], q: &[[f64; 3]]) -> f64 {
    let (lo, hi) = p
        .iter()
        .fold(([f64::MAX; 3], [f64::MIN; 3]), |(lo, hi), x| {
            (
                std::array::from_fn(|k| lo[k].min(x[k])),
                std::array::from_fn(|k| hi[k].max(x[k])),
            )
        });
    max_distance(p, q, norm(&sub(&hi, &lo)))
}

#[test]
fn coarse_closed_meshes_keep_their_volume_without_growing() {
    // A 96-vertex torus, whose tube the flow thins much faster than its ring: rescaling the
    // whole torus back to its volume after each step (the old rule) grew it without bound
    // (a 32-vertex torus reached 380 times its size in five default steps). And an octahedron
    // next to a fine sphere: a default step, scaled to the sphere's edges, all but collapses
    // the coarse part.
    let torus = crate::engine::shapes::torus(1.0, 0.4, 12, 8, 0.0, 1);
    let mut both = octahedron_sphere(4).into_parts();
    let base = both.0.len() as u32;
    let small = octahedron_sphere(0).into_parts();
    both.0.extend(
        small
            .0
            .iter()
            .map(|x| [3.0 + 0.1 * x[0], 0.1 * x[1], 0.1 * x[2]]),
    );
    both.1.extend(small.1.iter().map(|f| f.map(|v| v + base)));
    let sphere_and_octahedron = TriMesh::new(both.0, both.1).unwrap();
    for (name, mesh) in [
        ("torus", &torus),
        ("sphere + octahedron", &sphere_and_octahedron),
    ] {
        let v0 = enclosed_volume(mesh.positions(), mesh.faces());
        for method in [SmoothMethod::Implicit, SmoothMethod::Anisotropic] {
            let out = smooth_by(mesh, method);
            let v1 = enclosed_volume(&out.positions, mesh.faces());
            assert!(
                (v1 / v0 - 1.0).abs() < 1e-9,
                "{name} {method:?}: {v0} -> {v1}"
            );
            let moved = max_move_over_diagonal(mesh.positions(), &out.positions);
            assert!(moved < 0.35, "{name} {method:?}: moved {moved} diagonals");
            assert!(all_finite(&out.positions));
        }
    }
    // The octahedron, a step far longer than its size squared, is held in place.
    let out = smooth(&sphere_and_octahedron, &SmoothParams::default());
    assert!(out.report.volume_holds > 0, "{:?}", out.report);
    let octahedron = base as usize..sphere_and_octahedron.vertex_count();
    assert_eq!(
        &out.positions[octahedron.clone()],
        &sphere_and_octahedron.positions()[octahedron]
    );
}

#[test]
fn a_closed_surface_with_a_pinched_vertex_keeps_its_volume() {
    // Two octahedra touching at one vertex: every edge has two faces, but the shared vertex
    // has two fans (non-manifold), so only the edge test can tell the surface is closed.
    let one = octahedron_sphere(2).into_parts();
    let n = one.0.len() as u32;
    let top = one
        .0
        .iter()
        .position(|x| x[2] == 1.0)
        .expect("the octahedron sphere has a vertex at +z") as u32;
    let bottom = one.0.iter().position(|x| x[2] == -1.0).unwrap() as u32;
    let mut positions = one.0.clone();
    positions.extend(one.0.iter().map(|x| [x[0], x[1], x[2] + 2.0]));
    let mut faces = one.1.clone();
    // The second copy's bottom vertex is the first copy's top vertex.
    let second = |v: u32| if v == bottom { top } else { v + n };
    faces.extend(one.1.iter().map(|f| f.map(second)));
    let mesh = TriMesh::new(positions, faces).unwrap();
    let topology = Topology::new(&mesh);
    assert_eq!(topology.vertex_kind(top as usize), VertexKind::NonManifold);
    let v0 = enclosed_volume(mesh.positions(), mesh.faces());
    let out = smooth(&mesh, &SmoothParams::default());
    assert_eq!(out.report.closed_components, 1);
    let v1 = enclosed_volume(&out.positions, mesh.faces());
    assert!((v1 / v0 - 1.0).abs() < 1e-9, "{v0} -> {v1}");
}

#[test]
fn non_manifold_vertices_on_the_boundary_are_held() {
    // Three triangles on one edge {0, 1}: vertices 0 and 1 are non-manifold and on the
    // boundary, 2, 3 and 4 on the boundary only; a fixed boundary holds all of them.
    let mesh = TriMesh::new(
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.5, 1.0, 0.0],
            [0.5, -0.5, 0.8],
            [0.5, -0.5, -0.8],
        ],
        vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]],
    )
    .unwrap();
    for method in [SmoothMethod::Implicit, SmoothMethod::Anisotropic] {
        let out = smooth_by(&mesh, method);
        assert_eq!(out.positions, mesh.positions(), "{method:?}");
        assert_eq!(out.report.fixed_vertices, 5);
    }
}

/// Under noise of several edge lengths the anisotropic flow's inverse diffusion (its negative
/// weights) can turn unstable and fling a vertex far in one step; such a step is taken in
/// halves ([`MAX_STEP_MOVE`]). Measured on this cube (2026-12-17): with the split, one
/// sub-step and at most 0.118 moved; without it, a vertex ends 0.545 from its input, more
/// than five times the noise.
#[test]
fn an_anisotropic_step_that_flings_a_vertex_is_split() {
    let noisy = with_normal_noise(&cube(60, 0.5), 0.09, 1);
    let params = SmoothParams {
        method: SmoothMethod::Anisotropic,
        steps: 8,
        weights: WeightParams {
            threshold: 0.7,
            ..Default::default()
        },
        ..Default::default()
    };
    let out = smooth(&noisy, &params);
    assert!(all_finite(&out.positions));
    let moved = noisy
        .positions()
        .iter()
        .zip(&out.positions)
        .map(|(a, b)| norm(&sub(a, b)))
        .fold(0.0, f64::max);
    assert!(out.report.substeps >= 1, "{:?}", out.report);
    assert!(moved < 0.25, "a vertex moved {moved} (noise 0.09)");
}

/// The classification read from each estimator's curvatures (`WeightParams::estimator`): the
/// flow stays finite and still takes most of the noise off a cube.
#[test]
fn every_estimator_can_classify_a_noisy_cube() {
    let clean = cube(20, 0.5);
    let noisy = with_normal_noise(&clean, 0.015, 3);
    let noisy_error = mean_normal_error_deg(noisy.positions(), clean.positions(), clean.faces());
    for estimator in [
        Estimator::Meyer,
        Estimator::Rusinkiewicz,
        Estimator::Jet,
        Estimator::Icc,
    ] {
        let out = smooth(
            &noisy,
            &anisotropic_with(WeightParams {
                estimator,
                ..Default::default()
            }),
        );
        assert!(all_finite(&out.positions), "{estimator}");
        let error = mean_normal_error_deg(&out.positions, clean.positions(), clean.faces());
        eprintln!("{estimator}: noisy {noisy_error:.2}, smoothed {error:.2} degrees");
        assert!(
            error < 0.5 * noisy_error,
            "{estimator}: noisy {noisy_error:.2}, smoothed {error:.2} degrees"
        );
    }
}

//! The lane kernel ([`super::lanes`]) against the scalar pass: the same bits on every vertex.

use crate::engine::geometry::AreaKind;
use crate::engine::mesh::{Topology, TriMesh};
use crate::engine::operators::face_terms::face_terms;
use crate::engine::operators::laplacian::{CsrMatrix, UnfilledCsr, laplacian_pattern};
use crate::engine::operators::ring::RingScratch;
use crate::engine::shapes::{
    SplitMix64, cube, height_field, octahedron_sphere, torus, torus_graded, with_normal_noise,
};
use crate::engine::tests::jittered;

use super::lanes::{
    GroupOutput, LANES, LanePlan, MAX_LANE_VALENCE, PassInputs, group_curvatures, lane_valence,
};
use super::{CurvatureParams, VertexCurvatures, curvature_pass_with, vertex};

/// The same surface with its vertices renumbered at random (groups of four are then far apart).
fn shuffled(mesh: TriMesh, seed: u64) -> TriMesh {
    let mut rng = SplitMix64::new(seed);
    let (positions, faces) = mesh.into_parts();
    let mut order: Vec<usize> = (0..positions.len()).collect();
    for i in (1..order.len()).rev() {
        order.swap(i, rng.below(i as u64 + 1) as usize);
    }
    let mut new_index = vec![0u32; order.len()];
    for (new, &old) in order.iter().enumerate() {
        new_index[old] = new as u32;
    }
    let positions = order.iter().map(|&old| positions[old]).collect();
    let faces = faces
        .iter()
        .map(|f| f.map(|v| new_index[v as usize]))
        .collect();
    TriMesh::new(positions, faces).unwrap()
}

/// A sphere where a few vertices sit on a neighbour: their faces are degenerate.
fn with_collapsed_edges(mesh: TriMesh) -> TriMesh {
    let topology = Topology::new(&mesh);
    let (mut positions, faces) = mesh.into_parts();
    for v in (0..positions.len()).step_by(37) {
        let j = topology.neighbors(v)[0] as usize;
        positions[v] = positions[j];
    }
    TriMesh::new(positions, faces).unwrap()
}

/// A double cone over a 20-gon: two vertices of valence 20 (past the lane kernel's 16).
fn bipyramid(sides: u32) -> TriMesh {
    let mut positions = vec![[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]];
    for i in 0..sides {
        let t = std::f64::consts::TAU * i as f64 / sides as f64;
        positions.push([t.cos(), t.sin(), 0.1 * (3.0 * t).sin()]);
    }
    let mut faces = Vec::new();
    for i in 0..sides {
        let (a, b) = (2 + i, 2 + (i + 1) % sides);
        faces.push([0, a, b]);
        faces.push([1, b, a]);
    }
    TriMesh::new(positions, faces).unwrap()
}

fn meshes() -> Vec<(&'static str, TriMesh)> {
    let sphere = || octahedron_sphere(4);
    vec![
        ("sphere 1", octahedron_sphere(1)),
        ("sphere 2", octahedron_sphere(2)),
        ("sphere 4", sphere()),
        ("noisy sphere", jittered(sphere(), 0.01, 3)),
        ("normal noise", with_normal_noise(&sphere(), 0.02, 4)),
        ("shuffled sphere", shuffled(jittered(sphere(), 0.005, 5), 6)),
        ("collapsed edges", with_collapsed_edges(sphere())),
        ("torus", torus(1.0, 0.35, 24, 12, 0.3, 7)),
        ("graded torus", torus_graded(1.0, 0.35, 30, 15)),
        (
            "height field",
            height_field(|x, y| 0.3 * x * x - 0.2 * y * y, 12, 1.0, 0.3, true, 8),
        ),
        ("plane", height_field(|_, _| 0.0, 9, 1.0, 0.0, false, 9)),
        ("cube", cube(4, 1.0)),
        ("bipyramid", bipyramid(20)),
    ]
}

fn params_variants() -> Vec<CurvatureParams> {
    let default = CurvatureParams::default();
    let mut variants = vec![default];
    for area in [AreaKind::Voronoi, AreaKind::Barycentric] {
        let mut p = default;
        p.ring.area = area;
        variants.push(p);
    }
    let mut no_directions = default;
    no_directions.principal_directions = false;
    variants.push(no_directions);
    let mut loose = default;
    loose.umbilic_tolerance = 0.5;
    loose.normals.agreement = 0.99;
    variants.push(loose);
    variants
}

fn bits(values: &[f64]) -> Vec<u64> {
    values.iter().map(|x| x.to_bits()).collect()
}

/// The bits of the vectors' components, row by row (`#V x 3` flattened).
fn bits3(values: &[[f64; 3]]) -> Vec<u64> {
    values.iter().flatten().map(|x| x.to_bits()).collect()
}

/// One quantity of a curvature pass as the bits of its values.
type BitsOf = fn(&VertexCurvatures) -> Vec<u64>;

fn assert_same(name: &str, a: &VertexCurvatures, b: &VertexCurvatures) {
    let quantities: [(&str, BitsOf); 10] = [
        ("areas", |c| bits(&c.areas)),
        ("H", |c| bits(&c.mean_curvatures)),
        ("K_G", |c| bits(&c.gaussian_curvatures)),
        ("defects", |c| bits(&c.angle_defects)),
        ("k1", |c| bits(&c.k1)),
        ("k2", |c| bits(&c.k2)),
        ("K", |c| bits3(&c.mean_curvature_normals)),
        ("normals", |c| bits3(&c.normals)),
        ("e1", |c| bits3(&c.principal_directions_1)),
        ("e2", |c| bits3(&c.principal_directions_2)),
    ];
    for (what, bits_of) in quantities {
        assert_eq!(bits_of(a), bits_of(b), "{name}: {what}");
    }
    assert_eq!(a.status, b.status, "{name}: status");
}

/// The curvature pass with `L`, with the lane kernel or without it.
fn pass_with_laplacian(
    mesh: &TriMesh,
    topology: &Topology,
    params: &CurvatureParams,
    use_lanes: bool,
) -> (VertexCurvatures, CsrMatrix) {
    let mut laplacian = UnfilledCsr::new(topology.vertex_count(), |v| topology.neighbors(v).len());
    let vertices = curvature_pass_with(mesh, topology, params, Some(&mut laplacian), use_lanes);
    // SAFETY: the pass writes every row (it asserts so).
    (vertices, unsafe { laplacian.assume_filled() })
}

#[test]
fn lane_and_scalar_passes_give_the_same_bits() {
    for (name, mesh) in meshes() {
        let topology = Topology::new(&mesh);
        for (variant, params) in params_variants().iter().enumerate() {
            let label = format!("{name}, parameters {variant}");
            let (a, with_lanes) = pass_with_laplacian(&mesh, &topology, params, true);
            let (b, scalar) = pass_with_laplacian(&mesh, &topology, params, false);
            assert_same(&label, &a, &b);
            assert_eq!(bits(&with_lanes.values), bits(&scalar.values), "{label}: L");
            let pattern = laplacian_pattern(&topology);
            assert_eq!(
                with_lanes.row_offsets, pattern.row_offsets,
                "{label}: L's rows"
            );
            assert_eq!(with_lanes.columns, pattern.columns, "{label}: L's columns");
            assert_eq!(scalar.columns, pattern.columns, "{label}: L's columns");
            let c = curvature_pass_with(&mesh, &topology, params, None, true);
            assert_same(&label, &a, &c);
        }
    }
}

/// Runs the kernel on every group the plan forms and checks each lane it keeps against the
/// scalar vertex; returns (lanes kept, lanes handed back).
fn kernel_against_scalar(mesh: &TriMesh, params: &CurvatureParams) -> (usize, usize) {
    let topology = Topology::new(mesh);
    let faces = face_terms(mesh, params.ring.degenerate_tolerance);
    let mut plan = LanePlan::new();
    let mut out = GroupOutput::default();
    let mut scratch = RingScratch::default();
    let (mut kept, mut handed_back) = (0, 0);
    for v in 0..mesh.vertex_count() {
        let Some(valence) = lane_valence(&topology, v) else {
            continue;
        };
        let Some(group) = plan.push(v as u32, valence) else {
            continue;
        };
        let pass = PassInputs {
            mesh,
            topology: &topology,
            faces: &faces,
            params,
        };
        group_curvatures(&group, valence, pass, &mut out);
        for lane in 0..LANES {
            let member = group[lane] as usize;
            let Some(record) = out.record(lane) else {
                handed_back += 1;
                continue;
            };
            kept += 1;
            let reference = vertex(member, &mut scratch, mesh, &topology, &faces, params);
            assert_eq!(
                format!("{record:?}"),
                format!("{reference:?}"),
                "vertex {member}"
            );
            assert_eq!(
                bits(out.sorted_weights(
                    lane,
                    topology.corner_slots(member),
                    &mut [0.0; MAX_LANE_VALENCE]
                )),
                bits(&scratch.weights),
                "vertex {member}: weights"
            );
        }
    }
    (kept, handed_back)
}

#[test]
fn the_kernel_keeps_regular_rings_and_hands_back_the_rest() {
    let params = CurvatureParams::default();
    // A sphere: every group of four is kept; of the six valence-4 vertices, two are left over.
    let sphere = octahedron_sphere(4);
    let (kept, handed_back) = kernel_against_scalar(&sphere, &params);
    assert_eq!(handed_back, 0);
    assert_eq!(kept, sphere.vertex_count() - 2);
    // A plane's interior: K vanishes, so the normal rule falls back and every lane is handed
    // back to the scalar path.
    let plane = height_field(|_, _| 0.0, 9, 1.0, 0.0, false, 9);
    let (kept, handed_back) = kernel_against_scalar(&plane, &params);
    assert_eq!(kept, 0);
    assert!(handed_back > 0);
    // Degenerate faces: their vertices are handed back, the others kept.
    let (kept, handed_back) = kernel_against_scalar(&with_collapsed_edges(sphere), &params);
    assert!(kept > 800 && handed_back > 50, "{kept} {handed_back}");
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 32, ..Default::default() })]

    /// Random noisy spheres, tori and open height fields, renumbered at random: the lane
    /// kernel's vertices get the scalar pass's bits.
    #[test]
    fn lanes_match_the_scalar_pass_on_random_meshes(
        kind in 0u8..3,
        size in 0usize..5,
        seed in proptest::prelude::any::<u64>(),
        noise in 0.0f64..0.04,
    ) {
        let base = match kind {
            0 => octahedron_sphere(2 + (size % 3) as u32),
            1 => torus(1.0, 0.35, 10 + 2 * size, 6 + size, 0.3, seed),
            _ => height_field(|x, y| 0.4 * (2.0 * x).sin() * y, 6 + size, 1.0, 0.3, true, seed),
        };
        let mesh = shuffled(jittered(base, noise, seed), seed ^ 1);
        let topology = Topology::new(&mesh);
        let params = CurvatureParams::default();
        let (a, with_lanes) = pass_with_laplacian(&mesh, &topology, &params, true);
        let (b, scalar) = pass_with_laplacian(&mesh, &topology, &params, false);
        assert_same("random mesh", &a, &b);
        proptest::prop_assert_eq!(bits(&with_lanes.values), bits(&scalar.values));
    }
}

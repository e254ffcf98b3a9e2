//! The topology's unit tests: small meshes with known counts, the classification's fast
//! path against its general path, and the parallel component count against a serial oracle.

use super::classify::{
    ChunkTopology, FAST_FAN, VertexOut, classify_closed_fan, classify_general, pack_ring,
};
use super::union_find::count_components;
use super::*;
use crate::engine::mesh::TriMesh;
use crate::engine::tests::UNIT_SQUARE;

fn tetrahedron() -> TriMesh {
    TriMesh::new(
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ],
        vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]],
    )
    .unwrap()
}

#[test]
fn closed_tetrahedron() {
    let t = Topology::new(&tetrahedron());
    assert_eq!(t.counts().edges, 6);
    assert_eq!(t.counts().euler_characteristic(), 2);
    assert_eq!(t.counts().boundary_loops, 0);
    assert_eq!(t.counts().components, 1);
    assert!(t.counts().is_oriented_manifold());
    assert!(t.vertex_kinds().iter().all(|k| *k == VertexKind::Interior));
    assert_eq!(t.neighbors(0), &[1, 2, 3]);
    // Fan order from the corner after neighbour 1: face 0 (1 -> 2), face 3 (2 -> 3), face
    // 1 (3 -> 1); slots are positions in the neighbour list.
    assert_eq!(t.corners(0), &[0, 9, 3]);
    assert_eq!(t.corner_slots(0), &[[1, 0], [2, 1], [0, 2]]);
    assert!(t.is_fan_ordered(0));
}

#[test]
fn open_fan_and_isolated_vertex() {
    // Two triangles sharing an edge plus one unused vertex.
    let mut positions = UNIT_SQUARE.to_vec();
    positions.push([5.0; 3]);
    let m = TriMesh::new(positions, vec![[0, 1, 2], [0, 2, 3]]).unwrap();
    let t = Topology::new(&m);
    assert_eq!(t.counts().edges, 5);
    assert_eq!(t.counts().boundary_edges, 4);
    assert_eq!(t.counts().boundary_loops, 1);
    assert_eq!(t.counts().isolated_vertices, 1);
    assert_eq!(t.counts().components, 1);
    assert_eq!(t.counts().euler_characteristic(), 1);
    assert_eq!(t.vertex_kind(0), VertexKind::Boundary);
    assert_eq!(t.vertex_kind(4), VertexKind::Isolated);
    assert!(t.vertex_status()[4].contains(VertexStatus::ISOLATED));
}

#[test]
fn non_manifold_edge_pinch_and_flipped_face() {
    // Three triangles on edge (0, 1).
    let m = TriMesh::new(
        vec![
            [0.0; 3],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
        ],
        vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]],
    )
    .unwrap();
    let t = Topology::new(&m);
    assert_eq!(t.counts().non_manifold_edges, 1);
    assert_eq!(t.vertex_kind(0), VertexKind::NonManifold);
    assert_eq!(t.vertex_kind(2), VertexKind::Boundary);

    // Two triangles touching at one vertex only (a bow tie).
    let m = TriMesh::new(
        vec![
            [0.0; 3],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [-1.0, 0.0, 0.0],
            [-1.0, -1.0, 0.0],
        ],
        vec![[0, 1, 2], [0, 3, 4]],
    )
    .unwrap();
    let t = Topology::new(&m);
    assert_eq!(t.vertex_kind(0), VertexKind::NonManifold);
    assert_eq!(t.counts().non_manifold_vertices, 1);
    assert_eq!(t.counts().components, 1);

    // A square with one triangle wound the other way.
    let m = TriMesh::new(UNIT_SQUARE.to_vec(), vec![[0, 1, 2], [0, 3, 2]]).unwrap();
    let t = Topology::new(&m);
    assert_eq!(t.counts().inconsistent_edges, 1);
    assert!(t.vertex_status()[0].contains(VertexStatus::INCONSISTENT_ORIENTATION));
    assert!(!t.vertex_status()[1].contains(VertexStatus::INCONSISTENT_ORIENTATION));
}

/// What a classification of vertex `v` with the given ring writes: whether the path
/// took the vertex, its neighbours, slots, kind, status and owned edges.
type Classified = (
    bool,
    Vec<u32>,
    Vec<[u16; 2]>,
    VertexKind,
    VertexStatus,
    usize,
);

/// Classifies one vertex by the fast path (`fast`) or the general one. The slots come back
/// in the input's corner order (the fast path's fan order undone), after checking that the
/// fast path left the corners in fan order.
fn classify(v: u32, ring: &[u64], fast: bool) -> Classified {
    if !fast || ring.len() > FAST_FAN {
        return classify_with(v, ring, None, fast);
    }
    // The fast path reads FAST_FAN entries where the array has them: the lanes past the
    // ring (here other vertices' entries, made up) must not change the result.
    let mut window = [pack_ring([u32::MAX - 3, v ^ 5]); FAST_FAN];
    window[..ring.len()].copy_from_slice(ring);
    let padded = classify_with(v, ring, Some(&window), fast);
    assert_eq!(
        padded,
        classify_with(v, ring, None, fast),
        "padded and exact rings"
    );
    padded
}

fn classify_with(v: u32, ring: &[u64], padded: Option<&[u64; FAST_FAN]>, fast: bool) -> Classified {
    let mut slots = vec![[0u16; 2]; ring.len()];
    let mut corners: Vec<u32> = (0..ring.len() as u32).collect();
    let (mut kind, mut status) = (VertexKind::Isolated, VertexStatus::ISOLATED);
    let mut out = ChunkTopology::default();
    let mut vertex_out = VertexOut {
        corners: &mut corners,
        corner_slots: &mut slots,
        kind: &mut kind,
        status: &mut status,
    };
    let hit = if fast {
        classify_closed_fan(v, ring, padded, &mut vertex_out, &mut out)
    } else {
        let (mut uses, mut fans) = (Vec::new(), Vec::new());
        classify_general(v, ring, &mut uses, &mut fans, &mut vertex_out, &mut out);
        true
    };
    if fast && hit {
        let k = slots.len();
        assert_eq!(
            slots[0][1], 0,
            "the fan starts after the smallest neighbour"
        );
        for t in 0..k {
            assert_eq!(slots[t][1], slots[(t + k - 1) % k][0], "fan order at {t}");
        }
        let mut input_order = vec![[0u16; 2]; k];
        for (&c, &slot) in corners.iter().zip(&slots) {
            input_order[c as usize] = slot;
        }
        slots = input_order;
    } else {
        assert!(corners.iter().copied().eq(0..ring.len() as u32));
    }
    (hit, out.neighbors, slots, kind, status, out.edges)
}

#[test]
fn closed_fan_fast_path_agrees_with_the_general_path() {
    use crate::engine::shapes::{octahedron_sphere, torus};
    for mesh in [
        octahedron_sphere(3),
        torus(2.0, 0.5, 12, 7, 0.3, 4),
        tetrahedron(),
    ] {
        let t = Topology::new(&mesh);
        let mut fast_hits = 0;
        for v in 0..mesh.vertex_count() {
            // [next, previous] of each corner, from the faces.
            let ring: Vec<u64> = t
                .corners(v)
                .iter()
                .map(|&c| {
                    let f = mesh.faces()[c as usize / 3];
                    let k = c as usize % 3;
                    pack_ring([f[(k + 1) % 3], f[(k + 2) % 3]])
                })
                .collect();
            let general = classify(v as u32, &ring, false);
            let fast = classify(v as u32, &ring, true);
            if fast.0 {
                fast_hits += 1;
                assert_eq!(fast, general);
            }
            assert_eq!(t.neighbors(v), &general.1[..]);
            assert_eq!(t.corner_slots(v), &general.2[..]);
        }
        assert_eq!(
            fast_hits,
            mesh.vertex_count(),
            "every vertex of a closed mesh is a closed fan"
        );
    }
}

#[test]
fn closed_fan_fast_path_takes_exactly_the_closed_fans() {
    // Random rings: closed fans in shuffled corner order (which the fast path must take),
    // and fans broken in every way (open, pinched into two cycles, an edge with one or
    // three faces, a flipped corner, repeated vertices), which it must leave to the general
    // path, or agree with it.
    let mut rng = crate::engine::shapes::SplitMix64::new(11);
    let v = 1000u32;
    let mut taken = 0;
    for case in 0..20_000 {
        let k = 3 + (rng.next_u64() % 16) as usize;
        // Distinct neighbours, some above v and some below.
        let mut ids: Vec<u32> = Vec::new();
        while ids.len() < k {
            let id = 990 + (rng.next_u64() % 24) as u32;
            if id != v && !ids.contains(&id) {
                ids.push(id);
            }
        }
        let cycle = |ids: &[u32]| -> Vec<[u32; 2]> {
            (0..ids.len())
                .map(|i| [ids[(i + 1) % ids.len()], ids[i]])
                .collect()
        };
        let mut corners = match case % 6 {
            0 | 1 => cycle(&ids),
            // Two closed fans sharing the vertex (a pinch).
            2 if k >= 6 => {
                let mut c = cycle(&ids[..3]);
                c.extend(cycle(&ids[3..]));
                c
            }
            // An open fan: one corner missing.
            3 => cycle(&ids)[1..].to_vec(),
            // A flipped corner.
            4 => {
                let mut c = cycle(&ids);
                c[0].reverse();
                c
            }
            // Random corners.
            _ => (0..k)
                .map(|_| {
                    let a = ids[(rng.next_u64() % k as u64) as usize];
                    let mut b = a;
                    while b == a {
                        b = ids[(rng.next_u64() % k as u64) as usize];
                    }
                    [a, b]
                })
                .collect(),
        };
        for i in (1..corners.len()).rev() {
            corners.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
        }
        let ring: Vec<u64> = corners.iter().map(|&c| pack_ring(c)).collect();
        let general = classify(v, &ring, false);
        let fast = classify(v, &ring, true);
        let closed = general.3 == VertexKind::Interior
            && general.4 == VertexStatus::OK
            && ring.len() <= FAST_FAN;
        assert_eq!(fast.0, closed, "case {case}: {corners:?}");
        if fast.0 {
            assert_eq!(fast, general, "case {case}");
            taken += 1;
        }
    }
    assert!(taken > 5000, "{taken} closed fans");
}

#[test]
fn two_components() {
    let m = TriMesh::new(
        vec![
            [0.0; 3],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [5.0, 0.0, 0.0],
            [6.0, 0.0, 0.0],
            [5.0, 1.0, 0.0],
        ],
        vec![[0, 1, 2], [3, 4, 5]],
    )
    .unwrap();
    let t = Topology::new(&m);
    assert_eq!(t.counts().components, 2);
    assert_eq!(t.counts().boundary_loops, 2);
    assert_eq!(t.counts().euler_characteristic(), 2);
}

/// Components by a plain serial union-find over every face's edges: the oracle for
/// [`count_edge_components`], whose links race across threads.
fn components_of_every_edge(faces: &[[u32; 3]], vertex_count: usize) -> usize {
    let edges = faces
        .iter()
        .flat_map(|f| [[f[0], f[1]], [f[1], f[2]], [f[2], f[0]]]);
    count_components(vertex_count, edges)
}

/// Random triangle soups on clusters of vertices (each cluster's faces stay inside it, so
/// there are several components, some split further, and isolated vertices).
fn clustered_soup(clusters: u64, per_cluster: u64, faces: usize, seed: u64) -> Vec<[u32; 3]> {
    let mut rng = crate::engine::shapes::SplitMix64::new(seed);
    (0..faces)
        .map(|_| {
            let base = rng.below(clusters) * per_cluster;
            let a = rng.below(per_cluster);
            let b = (a + 1 + rng.below(per_cluster - 1)) % per_cluster;
            let mut c = rng.below(per_cluster);
            while c == a || c == b {
                c = (c + 1) % per_cluster;
            }
            [a, b, c].map(|x| (base + x) as u32)
        })
        .collect()
}

#[test]
fn components_match_a_union_of_every_edge() {
    for seed in 0..200 {
        let clusters = 1 + seed % 5;
        let per_cluster = 3 + seed % 23;
        let faces = clustered_soup(clusters, per_cluster, 1 + (seed as usize * 7) % 60, seed);
        let n = (clusters * per_cluster) as usize;
        let t = Topology::from_faces(&faces, n);
        assert_eq!(
            t.counts().components,
            components_of_every_edge(&faces, n),
            "seed {seed}"
        );
    }
}

#[test]
fn components_of_large_shuffled_meshes_in_parallel() {
    // Several spheres, vertices renumbered at random, plus random soups: large enough for
    // parallel chunks, on two threads, so the lock-free links race.
    let sphere = crate::engine::shapes::octahedron_sphere(5);
    let (nv, copies) = (sphere.vertex_count(), 5);
    let mut rng = crate::engine::shapes::SplitMix64::new(7);
    let mut order: Vec<u32> = (0..(nv * copies) as u32).collect();
    for i in (1..order.len()).rev() {
        order.swap(i, rng.below(i as u64 + 1) as usize);
    }
    let faces: Vec<[u32; 3]> = (0..copies)
        .flat_map(|c| {
            sphere
                .faces()
                .iter()
                .map(move |f| f.map(|v| v + (c * nv) as u32))
        })
        .map(|f| f.map(|v| order[v as usize]))
        .collect();
    let soup = clustered_soup(300, 60, 6000, 3);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    for (faces, n) in [(faces, nv * copies), (soup, 300 * 60)] {
        let t = pool.install(|| Topology::from_faces(&faces, n));
        assert_eq!(t.counts().components, components_of_every_edge(&faces, n));
    }
}

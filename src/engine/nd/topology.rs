//! Connectivity of complexes: the vertex-to-corner and vertex-to-neighbour CSR arrays every
//! operator reads, and each vertex's topological status.
//!
//! Triangle complexes use the mesh [`Topology`] (built from the faces alone, so boundary,
//! non-manifold and orientation flags mean exactly what they mean for meshes in R^3).
//! Tetrahedral complexes use [`TetTopology`]: like `Topology`, vertex-local and parallel, with no
//! global face table. Vertex `v`'s link is the set of triangles opposite `v` in its tetrahedra;
//! its edges are the faces through `v`, each shared by two of `v`'s tetrahedra inside the
//! complex and by one on its boundary. `v` is
//! - interior when every face through it has two tetrahedra and its link is one sphere
//!   (connected, Euler characteristic `V - E + F = 2`);
//! - boundary when some face has one tetrahedron, none has more than two and its link is one
//!   disc (connected, Euler characteristic 1);
//! - non-manifold otherwise (a face in three or more tetrahedra, several link components: a
//!   pinch, or a link of another topology);
//! - isolated when no tetrahedron uses it.

use rayon::prelude::*;

use crate::engine::mesh::topology::vertex_corners;
use crate::engine::mesh::{Topology, VertexKind};
pub use crate::engine::parallel::CellLayers;
use crate::engine::parallel::split_rows_mut;
use crate::engine::status::VertexStatus;

/// The six tetrahedra of each cube of a volume, in cell order: the monotone paths from corner
/// `(0, 0, 0)` to `(1, 1, 1)` as the axes (0 = x, 1 = y, 2 = z) they step along, with their
/// parity; odd ones swap the last two vertices so that every tetrahedron has
/// `det[v1 - v0, v2 - v0, v3 - v0] > 0` in `(x, y, z)`.
pub(crate) const KUHN_PATHS: [([usize; 3], bool); 6] = [
    ([0, 1, 2], false),
    ([1, 2, 0], false),
    ([2, 0, 1], false),
    ([0, 2, 1], true),
    ([1, 0, 2], true),
    ([2, 1, 0], true),
];

/// What the operators need of a complex's connectivity, for triangles ([`Topology`]) and
/// tetrahedra ([`TetTopology`]) alike.
pub trait VertexAdjacency: Sync {
    fn vertex_count(&self) -> usize;
    /// Corners of vertex `v` (`K * cell + k`), sorted by cell.
    fn corners(&self, v: usize) -> &[u32];
    /// Distinct neighbours of `v`, sorted ascending.
    fn neighbors(&self, v: usize) -> &[u32];
    /// The topological part of each vertex's status (boundary, non-manifold, isolated, ...).
    fn vertex_status(&self) -> &[VertexStatus];
    fn vertex_kind(&self, v: usize) -> VertexKind;
    /// The complex's cells in layers, where the connectivity knows them (grids).
    fn cell_layers(&self) -> Option<CellLayers> {
        None
    }
}

impl VertexAdjacency for Topology {
    fn vertex_count(&self) -> usize {
        Topology::vertex_count(self)
    }
    fn corners(&self, v: usize) -> &[u32] {
        Topology::corners(self, v)
    }
    fn neighbors(&self, v: usize) -> &[u32] {
        Topology::neighbors(self, v)
    }
    fn vertex_status(&self) -> &[VertexStatus] {
        Topology::vertex_status(self)
    }
    fn vertex_kind(&self, v: usize) -> VertexKind {
        Topology::vertex_kind(self, v)
    }
    fn cell_layers(&self) -> Option<CellLayers> {
        Topology::cell_layers(self)
    }
}

/// Counts of a tetrahedral complex's combinatorics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TetTopologyCounts {
    pub cells: usize,
    /// Vertices used by at least one tetrahedron.
    pub used_vertices: usize,
    pub isolated_vertices: usize,
    pub boundary_vertices: usize,
    pub non_manifold_vertices: usize,
    /// Distinct edges.
    pub edges: usize,
    /// Distinct triangle faces of the tetrahedra (a face shared by two tetrahedra counts once).
    pub faces: usize,
    /// Triangle faces with exactly one tetrahedron.
    pub boundary_faces: usize,
    /// Triangle faces with more than two tetrahedra.
    pub non_manifold_faces: usize,
}

/// Connectivity of a tetrahedral complex; see the module docs.
#[derive(Debug, Clone)]
pub struct TetTopology {
    corner_offsets: Vec<usize>,
    corners: Vec<u32>,
    neighbor_offsets: Vec<usize>,
    neighbors: Vec<u32>,
    kinds: Vec<VertexKind>,
    status: Vec<VertexStatus>,
    /// Set by [`TetTopology::kuhn_grid`]: the cubes' layers along the first axis.
    layers: Option<CellLayers>,
    pub counts: TetTopologyCounts,
}

const CHUNK: usize = 8192;

/// Per-chunk output of the parallel vertex pass.
#[derive(Default)]
struct ChunkOut {
    neighbor_counts: Vec<usize>,
    neighbors: Vec<u32>,
    kinds: Vec<VertexKind>,
    edges: usize,
    /// Faces through the chunk's vertices, each face once per vertex of it.
    face_uses: usize,
    boundary_face_uses: usize,
    non_manifold_face_uses: usize,
}

/// Reused buffers of one task.
#[derive(Default)]
struct Scratch {
    /// Faces through the vertex, as the packed pair of their other two vertices, with the
    /// local index of the tetrahedron that has them.
    faces: Vec<(u64, u32)>,
    parent: Vec<u32>,
}

impl TetTopology {
    /// Builds the connectivity of `cells` over `vertex_count` vertices (indices in range, no
    /// repeated vertex, as [`super::Complex::new`] checks).
    pub fn new(cells: &[[u32; 4]], vertex_count: usize) -> Self {
        let (corner_offsets, corners) = vertex_corners(cells, vertex_count);
        let chunks: Vec<ChunkOut> = (0..vertex_count.div_ceil(CHUNK))
            .into_par_iter()
            .map_init(Scratch::default, |scratch, chunk| {
                let mut out = ChunkOut::default();
                for v in chunk * CHUNK..((chunk + 1) * CHUNK).min(vertex_count) {
                    let own = &corners[corner_offsets[v]..corner_offsets[v + 1]];
                    classify(v as u32, own, cells, scratch, &mut out);
                }
                out
            })
            .collect();
        let mut neighbor_offsets = Vec::with_capacity(vertex_count + 1);
        neighbor_offsets.push(0);
        let mut neighbors = Vec::with_capacity(chunks.iter().map(|c| c.neighbors.len()).sum());
        let mut kinds = Vec::with_capacity(vertex_count);
        let mut counts = TetTopologyCounts {
            cells: cells.len(),
            ..Default::default()
        };
        let (mut face_uses, mut boundary_uses, mut non_manifold_uses) = (0, 0, 0);
        for chunk in chunks {
            for n in chunk.neighbor_counts {
                neighbor_offsets.push(neighbor_offsets.last().unwrap() + n);
            }
            neighbors.extend_from_slice(&chunk.neighbors);
            kinds.extend_from_slice(&chunk.kinds);
            counts.edges += chunk.edges;
            face_uses += chunk.face_uses;
            boundary_uses += chunk.boundary_face_uses;
            non_manifold_uses += chunk.non_manifold_face_uses;
        }
        // Every face is seen from each of its three vertices.
        counts.faces = face_uses / 3;
        counts.boundary_faces = boundary_uses / 3;
        counts.non_manifold_faces = non_manifold_uses / 3;
        for kind in &kinds {
            match kind {
                VertexKind::Interior => {}
                VertexKind::Boundary => counts.boundary_vertices += 1,
                VertexKind::NonManifold => counts.non_manifold_vertices += 1,
                VertexKind::Isolated => counts.isolated_vertices += 1,
            }
        }
        counts.used_vertices = vertex_count - counts.isolated_vertices;
        Self::assemble(
            (corner_offsets, corners),
            (neighbor_offsets, neighbors),
            kinds,
            None,
            counts,
        )
    }

    /// The topology of the vertex CSRs `corners` and `neighbors` (each its offsets and its
    /// entries) and `kinds`; each vertex's status is its kind's.
    fn assemble(
        (corner_offsets, corners): (Vec<usize>, Vec<u32>),
        (neighbor_offsets, neighbors): (Vec<usize>, Vec<u32>),
        kinds: Vec<VertexKind>,
        layers: Option<CellLayers>,
        counts: TetTopologyCounts,
    ) -> Self {
        let status = kinds
            .par_iter()
            .map(|kind| match kind {
                VertexKind::Interior => VertexStatus::OK,
                VertexKind::Boundary => VertexStatus::BOUNDARY,
                VertexKind::NonManifold => VertexStatus::NON_MANIFOLD,
                VertexKind::Isolated => VertexStatus::ISOLATED,
            })
            .collect();
        Self {
            corner_offsets,
            corners,
            neighbor_offsets,
            neighbors,
            kinds,
            status,
            layers,
            counts,
        }
    }
}

impl TetTopology {
    /// The connectivity of [`super::VolumeComplex`]'s Kuhn triangulation of a `D x H x W` grid
    /// (`shape = [D, H, W]`, every axis at least 2), straight from the grid: the same arrays as
    /// [`TetTopology::new`] on the grid's cells, without sorting or grouping any faces.
    ///
    /// Vertex `v = (z H + y) W + x` is a corner of the six tetrahedra of each cube whose origin is
    /// `v - o`, `o` in `{0, 1}^3`, that pass through `o` (the monotone paths of the cube, in the
    /// grid's cell order); its neighbours are the grid vertices `v +- d` for the seven non-zero
    /// `d` in `{0, 1}^3`; it is on the boundary exactly when it is on the box's boundary (the box
    /// is a 3-ball), else interior.
    pub fn kuhn_grid(shape: [usize; 3]) -> Self {
        let [d, h, w] = shape;
        assert!(
            d >= 2 && h >= 2 && w >= 2,
            "grid axes of at least 2 samples"
        );
        let vertex_count = d * h * w;
        // For each offset o of v from a cube's origin, the (path, corner) pairs of that cube's
        // tetrahedra through v, from the same paths as `VolumeComplex::volume`.
        let tables: [Vec<(u32, u32)>; 8] = std::array::from_fn(|o| {
            let offset = [o & 1, (o >> 1) & 1, (o >> 2) & 1];
            let mut out = Vec::new();
            for (path, (axes, odd)) in KUHN_PATHS.iter().enumerate() {
                let mut corner = [0usize; 3];
                let mut at = [[0usize; 3]; 4];
                for (k, &axis) in axes.iter().enumerate() {
                    corner[axis] = 1;
                    at[k + 1] = corner;
                }
                if *odd {
                    at.swap(2, 3);
                }
                if let Some(k) = at.iter().position(|&c| c == offset) {
                    out.push((path as u32, k as u32));
                }
            }
            out
        });
        let cube_index = |z: usize, y: usize, x: usize| (z * (h - 1) + y) * (w - 1) + x;
        let inside = |c: usize, o: usize, size: usize| o <= c && c - o <= size - 2;
        let coordinates = |v: usize| (v / (h * w), (v / w) % h, v % w);
        // Corner counts first (offsets), then both arrays per chunk in parallel.
        let corner_count = |v: usize| -> usize {
            let (z, y, x) = coordinates(v);
            (0..8)
                .filter(|&o| {
                    inside(x, o & 1, w) && inside(y, (o >> 1) & 1, h) && inside(z, o >> 2, d)
                })
                .map(|o| tables[o].len())
                .sum()
        };
        let neighbor_offsets_of = |v: usize, out: &mut Vec<u32>| {
            let (z, y, x) = coordinates(v);
            let start = out.len();
            for delta in 1..8usize {
                let (dx, dy, dz) = (delta & 1, (delta >> 1) & 1, (delta >> 2) & 1);
                if x >= dx && y >= dy && z >= dz {
                    out.push((v - (dz * h + dy) * w - dx) as u32);
                }
                if x + dx < w && y + dy < h && z + dz < d {
                    out.push((v + (dz * h + dy) * w + dx) as u32);
                }
            }
            out[start..].sort_unstable();
        };
        let counts: Vec<(usize, usize)> = (0..vertex_count)
            .into_par_iter()
            .with_min_len(CHUNK)
            .map(|v| {
                let mut scratch = Vec::with_capacity(14);
                neighbor_offsets_of(v, &mut scratch);
                (corner_count(v), scratch.len())
            })
            .collect();
        let mut corner_offsets = Vec::with_capacity(vertex_count + 1);
        let mut neighbor_offsets = Vec::with_capacity(vertex_count + 1);
        corner_offsets.push(0);
        neighbor_offsets.push(0);
        for &(c, n) in &counts {
            corner_offsets.push(corner_offsets.last().unwrap() + c);
            neighbor_offsets.push(neighbor_offsets.last().unwrap() + n);
        }
        drop(counts);
        let mut corners = vec![0u32; *corner_offsets.last().unwrap()];
        let mut neighbors = vec![0u32; *neighbor_offsets.last().unwrap()];
        split_rows_mut(&mut corners, &corner_offsets, CHUNK)
            .into_par_iter()
            .zip(split_rows_mut(&mut neighbors, &neighbor_offsets, CHUNK))
            .for_each(|((first, corner_piece), (_, neighbor_piece))| {
                let (mut at, mut scratch) = (0, Vec::with_capacity(14));
                let mut neighbor_at = 0;
                for v in first..(first + CHUNK).min(vertex_count) {
                    let (z, y, x) = coordinates(v);
                    // Cube origins ascending: the largest offset first.
                    for o in (0..8).rev() {
                        let (ox, oy, oz) = (o & 1, (o >> 1) & 1, o >> 2);
                        if !(inside(x, ox, w) && inside(y, oy, h) && inside(z, oz, d)) {
                            continue;
                        }
                        let cube = cube_index(z - oz, y - oy, x - ox);
                        for &(path, k) in &tables[o] {
                            corner_piece[at] = 4 * (6 * cube as u32 + path) + k;
                            at += 1;
                        }
                    }
                    scratch.clear();
                    neighbor_offsets_of(v, &mut scratch);
                    neighbor_piece[neighbor_at..neighbor_at + scratch.len()]
                        .copy_from_slice(&scratch);
                    neighbor_at += scratch.len();
                }
            });
        let kinds: Vec<VertexKind> = (0..vertex_count)
            .into_par_iter()
            .map(|v| {
                let (z, y, x) = coordinates(v);
                let on_box = x == 0 || y == 0 || z == 0 || x == w - 1 || y == h - 1 || z == d - 1;
                if on_box {
                    VertexKind::Boundary
                } else {
                    VertexKind::Interior
                }
            })
            .collect();
        let interior = (d - 2) * (h - 2) * (w - 2);
        // Edges along each non-zero d in {0, 1}^3: one per vertex whose v + d is inside.
        let edges = (1..8usize)
            .map(|delta| {
                let (dx, dy, dz) = (delta & 1, (delta >> 1) & 1, delta >> 2);
                (w - dx) * (h - dy) * (d - dz)
            })
            .sum::<usize>();
        let cells = 6 * (d - 1) * (h - 1) * (w - 1);
        let counts = TetTopologyCounts {
            cells,
            used_vertices: vertex_count,
            isolated_vertices: 0,
            boundary_vertices: vertex_count - interior,
            non_manifold_vertices: 0,
            edges,
            // The box is a 3-ball: V - E + F - T = 1.
            faces: 1 + edges + cells - vertex_count,
            // Each boundary square of the box splits into two triangles.
            boundary_faces: 4 * ((h - 1) * (w - 1) + (d - 1) * (w - 1) + (d - 1) * (h - 1)),
            non_manifold_faces: 0,
        };
        let layers = CellLayers {
            cells: 6 * (h - 1) * (w - 1),
            vertices: h * w,
        };
        Self::assemble(
            (corner_offsets, corners),
            (neighbor_offsets, neighbors),
            kinds,
            Some(layers),
            counts,
        )
    }
}

impl VertexAdjacency for TetTopology {
    fn vertex_count(&self) -> usize {
        self.kinds.len()
    }
    #[inline]
    fn corners(&self, v: usize) -> &[u32] {
        &self.corners[self.corner_offsets[v]..self.corner_offsets[v + 1]]
    }
    #[inline]
    fn neighbors(&self, v: usize) -> &[u32] {
        &self.neighbors[self.neighbor_offsets[v]..self.neighbor_offsets[v + 1]]
    }
    fn vertex_status(&self) -> &[VertexStatus] {
        &self.status
    }
    fn vertex_kind(&self, v: usize) -> VertexKind {
        self.kinds[v]
    }
    fn cell_layers(&self) -> Option<CellLayers> {
        self.layers
    }
}

fn find(parent: &mut [u32], mut a: u32) -> u32 {
    while parent[a as usize] != a {
        parent[a as usize] = parent[parent[a as usize] as usize];
        a = parent[a as usize];
    }
    a
}

/// Classifies vertex `v` from its corners and appends its neighbours and kind to `out`.
fn classify(v: u32, corners: &[u32], cells: &[[u32; 4]], s: &mut Scratch, out: &mut ChunkOut) {
    if corners.is_empty() {
        out.neighbor_counts.push(0);
        out.kinds.push(VertexKind::Isolated);
        return;
    }
    s.faces.clear();
    let start = out.neighbors.len();
    for (local, &corner) in corners.iter().enumerate() {
        let cell = &cells[corner as usize / 4];
        let k = corner as usize % 4;
        let others = [cell[(k + 1) % 4], cell[(k + 2) % 4], cell[(k + 3) % 4]];
        out.neighbors.extend_from_slice(&others);
        for (a, b) in [(0, 1), (0, 2), (1, 2)] {
            let (lo, hi) = (others[a].min(others[b]), others[a].max(others[b]));
            s.faces.push(((lo as u64) << 32 | hi as u64, local as u32));
        }
    }
    let own = &mut out.neighbors[start..];
    own.sort_unstable();
    let mut distinct = 0;
    for i in 0..own.len() {
        if i == 0 || own[i] != own[i - 1] {
            own[distinct] = own[i];
            distinct += 1;
        }
    }
    out.neighbors.truncate(start + distinct);
    out.edges += out.neighbors[start..].iter().filter(|&&j| j > v).count();
    out.neighbor_counts.push(distinct);

    // Group the faces; tetrahedra sharing a face are adjacent in the link.
    s.faces.sort_unstable();
    s.parent.clear();
    s.parent.extend(0..corners.len() as u32);
    let (mut boundary, mut non_manifold, mut link_edges) = (false, false, 0usize);
    let mut i = 0;
    while i < s.faces.len() {
        let mut j = i + 1;
        while j < s.faces.len() && s.faces[j].0 == s.faces[i].0 {
            j += 1;
        }
        link_edges += 1;
        match j - i {
            1 => {
                boundary = true;
                out.boundary_face_uses += 1;
            }
            2 => {
                let (a, b) = (
                    find(&mut s.parent, s.faces[i].1),
                    find(&mut s.parent, s.faces[i + 1].1),
                );
                s.parent[a as usize] = b;
            }
            _ => {
                non_manifold = true;
                out.non_manifold_face_uses += 1;
            }
        }
        i = j;
    }
    out.face_uses += link_edges;
    let components = (0..corners.len() as u32)
        .filter(|&a| find(&mut s.parent, a) == a)
        .count();
    let euler = distinct as i64 - link_edges as i64 + corners.len() as i64;
    let kind = if non_manifold || components != 1 {
        VertexKind::NonManifold
    } else if boundary {
        if euler == 1 {
            VertexKind::Boundary
        } else {
            VertexKind::NonManifold
        }
    } else if euler == 2 {
        VertexKind::Interior
    } else {
        VertexKind::NonManifold
    };
    out.kinds.push(kind);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The grid's own connectivity is exactly what the general builder finds from the cells.
    #[test]
    fn kuhn_grid_topology_equals_the_general_one() {
        use crate::engine::nd::{GridParams, VolumeComplex};
        for shape in [
            [2, 2, 2],
            [2, 3, 4],
            [4, 3, 2],
            [3, 3, 3],
            [5, 2, 6],
            [4, 5, 3],
        ] {
            let values = vec![0.0; shape.iter().product()];
            let grid = VolumeComplex::volume(&values, shape, 1, &GridParams::default()).unwrap();
            let cells = grid.complex().cells();
            let general = TetTopology::new(cells, values.len());
            let direct = TetTopology::kuhn_grid(shape);
            assert_eq!(direct.corner_offsets, general.corner_offsets, "{shape:?}");
            assert_eq!(direct.corners, general.corners, "{shape:?}");
            assert_eq!(
                direct.neighbor_offsets, general.neighbor_offsets,
                "{shape:?}"
            );
            assert_eq!(direct.neighbors, general.neighbors, "{shape:?}");
            assert_eq!(direct.kinds, general.kinds, "{shape:?}");
            assert_eq!(direct.status, general.status, "{shape:?}");
            assert_eq!(direct.counts, general.counts, "{shape:?}");
        }
    }

    /// Two tetrahedra sharing the face (0, 1, 2): every vertex is on the boundary.
    #[test]
    fn two_tetrahedra() {
        let t = TetTopology::new(&[[0, 1, 2, 3], [0, 2, 1, 4]], 5);
        assert!((0..5).all(|v| t.vertex_kind(v) == VertexKind::Boundary));
        assert_eq!(t.neighbors(0), &[1, 2, 3, 4]);
        assert_eq!(t.neighbors(3), &[0, 1, 2]);
        assert_eq!(t.corners(1), &[1, 6]);
        assert_eq!(t.counts.edges, 9);
        assert_eq!(t.counts.faces, 7);
        assert_eq!(t.counts.boundary_faces, 6);
    }

    /// The octahedron split into four tetrahedra around its axis (0, 1): the axis' ends are on
    /// the boundary; a fifth, isolated vertex; a pinch where two tetrahedra share one vertex.
    #[test]
    fn interior_isolated_and_pinched_vertices() {
        // Centre 6 surrounded by the 8 faces of an octahedron 0..6: 6 is interior.
        let (_, faces) = crate::engine::shapes::octahedron_sphere(0).into_parts();
        let cells: Vec<[u32; 4]> = faces.iter().map(|f| [f[0], f[1], f[2], 6]).collect();
        let t = TetTopology::new(&cells, 8);
        assert_eq!(t.vertex_kind(6), VertexKind::Interior);
        assert!((0..6).all(|v| t.vertex_kind(v) == VertexKind::Boundary));
        assert_eq!(t.vertex_kind(7), VertexKind::Isolated);
        assert_eq!(t.vertex_status()[7], VertexStatus::ISOLATED);
        assert_eq!(t.counts.boundary_faces, 8);
        let pinch = TetTopology::new(&[[0, 1, 2, 3], [0, 4, 5, 6]], 7);
        assert_eq!(pinch.vertex_kind(0), VertexKind::NonManifold);
        let fin = TetTopology::new(&[[0, 1, 2, 3], [0, 1, 2, 4], [0, 1, 2, 5]], 6);
        assert_eq!(fin.vertex_kind(0), VertexKind::NonManifold);
        assert_eq!(fin.counts.non_manifold_faces, 1);
    }
}

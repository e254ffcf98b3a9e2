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
use crate::engine::status::VertexStatus;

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
        let (mut boundary_uses, mut non_manifold_uses) = (0, 0);
        for chunk in chunks {
            for n in chunk.neighbor_counts {
                neighbor_offsets.push(neighbor_offsets.last().unwrap() + n);
            }
            neighbors.extend_from_slice(&chunk.neighbors);
            kinds.extend_from_slice(&chunk.kinds);
            counts.edges += chunk.edges;
            boundary_uses += chunk.boundary_face_uses;
            non_manifold_uses += chunk.non_manifold_face_uses;
        }
        // Every face is seen from each of its three vertices.
        counts.boundary_faces = boundary_uses / 3;
        counts.non_manifold_faces = non_manifold_uses / 3;
        let status: Vec<VertexStatus> = kinds
            .iter()
            .map(|kind| match kind {
                VertexKind::Interior => VertexStatus::OK,
                VertexKind::Boundary => VertexStatus::BOUNDARY,
                VertexKind::NonManifold => VertexStatus::NON_MANIFOLD,
                VertexKind::Isolated => VertexStatus::ISOLATED,
            })
            .collect();
        for kind in &kinds {
            match kind {
                VertexKind::Interior => {}
                VertexKind::Boundary => counts.boundary_vertices += 1,
                VertexKind::NonManifold => counts.non_manifold_vertices += 1,
                VertexKind::Isolated => counts.isolated_vertices += 1,
            }
        }
        counts.used_vertices = vertex_count - counts.isolated_vertices;
        Self {
            corner_offsets,
            corners,
            neighbor_offsets,
            neighbors,
            kinds,
            status,
            counts,
        }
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

    /// Two tetrahedra sharing the face (0, 1, 2): every vertex is on the boundary.
    #[test]
    fn two_tetrahedra() {
        let t = TetTopology::new(&[[0, 1, 2, 3], [0, 2, 1, 4]], 5);
        assert!((0..5).all(|v| t.vertex_kind(v) == VertexKind::Boundary));
        assert_eq!(t.neighbors(0), &[1, 2, 3, 4]);
        assert_eq!(t.neighbors(3), &[0, 1, 2]);
        assert_eq!(t.corners(1), &[1, 6]);
        assert_eq!(t.counts.edges, 9);
        assert_eq!(t.counts.boundary_faces, 6);
    }

    /// The octahedron split into four tetrahedra around its axis (0, 1): the axis' ends are on
    /// the boundary; a fifth, isolated vertex; a pinch where two tetrahedra share one vertex.
    #[test]
    fn interior_isolated_and_pinched_vertices() {
        // Centre 6 surrounded by the 8 faces of an octahedron 0..6: 6 is interior.
        let faces = [
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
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

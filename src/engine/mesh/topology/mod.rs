//! Connectivity of a triangle mesh, built once and shared by every operator.
//!
//! Everything here is combinatorial: it depends on the faces only, never on positions, so it is
//! built once per mesh and reused across the time steps of a flow.
//!
//! Layout (compact CSR arrays, no per-vertex allocation):
//! - vertex -> corners: corner `c = 3 * face + k` is vertex `faces[face][k]`. A closed fan of
//!   3 to 16 faces (nearly every vertex of a closed mesh) has its corners in fan order: corner
//!   `t`'s previous vertex is corner `t - 1`'s next one, cyclically, starting at the corner
//!   whose previous vertex is the smallest neighbour. Every other vertex has its corners sorted
//!   by face. Either order is the same from every side of an edge that matters: an edge of a
//!   closed fan has exactly two faces, whose two halves of `w_ij` add the same in any order,
//!   and an edge with more faces joins two vertices that both keep face order (this is what
//!   makes the assembled Laplacian exactly symmetric);
//! - vertex -> neighbours: the distinct vertices sharing an edge with it, sorted ascending;
//! - per-vertex kind (interior, boundary, non-manifold, isolated) and orientation consistency;
//! - counts: edges, boundary edges and loops, non-manifold edges, and components (counted on
//!   demand, by [`Topology::counts`]).
//!
//! The edge analysis is vertex-local: the faces on edge `{i, j}` are exactly the corners of `i`
//! whose face contains `j`, so each vertex classifies its own edges and fan from its corners,
//! in parallel, with no global edge table.

mod build;
mod classify;
mod union_find;

#[cfg(test)]
mod tests;

use rayon::prelude::*;

use super::SurfaceMesh;
use crate::engine::memory::{collect_populated, populate_for_write};
use crate::engine::parallel::{CellLayers, split_rows_mut};
use crate::engine::status::VertexStatus;

use build::{concatenate_neighbors, corner_lists};
use classify::{
    ChunkInputs, ChunkOutputs, ChunkTopology, FAST_FAN, VERTEX_CHUNK, classify_chunk, pack_ring,
};
use union_find::count_components;

pub(crate) use build::vertex_corners;
pub use classify::{NO_SLOT, VertexKind};

/// Mesh connectivity; see the module docs for the layout.
#[derive(Debug, Clone)]
pub struct Topology {
    vertex_corner_offsets: Vec<usize>,
    vertex_corners: Vec<u32>,
    neighbor_offsets: Vec<usize>,
    neighbors: Vec<u32>,
    /// Per entry of `vertex_corners`: positions of the corner's next and previous vertex in
    /// the vertex's sorted neighbour list (so per-edge sums need no search), or [`NO_SLOT`].
    corner_slots: Vec<[u16; 2]>,
    vertex_kinds: Vec<VertexKind>,
    vertex_status: Vec<VertexStatus>,
    /// Face ids, in order.
    face_count: usize,
    /// The faces' layers, where the caller knows them (images: rows of squares).
    cell_layers: Option<CellLayers>,
    /// Every count but `components` (see [`Topology::counts`]).
    counts: TopologyCounts,
    /// The number of edge-connected components, counted at the first [`Topology::counts`]
    /// call: the per-vertex operators never need it, so building a topology does not pay for
    /// it (a parallel union-find over every edge, about a tenth of the topology's time).
    components: std::sync::OnceLock<usize>,
}

/// Global counts of a mesh's combinatorics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TopologyCounts {
    /// Vertices used by at least one face.
    pub used_vertices: usize,
    pub isolated_vertices: usize,
    pub faces: usize,
    /// Distinct undirected edges.
    pub edges: usize,
    /// Edges with exactly one face.
    pub boundary_edges: usize,
    /// Edges with more than two faces.
    pub non_manifold_edges: usize,
    /// Edges whose two faces traverse them in the same direction.
    pub inconsistent_edges: usize,
    pub non_manifold_vertices: usize,
    pub boundary_vertices: usize,
    /// Connected components of the boundary-edge graph (one per hole on a manifold mesh).
    pub boundary_loops: usize,
    /// Edge-connected components among the used vertices (isolated vertices not counted);
    /// counted on demand by [`Topology::counts`].
    pub components: usize,
}

impl TopologyCounts {
    /// `V - E + F` over the used vertices.
    pub fn euler_characteristic(&self) -> i64 {
        self.used_vertices as i64 - self.edges as i64 + self.faces as i64
    }

    /// True when every vertex is interior or boundary and the orientation is consistent.
    pub fn is_oriented_manifold(&self) -> bool {
        self.non_manifold_edges == 0
            && self.non_manifold_vertices == 0
            && self.inconsistent_edges == 0
    }
}

/// See [`Topology::neighbor_sum_order`].
pub enum NeighborSumOrder<'a> {
    /// The next-vertex slots of the corners, in fan order.
    Fan(std::slice::Iter<'a, [u16; 2]>),
    Ascending(std::ops::Range<usize>),
}

impl Iterator for NeighborSumOrder<'_> {
    type Item = usize;

    #[inline]
    fn next(&mut self) -> Option<usize> {
        match self {
            Self::Fan(slots) => slots.next().map(|&[next, _]| next as usize),
            Self::Ascending(positions) => positions.next(),
        }
    }
}

impl Topology {
    /// Builds the connectivity of `mesh` (parallel over vertices).
    pub fn new<const N: usize>(mesh: &SurfaceMesh<N>) -> Self {
        Self::from_faces(mesh.faces(), mesh.vertex_count())
    }

    /// Builds the connectivity of the triangles `faces` over `vertex_count` vertices (every
    /// index must be below `vertex_count` and no face may repeat a vertex, as
    /// [`SurfaceMesh::new`] checks): the form for complexes whose positions are not
    /// `[f64; N]` rows, such as [`crate::engine::nd::TriangleComplex`].
    pub fn from_faces(faces: &[[u32; 3]], vertex_count: usize) -> Self {
        let (vertex_corner_offsets, vertex_corners, corner_ring) = corner_lists(
            faces,
            vertex_count,
            Some(|f: &[u32; 3], k: usize| pack_ring([f[(k + 1) % 3], f[(k + 2) % 3]])),
        );

        // Slots, kinds and status are written in place, chunk by chunk (the slots zeroed
        // first, in parallel: every one is written, but the paths that give up rewrite them).
        let mut corner_slots = collect_populated(vertex_corners.len(), |_| [0u16; 2]);
        let mut vertex_kinds = vec![VertexKind::Isolated; vertex_count];
        let mut vertex_status = vec![VertexStatus::ISOLATED; vertex_count];
        let mut vertex_corners = vertex_corners;
        let chunks: Vec<ChunkTopology> =
            split_rows_mut(&mut corner_slots, &vertex_corner_offsets, VERTEX_CHUNK)
                .into_par_iter()
                .zip(split_rows_mut(
                    &mut vertex_corners,
                    &vertex_corner_offsets,
                    VERTEX_CHUNK,
                ))
                .zip(vertex_kinds.par_chunks_mut(VERTEX_CHUNK))
                .zip(vertex_status.par_chunks_mut(VERTEX_CHUNK))
                .map(|((((start, slots), (_, corners)), kinds), status)| {
                    populate_for_write(slots);
                    let chunk = ChunkInputs {
                        start,
                        offsets: &vertex_corner_offsets,
                        ring: &corner_ring,
                    };
                    let outputs = ChunkOutputs {
                        slots,
                        corners,
                        kinds,
                        status,
                    };
                    let mut out = classify_chunk(chunk, outputs);
                    // Counted here, while the chunk's kinds are in cache.
                    for kind in kinds.iter() {
                        match kind {
                            VertexKind::Isolated => out.isolated_vertices += 1,
                            VertexKind::NonManifold => out.non_manifold_vertices += 1,
                            VertexKind::Boundary => out.boundary_vertices += 1,
                            VertexKind::Interior => {}
                        }
                    }
                    out
                })
                .collect();
        drop(corner_ring);

        let (neighbor_offsets, neighbors) = concatenate_neighbors(&chunks, vertex_count);
        let mut counts = TopologyCounts {
            faces: faces.len(),
            ..Default::default()
        };
        for chunk in &chunks {
            counts.edges += chunk.edges;
            counts.non_manifold_edges += chunk.non_manifold_edges;
            counts.inconsistent_edges += chunk.inconsistent_edges;
            counts.boundary_edges += chunk.boundary_edges.len();
            counts.isolated_vertices += chunk.isolated_vertices;
            counts.non_manifold_vertices += chunk.non_manifold_vertices;
            counts.boundary_vertices += chunk.boundary_vertices;
        }
        counts.used_vertices = vertex_count - counts.isolated_vertices;
        if counts.boundary_edges > 0 {
            let boundary_edges = chunks.iter().flat_map(|c| c.boundary_edges.iter().copied());
            counts.boundary_loops = count_components(vertex_count, boundary_edges);
        }
        drop(chunks);

        Self {
            vertex_corner_offsets,
            vertex_corners,
            neighbor_offsets,
            neighbors,
            corner_slots,
            vertex_kinds,
            vertex_status,
            face_count: faces.len(),
            cell_layers: None,
            counts,
            components: std::sync::OnceLock::new(),
        }
    }

    /// The mesh's global counts. The first call counts the components (parallel over the
    /// edges); later calls reuse the number.
    pub fn counts(&self) -> TopologyCounts {
        let components = *self.components.get_or_init(|| {
            count_edge_components(&self.neighbor_offsets, &self.neighbors, &self.vertex_kinds)
        });
        TopologyCounts {
            components,
            ..self.counts
        }
    }

    pub fn vertex_count(&self) -> usize {
        self.vertex_kinds.len()
    }

    pub fn face_count(&self) -> usize {
        self.face_count
    }

    /// Corners (`3 * face + k`) of vertex `v`: in fan order where [`Topology::is_fan_ordered`]
    /// says so, sorted by face otherwise.
    #[inline]
    pub fn corners(&self, v: usize) -> &[u32] {
        &self.vertex_corners[self.vertex_corner_offsets[v]..self.vertex_corner_offsets[v + 1]]
    }

    /// Whether the corners of `v` are in fan order (see the module docs): `v` is interior with
    /// no flag and 3 to 16 faces, the closed fans of the classification's fast path.
    #[inline]
    pub fn is_fan_ordered(&self, v: usize) -> bool {
        let faces = self.vertex_corner_offsets[v + 1] - self.vertex_corner_offsets[v];
        self.vertex_kinds[v] == VertexKind::Interior
            && self.vertex_status[v].is_ok()
            && (3..=FAST_FAN).contains(&faces)
    }

    /// The order in which per-neighbour sums of `v` run, as positions in
    /// [`Topology::neighbors`]`(v)`: around the fan (each corner's next vertex, corners in
    /// order) where the corners are in fan order, so that a pass can sum while it walks the
    /// fan; ascending otherwise. Every neighbour comes exactly once either way.
    #[inline]
    pub fn neighbor_sum_order(&self, v: usize) -> NeighborSumOrder<'_> {
        if self.is_fan_ordered(v) {
            NeighborSumOrder::Fan(self.corner_slots(v).iter())
        } else {
            NeighborSumOrder::Ascending(0..self.neighbors(v).len())
        }
    }

    /// For each corner of [`Topology::corners`]`(v)`, the positions of its next and previous
    /// vertex in [`Topology::neighbors`]`(v)` ([`NO_SLOT`] past 65534 neighbours).
    #[inline]
    pub fn corner_slots(&self, v: usize) -> &[[u16; 2]] {
        &self.corner_slots[self.vertex_corner_offsets[v]..self.vertex_corner_offsets[v + 1]]
    }

    /// Distinct neighbours of vertex `v`, sorted ascending.
    #[inline]
    pub fn neighbors(&self, v: usize) -> &[u32] {
        &self.neighbors[self.neighbor_offsets[v]..self.neighbor_offsets[v + 1]]
    }

    /// Offset of vertex `v`'s first neighbour in the flat neighbour array; half-edge `(v, j)`
    /// has index `neighbor_offset(v) + position of j in neighbors(v)`.
    #[inline]
    pub fn neighbor_offset(&self, v: usize) -> usize {
        self.neighbor_offsets[v]
    }

    /// Total number of half-edges `(i, j)`, i.e. twice the number of edges.
    pub fn half_edge_count(&self) -> usize {
        self.neighbors.len()
    }

    pub fn vertex_kind(&self, v: usize) -> VertexKind {
        self.vertex_kinds[v]
    }

    pub fn vertex_kinds(&self) -> &[VertexKind] {
        &self.vertex_kinds
    }

    /// The topological part of each vertex's status (boundary, non-manifold, isolated,
    /// inconsistent orientation).
    pub fn vertex_status(&self) -> &[VertexStatus] {
        &self.vertex_status
    }

    /// The faces' layers set by [`Topology::with_cell_layers`], if any.
    pub fn cell_layers(&self) -> Option<CellLayers> {
        self.cell_layers
    }

    /// Records that the faces come in `layers` (an image's rows of squares), so the nD
    /// operators assemble `L` face by face. The caller vouches for the layout; the layered
    /// assembly checks each face against it and panics naming the face otherwise.
    pub fn with_cell_layers(mut self, layers: CellLayers) -> Self {
        self.cell_layers = Some(layers);
        self
    }
}

/// Number of edge-connected components among the non-isolated vertices, by a lock-free
/// parallel union-find (Anderson and Woll): roots only ever link to a smaller index with a
/// compare-and-swap, so every thread order yields the same partition and the same count.
fn count_edge_components(
    neighbor_offsets: &[usize],
    neighbors: &[u32],
    kinds: &[VertexKind],
) -> usize {
    use std::sync::atomic::{AtomicU32, Ordering::Relaxed};
    let n = kinds.len();
    let parent: Vec<AtomicU32> = (0..n as u32).map(AtomicU32::new).collect();
    let find = |mut x: u32| loop {
        let p = parent[x as usize].load(Relaxed);
        if p == x {
            return x;
        }
        let grand = parent[p as usize].load(Relaxed);
        // Path halving with a plain store: a non-root's parent is only ever replaced by one of
        // its ancestors, so whatever another thread wrote meanwhile, `grand` is still an
        // ancestor of x (a lost race only means less compression), and no lock is taken.
        parent[x as usize].store(grand, Relaxed);
        x = grand;
    };
    (0..n)
        .into_par_iter()
        .with_min_len(VERTEX_CHUNK)
        .for_each(|i| {
            for &j in &neighbors[neighbor_offsets[i]..neighbor_offsets[i + 1]] {
                if (j as usize) < i {
                    continue;
                }
                let (mut a, mut b) = (i as u32, j);
                loop {
                    a = find(a);
                    b = find(b);
                    if a == b {
                        break;
                    }
                    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
                    if parent[hi as usize]
                        .compare_exchange(hi, lo, Relaxed, Relaxed)
                        .is_ok()
                    {
                        break;
                    }
                }
            }
        });
    (0..n)
        .into_par_iter()
        .filter(|&v| kinds[v] != VertexKind::Isolated && parent[v].load(Relaxed) == v as u32)
        .count()
}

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

use rayon::prelude::*;

use super::SurfaceMesh;
use crate::engine::memory::{
    advise_huge_pages, assume_filled, collect_populated, populate_for_write, unfilled,
};
use crate::engine::parallel::{CellLayers, split_rows_mut};
use crate::engine::status::VertexStatus;

/// What a vertex's 1-ring looks like.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VertexKind {
    /// One closed fan of faces, every edge with exactly two faces.
    Interior,
    /// One open fan: exactly two of its edges have one face.
    Boundary,
    /// An edge with more than two faces, or several fans meeting at the vertex (a pinch).
    NonManifold,
    /// No face uses the vertex.
    Isolated,
}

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

/// Per-chunk output of the parallel vertex pass that is not written in place: the
/// neighbour lists (their lengths are known only afterwards), concatenated in vertex order.
#[derive(Default)]
struct ChunkTopology {
    neighbor_counts: Vec<usize>,
    neighbors: Vec<u32>,
    boundary_edges: Vec<[u32; 2]>,
    edges: usize,
    non_manifold_edges: usize,
    inconsistent_edges: usize,
    /// The chunk's isolated, non-manifold and boundary vertices.
    isolated_vertices: usize,
    non_manifold_vertices: usize,
    boundary_vertices: usize,
}

/// One vertex's share of the in-place outputs: its corners (reordered along the fan by the
/// closed-fan path), their slots, its kind and status.
struct VertexOut<'a> {
    corners: &'a mut [u32],
    corner_slots: &'a mut [[u16; 2]],
    kind: &'a mut VertexKind,
    status: &'a mut VertexStatus,
}

/// One entry per (corner, adjacent edge) of a vertex, packed so that sorting the plain integers
/// groups the entries by edge: bits 32.. the other endpoint, 1..32 the corner's local index,
/// bit 0 whether the face traverses the edge leaving the vertex.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct EdgeUse(u64);

impl EdgeUse {
    fn new(other: u32, local_face: u32, leaving: bool) -> Self {
        Self((other as u64) << 32 | (local_face as u64) << 1 | leaving as u64)
    }
    fn other(self) -> u32 {
        (self.0 >> 32) as u32
    }
    fn local_face(self) -> u32 {
        (self.0 as u32) >> 1
    }
    fn leaving(self) -> bool {
        self.0 & 1 == 1
    }
}

/// A corner's `[next, previous]` vertices in one `u64` (next in the low half).
#[inline]
fn pack_ring([next, prev]: [u32; 2]) -> u64 {
    next as u64 | (prev as u64) << 32
}

#[inline]
fn unpack_ring(packed: u64) -> [u32; 2] {
    [packed as u32, (packed >> 32) as u32]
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

/// Slot value for a neighbour position that does not fit in `u16` (valence >= 65535).
pub const NO_SLOT: u16 = u16::MAX;

const VERTEX_CHUNK: usize = 8192;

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
                    let mut out = classify_chunk(chunk, slots, corners, kinds, status);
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

/// The chunks' neighbour lists as one CSR array `(offsets, neighbors)`, copied in parallel.
fn concatenate_neighbors(chunks: &[ChunkTopology], vertex_count: usize) -> (Vec<usize>, Vec<u32>) {
    let mut chunk_starts = Vec::with_capacity(chunks.len() + 1);
    chunk_starts.push(0);
    for c in chunks {
        chunk_starts.push(chunk_starts.last().unwrap() + c.neighbors.len());
    }
    // Unfilled, not zeroed: glibc would clear reused heap memory with a serial `memset`, and
    // the chunks below write every entry (the counts are asserted).
    let mut offsets = unfilled::<usize>(vertex_count + 1);
    let mut neighbors = unfilled::<u32>(*chunk_starts.last().unwrap());
    offsets[0].write(0);
    let mut pieces = Vec::with_capacity(chunks.len());
    let mut rest = &mut neighbors[..];
    for c in chunks {
        let (piece, tail) = rest.split_at_mut(c.neighbors.len());
        pieces.push(piece);
        rest = tail;
    }
    assert_eq!(
        chunks.len(),
        vertex_count.div_ceil(VERTEX_CHUNK),
        "one chunk per VERTEX_CHUNK vertices"
    );
    offsets[1..]
        .par_chunks_mut(VERTEX_CHUNK)
        .zip(pieces)
        .zip(chunks)
        .zip(&chunk_starts)
        .for_each(|(((offsets, piece), chunk), &start)| {
            assert_eq!(
                offsets.len(),
                chunk.neighbor_counts.len(),
                "a count per vertex"
            );
            populate_for_write(offsets);
            populate_for_write(piece);
            let mut last = start;
            for (o, &n) in offsets.iter_mut().zip(&chunk.neighbor_counts) {
                last += n;
                o.write(last);
            }
            for (to, &from) in piece.iter_mut().zip(&chunk.neighbors) {
                to.write(from);
            }
        });
    // SAFETY: offsets[0] and every chunk's offsets (one per vertex, asserted) and neighbours
    // (each piece is its chunk's length) were written, and the chunks cover both arrays.
    unsafe { (assume_filled(offsets), assume_filled(neighbors)) }
}

/// Largest fan the fast path handles (on the stack); larger fans take the general path.
const FAST_FAN: usize = 16;

/// The fast path of [`classify_vertex`] for the common case, an interior vertex with one
/// closed, consistently oriented fan: each neighbour is exactly one corner's next vertex and
/// exactly one other corner's previous vertex, and following the corners from previous to next
/// vertex visits all of them in one cycle. Writes the vertex to `vertex_out` and `out` and
/// returns true in that case; returns false otherwise, with the corners as they came and
/// nothing written but (some) slots, which the general path rewrites. `ring[i]` is corner
/// `i`'s packed `[next, previous]` vertices; `padded`, where the array holds that many, is
/// the FAST_FAN entries from the ring's first (the ring, then other vertices' entries).
///
/// The vertex's corners (and slots) are rewritten in fan order: corner `t`'s previous vertex
/// is corner `t - 1`'s next vertex (cyclically), starting at the corner whose previous vertex
/// is the smallest neighbour, so the order depends on the faces' vertices, not on their order
/// in the mesh. The per-vertex pass walks the fan in this order (see `operators::lanes`).
///
/// Branch-free where the general path branches: ranks by counting (`k^2` comparisons that
/// compile to flag arithmetic) instead of matching and sorting, whose data-dependent branches
/// the processor mispredicts at every vertex.
#[inline(always)]
fn classify_closed_fan(
    v: u32,
    ring: &[u64],
    padded: Option<&[u64; FAST_FAN]>,
    vertex_out: &mut VertexOut<'_>,
    out: &mut ChunkTopology,
) -> bool {
    let k = ring.len();
    if !(3..=FAST_FAN).contains(&k) {
        return false;
    }
    // Each corner's next and previous vertex in FAST_FAN lanes, split from FAST_FAN packed
    // entries loaded at once: the ring and whatever follows it in the array (`padded`), whose
    // lanes past `k` are computed on but never read. Storing the k entries one by one and
    // loading the lanes back as vectors stalled on the loads (a vector load of narrower stores
    // still in flight cannot be forwarded): a fifth of the classification's samples.
    let packed: [u64; FAST_FAN] = match padded {
        Some(window) => *window,
        None => {
            let mut window = [0u64; FAST_FAN];
            for (w, &r) in window.iter_mut().zip(ring) {
                *w = r;
            }
            window
        }
    };
    let next: [u32; FAST_FAN] = std::array::from_fn(|i| unpack_ring(packed[i])[0]);
    let prev: [u32; FAST_FAN] = std::array::from_fn(|i| unpack_ring(packed[i])[1]);
    // The corners as they come (face order), copied here, in a loop that is not a bare copy
    // (which would compile to a `memcpy` call), for the reordering at the end.
    let mut face_order = [0u32; FAST_FAN];
    for (slot, &corner) in face_order.iter_mut().zip(vertex_out.corners.iter()) {
        *slot = corner;
    }
    // Rank of each corner's next and previous vertex among the next vertices, and how many
    // next vertices equal each previous one: one pass over the next vertices updates every
    // corner's counts at once, in fixed-width lanes the compiler packs into vector compares
    // (8 % fewer instructions for the whole topology than a count per corner).
    let mut below_n = [0u32; FAST_FAN];
    let mut below_p = [0u32; FAST_FAN];
    let mut equal_p = [0u32; FAST_FAN];
    for &m in &next[..k] {
        for i in 0..FAST_FAN {
            below_n[i] += (m < next[i]) as u32;
            below_p[i] += (m < prev[i]) as u32;
            equal_p[i] += (m == prev[i]) as u32;
        }
    }
    let next = &next[..k];
    // The ranks themselves: below_n for next, below_p for previous vertices.
    let (rank_next, rank_prev) = (&below_n, &below_p);
    let (mut next_ranks_seen, mut prev_ranks_seen) = (0u32, 0u32);
    let mut each_prev_once = true;
    let mut owned_edges = 0;
    for i in 0..k {
        next_ranks_seen |= 1 << below_n[i];
        prev_ranks_seen |= 1 << below_p[i];
        each_prev_once &= equal_p[i] == 1;
        owned_edges += (next[i] > v) as usize;
    }
    // Distinct next vertices (their ranks are a permutation), and the previous vertices the
    // same set, each once: every edge of the vertex has two faces, traversed in opposite
    // directions.
    let all = (1u32 << k) - 1;
    if next_ranks_seen != all || prev_ranks_seen != all || !each_prev_once {
        return false;
    }
    // One fan: corner i links neighbour rank_prev[i] to neighbour rank_next[i]; that
    // permutation must be a single cycle (several are a pinch). Walking it from the corner
    // whose previous vertex is the smallest neighbour gives the fan order, in which the
    // corners, their slots and the sorted neighbours are written as the walk goes.
    // `link` gives the walk one load per step on its dependency chain; `corner_from` is read
    // off the chain.
    let mut corner_from = [0u8; FAST_FAN];
    let mut link = [0u8; FAST_FAN];
    for i in 0..k {
        corner_from[rank_prev[i] as usize] = i as u8;
        link[rank_prev[i] as usize] = rank_next[i] as u8;
    }
    // The sorted neighbours are written straight into the chunk's list (FAST_FAN entries
    // made room for, the tail cut after the walk), not into a local array copied there after:
    // that copy's vector loads of the walk's scalar stores stalled like the ones above.
    let len = out.neighbors.len();
    out.neighbors.resize(len + FAST_FAN, 0);
    let sorted = &mut out.neighbors[len..];
    let mut at = 0u8;
    let mut pinched = false;
    let placed = vertex_out
        .corners
        .iter_mut()
        .zip(vertex_out.corner_slots.iter_mut());
    for (s, (corner, slot)) in placed.enumerate() {
        if s > 0 && at == 0 {
            pinched = true;
            break;
        }
        let (from, to) = (at, link[at as usize]);
        let i = corner_from[from as usize] as usize;
        *corner = face_order[i];
        *slot = [to as u16, from as u16];
        sorted[to as usize] = next[i];
        at = to;
    }
    if pinched {
        // Back to face order for the general path (which rewrites every slot).
        vertex_out.corners.copy_from_slice(&face_order[..k]);
        out.neighbors.truncate(len);
        return false;
    }
    out.neighbors.truncate(len + k);
    out.edges += owned_edges;
    out.neighbor_counts.push(k);
    *vertex_out.kind = VertexKind::Interior;
    *vertex_out.status = VertexStatus::OK;
    true
}

/// Counting sort of corners by vertex: `(offsets, corners)` with offsets of length `#V + 1`,
/// corner `K * cell + k` being vertex `cells[cell][k]`. Corners of each vertex come out sorted
/// by cell because cells are visited in order. Shared with the tetrahedral complexes.
pub(crate) fn vertex_corners<const K: usize>(
    cells: &[[u32; K]],
    vertex_count: usize,
) -> (Vec<usize>, Vec<u32>) {
    let (offsets, corners, _) =
        corner_lists(cells, vertex_count, None::<fn(&[u32; K], usize) -> u64>);
    (offsets, corners)
}

/// Cells below which [`corner_lists`] runs as one part.
const PARALLEL_CELLS: usize = 1 << 16;

/// [`vertex_corners`] with, optionally, a payload per corner, `payload(cell, k)`, laid out like
/// the corners (for triangles the packed `[next, previous]` vertices, so that the vertex pass
/// reads each fan sequentially instead of looking every face up); empty without one.
///
/// Parallel over parts of the cells: each part counts its corners per vertex, a prefix pass
/// gives every part its own first slot per vertex (parts in cell order, so corners stay sorted
/// by cell), and each part scatters into its disjoint slots. The slots are atomics only so that
/// the parts can share the arrays without `unsafe`; relaxed stores are plain stores.
fn corner_lists<const K: usize, P: Fn(&[u32; K], usize) -> u64 + Sync>(
    cells: &[[u32; K]],
    vertex_count: usize,
    payload: Option<P>,
) -> (Vec<usize>, Vec<u32>, Vec<u64>) {
    use std::sync::atomic::{AtomicU32, AtomicU64, Ordering::Relaxed};
    let total = K * cells.len();
    assert!(
        u32::try_from(total).is_ok(),
        "corner ids are u32: {total} corners"
    );
    let parts = if cells.len() < PARALLEL_CELLS {
        1
    } else {
        rayon::current_num_threads().clamp(1, 8)
    };
    let part_len = cells.len().div_ceil(parts).max(1);
    let mut cursors: Vec<Vec<u32>> = cells
        .par_chunks(part_len)
        .map(|part| {
            let mut counts = vec![0u32; vertex_count];
            // Counted at random: mapped first, not faulted in page by page.
            advise_huge_pages(&mut counts);
            populate_for_write(&mut counts);
            for f in part {
                for &v in f {
                    counts[v as usize] += 1;
                }
            }
            counts
        })
        .collect();
    let mut offsets = collect_populated(vertex_count + 1, |_| 0usize);
    let mut next = 0u32;
    for (v, offset) in offsets[..vertex_count].iter_mut().enumerate() {
        *offset = next as usize;
        for cursor in cursors.iter_mut() {
            let count = cursor[v];
            cursor[v] = next;
            next += count;
        }
    }
    offsets[vertex_count] = total;
    // Written here in parallel, each piece mapped first (see `engine::memory`), rather than
    // faulted in page by page at random by the scatter below.
    let corners: Vec<AtomicU32> = collect_populated(total, |_| AtomicU32::new(0));
    let payloads: Vec<AtomicU64> = match payload {
        Some(_) => collect_populated(total, |_| AtomicU64::new(0)),
        None => Vec::new(),
    };
    cells
        .par_chunks(part_len)
        .zip(cursors.par_iter_mut())
        .enumerate()
        .for_each(|(p, (part, cursor))| {
            for (i, f) in part.iter().enumerate() {
                let cell = p * part_len + i;
                for (k, &v) in f.iter().enumerate() {
                    let slot = cursor[v as usize] as usize;
                    cursor[v as usize] += 1;
                    corners[slot].store((K * cell + k) as u32, Relaxed);
                    if let Some(payload) = &payload {
                        payloads[slot].store(payload(f, k), Relaxed);
                    }
                }
            }
        });
    // Same size and alignment: these collects reuse the allocations.
    (
        offsets,
        corners.into_iter().map(AtomicU32::into_inner).collect(),
        payloads.into_iter().map(AtomicU64::into_inner).collect(),
    )
}

/// What [`classify_chunk`] reads: the chunk's first vertex, the corner offsets and each
/// corner's packed `[next, previous]` vertices (in the corners' original, face order).
#[derive(Clone, Copy)]
struct ChunkInputs<'a> {
    start: usize,
    offsets: &'a [usize],
    ring: &'a [u64],
}

/// Classifies the vertices `start..start + kinds.len()`, writing their corners and slots
/// (`corners`, `slots`: the chunk's shares of `vertex_corners` and `corner_slots`), kinds and
/// status in place.
fn classify_chunk(
    chunk: ChunkInputs<'_>,
    slots: &mut [[u16; 2]],
    corners: &mut [u32],
    kinds: &mut [VertexKind],
    status: &mut [VertexStatus],
) -> ChunkTopology {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2, checked just above.
        return unsafe { classify_chunk_avx2(chunk, slots, corners, kinds, status) };
    }
    classify_chunk_portable(chunk, slots, corners, kinds, status)
}

/// [`classify_chunk_portable`] compiled for AVX2: the closed-fan test's counting lanes are
/// 8 `u32` wide instead of 4 (integer work: the same result either way).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn classify_chunk_avx2(
    chunk: ChunkInputs<'_>,
    slots: &mut [[u16; 2]],
    corners: &mut [u32],
    kinds: &mut [VertexKind],
    status: &mut [VertexStatus],
) -> ChunkTopology {
    classify_chunk_portable(chunk, slots, corners, kinds, status)
}

#[inline(always)]
fn classify_chunk_portable(
    chunk: ChunkInputs<'_>,
    mut slots: &mut [[u16; 2]],
    mut corners: &mut [u32],
    kinds: &mut [VertexKind],
    status: &mut [VertexStatus],
) -> ChunkTopology {
    // Room for every neighbour list of a manifold chunk (a closed fan has as many neighbours
    // as corners, an open one one more) and the closed-fan path's fixed-size append, so that
    // the lists do not grow by copying.
    let corner_count = chunk.offsets[chunk.start + kinds.len()] - chunk.offsets[chunk.start];
    let mut out = ChunkTopology {
        neighbor_counts: Vec::with_capacity(kinds.len()),
        neighbors: Vec::with_capacity(corner_count + kinds.len() + FAST_FAN),
        ..Default::default()
    };
    populate_for_write(out.neighbors.spare_capacity_mut());
    populate_for_write(out.neighbor_counts.spare_capacity_mut());
    let mut uses = Vec::new();
    let mut fans = Vec::new();
    for (local, (kind, status)) in kinds.iter_mut().zip(status).enumerate() {
        let v = chunk.start + local;
        let range = chunk.offsets[v]..chunk.offsets[v + 1];
        let (own_slots, rest) = std::mem::take(&mut slots).split_at_mut(range.len());
        slots = rest;
        let (own_corners, rest) = std::mem::take(&mut corners).split_at_mut(range.len());
        corners = rest;
        let vertex_out = VertexOut {
            corners: own_corners,
            corner_slots: own_slots,
            kind,
            status,
        };
        let padded = chunk
            .ring
            .get(range.start..range.start + FAST_FAN)
            .map(|window| window.try_into().expect("FAST_FAN entries"));
        classify_vertex(
            v as u32,
            &chunk.ring[range],
            padded,
            &mut uses,
            &mut fans,
            vertex_out,
            &mut out,
        );
    }
    out
}

/// Classifies vertex `v` from its corners and their `[next, previous]` vertices: distinct
/// neighbours, edge face counts, orientation and the number of face fans. Writes the vertex's
/// slots, kind and status to `vertex_out` and appends the rest to `out`.
#[inline(always)]
fn classify_vertex(
    v: u32,
    ring: &[u64],
    padded: Option<&[u64; FAST_FAN]>,
    uses: &mut Vec<EdgeUse>,
    fans: &mut Vec<u32>,
    mut vertex_out: VertexOut<'_>,
    out: &mut ChunkTopology,
) {
    if ring.is_empty() {
        out.neighbor_counts.push(0);
        *vertex_out.kind = VertexKind::Isolated;
        *vertex_out.status = VertexStatus::ISOLATED;
        return;
    }
    if !classify_closed_fan(v, ring, padded, &mut vertex_out, out) {
        classify_general(v, ring, uses, fans, &mut vertex_out, out);
    }
}

/// The general path of [`classify_vertex`]: any fan, sorted edge uses and a union-find over
/// the vertex's faces.
fn classify_general(
    v: u32,
    ring: &[u64],
    uses: &mut Vec<EdgeUse>,
    fans: &mut Vec<u32>,
    vertex_out: &mut VertexOut<'_>,
    out: &mut ChunkTopology,
) {
    let mut status = VertexStatus::OK;
    uses.clear();
    for (local_face, &r) in ring.iter().enumerate() {
        let [next, prev] = unpack_ring(r);
        let local_face = local_face as u32;
        uses.push(EdgeUse::new(next, local_face, true));
        uses.push(EdgeUse::new(prev, local_face, false));
    }
    uses.sort_unstable();
    let slots = &mut *vertex_out.corner_slots;
    slots.fill([NO_SLOT; 2]);

    // Union-find over the vertex's faces: two faces are in one fan when they share an edge.
    fans.clear();
    fans.extend(0..ring.len() as u32);
    let mut boundary = 0usize;
    let mut non_manifold = false;
    let mut start = 0;
    let mut distinct = 0;
    while start < uses.len() {
        let other = uses[start].other();
        let mut end = start + 1;
        while end < uses.len() && uses[end].other() == other {
            end += 1;
        }
        let group = &uses[start..end];
        let slot = u16::try_from(distinct).unwrap_or(NO_SLOT);
        for u in group {
            slots[u.local_face() as usize][!u.leaving() as usize] = slot;
        }
        let owns_edge = other > v;
        out.neighbors.push(other);
        distinct += 1;
        match group.len() {
            1 => {
                boundary += 1;
                if owns_edge {
                    out.boundary_edges.push([v, other]);
                }
            }
            2 => {
                if group[0].leaving() == group[1].leaving() {
                    status.insert(VertexStatus::INCONSISTENT_ORIENTATION);
                    if owns_edge {
                        out.inconsistent_edges += 1;
                    }
                }
                union(fans, group[0].local_face(), group[1].local_face());
            }
            _ => {
                non_manifold = true;
                if owns_edge {
                    out.non_manifold_edges += 1;
                }
            }
        }
        if owns_edge {
            out.edges += 1;
        }
        start = end;
    }
    out.neighbor_counts.push(distinct);
    let fan_count = (0..fans.len() as u32)
        .filter(|&x| find(fans, x) == x)
        .count();
    if boundary > 0 {
        // Also on a non-manifold vertex: it lies on the boundary too (smoothing holds it).
        status.insert(VertexStatus::BOUNDARY);
    }
    let kind = if non_manifold || fan_count != 1 {
        status.insert(VertexStatus::NON_MANIFOLD);
        VertexKind::NonManifold
    } else if boundary > 0 {
        VertexKind::Boundary
    } else {
        VertexKind::Interior
    };
    *vertex_out.kind = kind;
    *vertex_out.status = status;
}

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let grand = parent[parent[x as usize] as usize];
        parent[x as usize] = grand;
        x = grand;
    }
    x
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        parent[hi as usize] = lo;
    }
}

/// Number of connected components of the graph with the given edges, among the vertices that
/// touch at least one edge.
fn count_components(vertex_count: usize, edges: impl Iterator<Item = [u32; 2]>) -> usize {
    let mut parent: Vec<u32> = (0..vertex_count as u32).collect();
    let mut touched = vec![false; vertex_count];
    for [a, b] in edges {
        touched[a as usize] = true;
        touched[b as usize] = true;
        union(&mut parent, a, b);
    }
    (0..vertex_count)
        .filter(|&v| touched[v] && find(&mut parent, v as u32) == v as u32)
        .count()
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::mesh::TriMesh;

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
        let m = TriMesh::new(
            vec![
                [0.0; 3],
                [1.0, 0.0, 0.0],
                [1.0, 1.0, 0.0],
                [0.0, 1.0, 0.0],
                [5.0; 3],
            ],
            vec![[0, 1, 2], [0, 2, 3]],
        )
        .unwrap();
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
        let m = TriMesh::new(
            vec![[0.0; 3], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
            vec![[0, 1, 2], [0, 3, 2]],
        )
        .unwrap();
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

    fn classify_with(
        v: u32,
        ring: &[u64],
        padded: Option<&[u64; FAST_FAN]>,
        fast: bool,
    ) -> Classified {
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
}

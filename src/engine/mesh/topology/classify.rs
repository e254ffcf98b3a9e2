//! The per-vertex classification behind [`super::Topology`]: each vertex's edges, kind and
//! fan from its corners alone (the fast path for closed fans, the general path for the rest).

use crate::engine::memory::populate_for_write;
use crate::engine::simd::avx2_or_portable;
use crate::engine::status::VertexStatus;

use super::union_find::{find, union};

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

/// Slot value for a neighbour position that does not fit in `u16` (valence >= 65535).
pub const NO_SLOT: u16 = u16::MAX;

/// Vertices per chunk of the parallel vertex pass.
pub(super) const VERTEX_CHUNK: usize = 8192;

/// Per-chunk output of the parallel vertex pass that is not written in place: the
/// neighbour lists (their lengths are known only afterwards), concatenated in vertex order.
#[derive(Default)]
pub(super) struct ChunkTopology {
    pub(super) neighbor_counts: Vec<usize>,
    pub(super) neighbors: Vec<u32>,
    pub(super) boundary_edges: Vec<[u32; 2]>,
    pub(super) edges: usize,
    pub(super) non_manifold_edges: usize,
    pub(super) inconsistent_edges: usize,
    /// The chunk's isolated, non-manifold and boundary vertices.
    pub(super) isolated_vertices: usize,
    pub(super) non_manifold_vertices: usize,
    pub(super) boundary_vertices: usize,
}

/// One vertex's share of the in-place outputs: its corners (reordered along the fan by the
/// closed-fan path), their slots, its kind and status.
pub(super) struct VertexOut<'a> {
    pub(super) corners: &'a mut [u32],
    pub(super) corner_slots: &'a mut [[u16; 2]],
    pub(super) kind: &'a mut VertexKind,
    pub(super) status: &'a mut VertexStatus,
}

/// One entry per (corner, adjacent edge) of a vertex, packed so that sorting the plain integers
/// groups the entries by edge: bits 32.. the other endpoint, 1..32 the corner's local index,
/// bit 0 whether the face traverses the edge leaving the vertex.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(super) struct EdgeUse(u64);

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
pub(super) fn pack_ring([next, prev]: [u32; 2]) -> u64 {
    next as u64 | (prev as u64) << 32
}

#[inline]
fn unpack_ring(packed: u64) -> [u32; 2] {
    [packed as u32, (packed >> 32) as u32]
}

/// Largest fan the fast path handles (on the stack); larger fans take the general path.
pub(super) const FAST_FAN: usize = 16;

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
/// in the mesh. The per-vertex pass walks the fan in this order (see `operators::curvature::lanes`).
///
/// Branch-free where the general path branches: ranks by counting (`k^2` comparisons that
/// compile to flag arithmetic) instead of matching and sorting, whose data-dependent branches
/// the processor mispredicts at every vertex.
#[inline(always)]
pub(super) fn classify_closed_fan(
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
/// What [`classify_chunk`] reads: the chunk's first vertex, the corner offsets and each
/// corner's packed `[next, previous]` vertices (in the corners' original, face order).
#[derive(Clone, Copy)]
pub(super) struct ChunkInputs<'a> {
    pub(super) start: usize,
    pub(super) offsets: &'a [usize],
    pub(super) ring: &'a [u64],
}

/// What [`classify_chunk`] writes in place for the chunk's vertices: their corners and slots
/// (the chunk's shares of `vertex_corners` and `corner_slots`), kinds and status.
pub(super) struct ChunkOutputs<'a> {
    pub(super) slots: &'a mut [[u16; 2]],
    pub(super) corners: &'a mut [u32],
    pub(super) kinds: &'a mut [VertexKind],
    pub(super) status: &'a mut [VertexStatus],
}

/// Classifies the vertices `start..start + kinds.len()` into `outputs`.
pub(super) fn classify_chunk(chunk: ChunkInputs<'_>, outputs: ChunkOutputs<'_>) -> ChunkTopology {
    avx2_or_portable!(classify_chunk_avx2, classify_chunk_portable(chunk, outputs))
}

/// [`classify_chunk_portable`] compiled for AVX2: the closed-fan test's counting lanes are
/// 8 `u32` wide instead of 4 (integer work: the same result either way).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn classify_chunk_avx2(chunk: ChunkInputs<'_>, outputs: ChunkOutputs<'_>) -> ChunkTopology {
    classify_chunk_portable(chunk, outputs)
}

#[inline(always)]
fn classify_chunk_portable(chunk: ChunkInputs<'_>, outputs: ChunkOutputs<'_>) -> ChunkTopology {
    let ChunkOutputs {
        mut slots,
        mut corners,
        kinds,
        status,
    } = outputs;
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
pub(super) fn classify_general(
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

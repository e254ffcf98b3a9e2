//! The estimators' per-vertex passes: every vertex's value computed once, in parallel, in an
//! order that follows the faces, and stored at the vertex's index.
//!
//! A vertex's estimate reads its neighbourhood: the positions, normals and face measures of the
//! vertices and faces around it. Visited in index order, consecutive vertices of a mesh whose
//! vertex numbering does not follow its surface (a subdivided mesh, where each level's new
//! vertices are numbered after all the older ones, or a decimated or merged one) touch memory far
//! apart, and each ball's reads miss the caches. Visited in the order in which the faces first
//! use the vertices ([`VisitOrder::face_first`]), consecutive vertices share faces wherever the faces
//! are stored in an order that follows the surface (as meshers, scanners' reconstructions and
//! subdivision write them), so their reads hit what the previous vertex loaded. Each vertex's
//! value does not depend on the order (nothing is carried from one vertex to the next but
//! buffers), so the results are the same bits in any order and with any number of threads.

use std::mem::MaybeUninit;
use std::sync::Mutex;

use rayon::prelude::*;

use crate::engine::estimators::VertexOutcome;
use crate::engine::memory::{assume_filled, populate_for_write, unfilled};
use crate::engine::mesh::TriMesh;
use crate::engine::parallel::VERTEX_CHUNK;

/// A permutation of a mesh's vertex indices: the order in which the per-vertex passes visit
/// the vertices. A type of its own so that only [`VisitOrder::face_first`] (and, in tests, a
/// checked permutation) makes one: the passes write each vertex's slot once without checking
/// that every index occurs once, which the permutation guarantees.
pub(crate) struct VisitOrder(Vec<u32>);

impl VisitOrder {
    /// The vertices `0..mesh.vertex_count()` in the order in which the faces, in order, first
    /// use them (each face's corners in order), then the vertices no face uses, ascending. One
    /// serial pass over the faces with a bit per vertex (about 10 ms for a million vertices).
    pub(crate) fn face_first(mesh: &TriMesh) -> Self {
        let vertex_count = mesh.vertex_count();
        let mut seen = vec![0u64; vertex_count.div_ceil(64)];
        let mut order = Vec::with_capacity(vertex_count);
        let mut visit = |v: u32| {
            let (word, bit) = (&mut seen[v as usize / 64], 1u64 << (v % 64));
            if *word & bit == 0 {
                *word |= bit;
                order.push(v);
            }
        };
        for face in mesh.faces() {
            face.iter().for_each(|&v| visit(v));
        }
        // Vertices no face uses (isolated), ascending.
        (0..vertex_count as u32).for_each(&mut visit);
        Self(order)
    }

    /// `order`, which must be a permutation of `0..order.len()` (checked).
    #[cfg(test)]
    fn from_permutation(order: Vec<u32>) -> Self {
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert!(sorted.iter().enumerate().all(|(i, &v)| i == v as usize));
        Self(order)
    }
}

/// Runs `per_vertex` on every vertex `computed` accepts, in parallel over chunks of
/// [`VERTEX_CHUNK`] vertices of `order`; the results come in vertex order, `None` for the
/// others and where `per_vertex` gives none (the vertex is not estimated after all). A chunk
/// takes a scratch from a pool (made by `init` when the pool is empty) and gives it back, so
/// there are about as many scratches as threads: each holds a bit per mesh vertex
/// ([`super::neighbourhood::Neighbourhood`]), too much to build for every rayon split.
pub(crate) fn per_vertex<S: Send>(
    order: &VisitOrder,
    computed: &(dyn Fn(usize) -> bool + Sync),
    init: impl Fn() -> S + Sync + Send,
    per_vertex: impl Fn(&mut S, usize) -> Option<VertexOutcome> + Sync + Send,
) -> Vec<Option<VertexOutcome>> {
    per_vertex_values(order, init, |scratch, v| {
        computed(v).then(|| per_vertex(scratch, v)).flatten()
    })
}

/// [`per_vertex`]'s loop for any per-vertex value: `value(scratch, v)` for every vertex of
/// `order`, visited in that order and stored at index `v`. The output's pages are mapped first, chunk by chunk in parallel
/// ([`populate_for_write`]): the writes land all over the array, and filling it first would be
/// a serial pass over fresh memory (72 bytes a vertex for the outcomes, 24 for normals).
pub(crate) fn per_vertex_values<S: Send, T: Send>(
    order: &VisitOrder,
    init: impl Fn() -> S + Sync + Send,
    value: impl Fn(&mut S, usize) -> T + Sync + Send,
) -> Vec<T> {
    per_vertex_groups(order, init, |scratch, group: &[usize]| {
        [value(scratch, group[0])]
    })
}

/// [`per_vertex_values`] with the vertices handed to `values` in groups of up to `G` (a chunk's
/// last group may be shorter), for a pass that computes `G` vertices at once in vector lanes:
/// `values(scratch, group)` gives the group's values in its order (entries past the group's
/// length are ignored).
pub(crate) fn per_vertex_groups<S: Send, T: Send, const G: usize>(
    order: &VisitOrder,
    init: impl Fn() -> S + Sync + Send,
    values: impl Fn(&mut S, &[usize]) -> [T; G] + Sync + Send,
) -> Vec<T> {
    let order = &order.0;
    let vertex_count = order.len();
    let pool = Mutex::new(Vec::new());
    let mut out = unfilled(vertex_count);
    out.par_chunks_mut(VERTEX_CHUNK)
        .for_each(populate_for_write);
    let slots = Slots(out.as_mut_ptr());
    order.par_chunks(VERTEX_CHUNK).for_each(|chunk| {
        let taken = pool.lock().expect("no panic while held").pop();
        let mut scratch = taken.unwrap_or_else(&init);
        for group in chunk.chunks(G) {
            let mut vertices = [0; G];
            for (slot, &v) in vertices.iter_mut().zip(group) {
                *slot = v as usize;
            }
            let group = &vertices[..group.len()];
            for (&v, value) in group.iter().zip(values(&mut scratch, group)) {
                // SAFETY: `order` is a permutation of `0..vertex_count` (`VisitOrder`), so `v`
                // is in bounds and no other task writes slot `v`.
                unsafe { slots.write(v, value) };
            }
        }
        pool.lock().expect("no panic while held").push(scratch);
    });
    // SAFETY: `order` is a permutation of the indices, so every entry was written above.
    unsafe { assume_filled(out) }
}

/// The output array of [`per_vertex_values`], written by the tasks at the disjoint indices
/// their chunks of the order name.
struct Slots<T>(*mut MaybeUninit<T>);

// SAFETY: the tasks write disjoint entries (see `per_vertex_values`) of values that are `Send`.
unsafe impl<T: Send> Sync for Slots<T> {}

impl<T> Slots<T> {
    /// Writes entry `i`.
    ///
    /// # Safety
    /// `i` must be in bounds, and no other thread may access entry `i` meanwhile.
    unsafe fn write(&self, i: usize, value: T) {
        // SAFETY: as the caller promises.
        unsafe { (*self.0.add(i)).write(value) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two triangles sharing an edge, numbered against their order, and a vertex no face uses.
    fn mesh() -> TriMesh {
        let positions = vec![
            [0.0, 0.0, 0.0],
            [9.0, 9.0, 9.0],
            [1.0, 1.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
        ];
        TriMesh::new(positions, vec![[3, 2, 0], [0, 2, 4]]).unwrap()
    }

    #[test]
    fn the_faces_first_use_then_the_unused_vertices() {
        assert_eq!(VisitOrder::face_first(&mesh()).0, [3, 2, 0, 4, 1]);
    }

    /// Each value lands at its vertex's index whatever the order and the number of threads,
    /// and every vertex is visited once (a chunk boundary falls inside the order).
    #[test]
    fn values_are_stored_by_vertex_in_any_order() {
        let n = 3 * VERTEX_CHUNK + 17;
        // A fixed shuffle: a permutation by a multiplier prime to n.
        let order = VisitOrder::from_permutation(
            (0..n as u64)
                .map(|v| ((v * 7919) % n as u64) as u32)
                .collect(),
        );
        let visits = std::sync::atomic::AtomicUsize::new(0);
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let values = pool.install(|| {
                per_vertex_values(&order, Vec::<u32>::new, |scratch, v| {
                    visits.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    scratch.push(v as u32);
                    (v * v) as u64
                })
            });
            assert_eq!(values, (0..n as u64).map(|v| v * v).collect::<Vec<_>>());
        }
        assert_eq!(visits.into_inner(), 2 * n);
    }
}

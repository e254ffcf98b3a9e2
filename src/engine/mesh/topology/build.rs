//! Building [`super::Topology`]'s arrays: the corner lists (a parallel counting sort of the
//! corners by vertex) and the neighbour CSR concatenated from the classification's chunks.

use rayon::prelude::*;

use crate::engine::memory::{
    advise_huge_pages, assume_filled, collect_populated, populate_for_write, unfilled,
};

use super::classify::{ChunkTopology, VERTEX_CHUNK};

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
pub(super) fn corner_lists<const K: usize, P: Fn(&[u32; K], usize) -> u64 + Sync>(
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

/// The chunks' neighbour lists as one CSR array `(offsets, neighbors)`, copied in parallel.
pub(super) fn concatenate_neighbors(
    chunks: &[ChunkTopology],
    vertex_count: usize,
) -> (Vec<usize>, Vec<u32>) {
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

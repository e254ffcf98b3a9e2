//! Helpers for the engine's one parallel pattern: vertices split into contiguous chunks, each
//! chunk written by one rayon task into disjoint slices of the output arrays (no atomics, no
//! locks, deterministic results whatever the thread count).

/// Vertices per parallel task: large enough to amortise scheduling, small enough to balance
/// two to many cores.
pub const VERTEX_CHUNK: usize = 4096;

/// Cells in consecutive layers, as the squares of an image come row by row and the cubes of a
/// volume slice by slice: layer `s` is cells `[s * cells, (s + 1) * cells)`, and its cells use
/// only vertices `[s * vertices, (s + 2) * vertices)` (the two rows or planes of samples it lies
/// between). Layers of one parity then touch disjoint vertices, which lets
/// [`crate::engine::nd::operator::fill_stiffness`] assemble cell by cell, computing each cell's
/// terms once, the layers of one parity in parallel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CellLayers {
    /// Cells per layer.
    pub cells: usize,
    /// Vertices per row or plane of samples.
    pub vertices: usize,
}

/// Row offsets for `n` rows of `len(r)` entries each: `[0, len(0), len(0) + len(1), ..]`, `n + 1`
/// values. Parallel in blocks (each block's sum, a scan of the sums, each block's own scan), so
/// that a million rows do not wait on one core; `len` is called twice per row.
pub fn row_offsets(n: usize, len: impl Fn(usize) -> usize + Sync) -> Vec<usize> {
    use crate::engine::memory;
    use rayon::prelude::*;
    const BLOCK: usize = 1 << 15;
    let block_sums: Vec<usize> = (0..n.div_ceil(BLOCK))
        .into_par_iter()
        .map(|b| (b * BLOCK..((b + 1) * BLOCK).min(n)).map(&len).sum())
        .collect();
    let block_bases = block_sums.iter().scan(0, |base, &sum| {
        let start = *base;
        *base += sum;
        Some(start)
    });
    // Unfilled, not zeroed (glibc would clear reused heap memory with a serial `memset`):
    // offsets[0] and each block's offsets are written below.
    let mut offsets = memory::unfilled::<usize>(n + 1);
    offsets[0].write(0);
    let block_bases: Vec<usize> = block_bases.collect();
    assert_eq!(block_bases.len(), n.div_ceil(BLOCK), "a base per block");
    offsets[1..]
        .par_chunks_mut(BLOCK)
        .zip(block_bases)
        .enumerate()
        .for_each(|(b, (out, mut at))| {
            memory::populate_for_write(out);
            for (k, o) in out.iter_mut().enumerate() {
                at += len(b * BLOCK + k);
                o.write(at);
            }
        });
    // SAFETY: offsets[0] and every block (one per base, asserted; the blocks cover
    // offsets[1..]) were written.
    unsafe { memory::assume_filled(offsets) }
}

/// Splits `data`, laid out as consecutive rows with `offsets[r]..offsets[r + 1]` the range of row
/// `r`, into mutable pieces of `rows_per_piece` rows: `(first_row, piece)` pairs.
pub fn split_rows_mut<'a, T>(
    mut data: &'a mut [T],
    offsets: &[usize],
    rows_per_piece: usize,
) -> Vec<(usize, &'a mut [T])> {
    let rows = offsets.len() - 1;
    let mut pieces = Vec::with_capacity(rows.div_ceil(rows_per_piece));
    let mut row = 0;
    while row < rows {
        let end = (row + rows_per_piece).min(rows);
        let (piece, rest) = data.split_at_mut(offsets[end] - offsets[row]);
        pieces.push((row, piece));
        data = rest;
        row = end;
    }
    pieces
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_offsets_are_the_running_sums() {
        for n in [
            0,
            1,
            5,
            (1 << 15) - 1,
            1 << 15,
            (1 << 15) + 1,
            3 * (1 << 15) + 17,
        ] {
            let len = |r: usize| (r * 7 + 3) % 11;
            let mut expected = vec![0];
            for r in 0..n {
                expected.push(expected[r] + len(r));
            }
            assert_eq!(row_offsets(n, len), expected, "n = {n}");
        }
    }

    #[test]
    fn split_rows_covers_everything_once() {
        let offsets = [0, 2, 2, 5, 6, 9];
        let mut data: Vec<usize> = (0..9).collect();
        let pieces = split_rows_mut(&mut data, &offsets, 2);
        let firsts: Vec<usize> = pieces.iter().map(|(r, _)| *r).collect();
        assert_eq!(firsts, [0, 2, 4]);
        let lens: Vec<usize> = pieces.iter().map(|(_, p)| p.len()).collect();
        assert_eq!(lens, [2, 4, 3]);
    }
}

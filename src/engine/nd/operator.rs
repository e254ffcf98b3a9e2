//! The sparse stiffness `L` and lumped mass `M` of a complex, in the repository's convention
//! (positive semi-definite: `L_ij = -w_ij`, `L_ii = sum_j w_ij`), optionally with a per-cell
//! conductance `g_c >= 0` multiplying each cell's stiffness (the anisotropic flow).
//!
//! Rows are assembled per vertex in parallel, each vertex visiting its cells in cell order and
//! taking the cells' canonical terms ([`super::cell`]): entry `(i, j)` and `(j, i)` receive the
//! same additions in the same order, so `L = L^T` bit for bit. That computes every cell's terms
//! once per vertex (four times per tetrahedron); where the connectivity gives the cells in
//! layers ([`CellLayers`]: grids), the assembly goes cell by cell instead, computing each
//! cell's terms once and adding them to its vertices' rows, the layers of one parity in
//! parallel (they share no vertex), then the others. There too both entries of an edge receive
//! the same additions in the same order (same cells, same sequence), so `L = L^T` bit for bit.
//! Every cell is a sum of PSD element matrices scaled by `g_c >= 0`, so `L` stays PSD whatever
//! the weights (a per-edge weighting would not: cotangent weights can be negative).

use rayon::prelude::*;

use crate::engine::operators::laplacian::{CsrMatrix, vertex_pattern};
use crate::engine::operators::ring::RingParams;
use crate::engine::parallel::{VERTEX_CHUNK, split_rows_mut};

use super::cell::Simplicial;
use super::complex::Complex;
use super::topology::{CellLayers, VertexAdjacency};

/// The pattern of `L` for `topology`: row `i` holds `i` and its neighbours, sorted. Depends on
/// the cells only, so a flow reuses it (and a symbolic factorisation) across steps.
pub fn stiffness_pattern(topology: &impl VertexAdjacency) -> CsrMatrix {
    vertex_pattern(topology.vertex_count(), |i| topology.neighbors(i))
}

/// Fills `matrix` (with [`stiffness_pattern`]'s pattern) with `L` and `masses` with the
/// diagonal of `M` (the cells' corner shares summed per vertex). With `conductance`, cell `c`'s
/// stiffness is multiplied by `conductance[c]` (the masses are not). Degenerate cells contribute
/// nothing.
pub fn fill_stiffness<const K: usize>(
    matrix: &mut CsrMatrix,
    masses: &mut [f64],
    complex: &Complex<K>,
    topology: &impl VertexAdjacency,
    params: &RingParams,
    conductance: Option<&[f64]>,
) where
    Complex<K>: Simplicial<K>,
{
    let n = topology.vertex_count();
    assert_eq!(masses.len(), n, "one mass per vertex");
    let CsrMatrix {
        row_offsets,
        columns,
        values,
    } = matrix;
    let (row_offsets, columns) = (&*row_offsets, &*columns);
    if let Some(layers) = topology.cell_layers() {
        let pattern = (row_offsets.as_slice(), columns.as_slice());
        return fill_by_layers(
            pattern,
            values,
            masses,
            complex,
            layers,
            params,
            conductance,
        );
    }
    let cells = complex.cells();
    split_rows_mut(values, row_offsets, VERTEX_CHUNK)
        .into_par_iter()
        .zip(masses.par_chunks_mut(VERTEX_CHUNK))
        .for_each(|((first, piece), mass_piece)| {
            let mut at = 0;
            for (local, i) in (first..(first + VERTEX_CHUNK).min(n)).enumerate() {
                let len = row_offsets[i + 1] - row_offsets[i];
                let row_cols = &columns[row_offsets[i]..row_offsets[i + 1]];
                let row = &mut piece[at..at + len];
                row.fill(0.0);
                let mut mass = 0.0;
                for &corner in topology.corners(i) {
                    let (cell, a) = (corner as usize / K, corner as usize % K);
                    let terms = complex.cell_terms(cell, params);
                    if terms.degenerate {
                        continue;
                    }
                    mass += terms.masses[a];
                    let g = conductance.map_or(1.0, |g| g[cell]);
                    for b in (0..K).filter(|&b| b != a) {
                        let slot = row_cols
                            .binary_search(&cells[cell][b])
                            .expect("neighbour in pattern");
                        row[slot] -= g * terms.weights[a][b];
                    }
                }
                set_diagonal(i, row_cols, row);
                mass_piece[local] = mass;
                at += len;
            }
        });
}

/// [`fill_stiffness`] cell by cell, for cells in `layers` (module docs): `pattern` is the
/// matrix's `(row_offsets, columns)`, `values` its values.
fn fill_by_layers<const K: usize>(
    (row_offsets, columns): (&[usize], &[u32]),
    values: &mut [f64],
    masses: &mut [f64],
    complex: &Complex<K>,
    layers: CellLayers,
    params: &RingParams,
    conductance: Option<&[f64]>,
) where
    Complex<K>: Simplicial<K>,
{
    let n = masses.len();
    let cells = complex.cells();
    let layer_count = cells.len().div_ceil(layers.cells.max(1));
    values.par_iter_mut().for_each(|v| *v = 0.0);
    masses.par_iter_mut().for_each(|m| *m = 0.0);
    for parity in 0..2 {
        // Layer s owns the rows of its two planes, [s P, (s + 2) P): disjoint for one parity.
        let mut pieces = Vec::new();
        let (mut rest_values, mut rest_masses, mut consumed) =
            (&mut values[..], &mut masses[..], 0);
        for s in (parity..layer_count).step_by(2) {
            let rows = (s * layers.vertices).min(n)..((s + 2) * layers.vertices).min(n);
            let skip = row_offsets[rows.start] - row_offsets[consumed];
            let take = row_offsets[rows.end] - row_offsets[rows.start];
            let (_, tail) = std::mem::take(&mut rest_values).split_at_mut(skip);
            let (piece, tail) = tail.split_at_mut(take);
            rest_values = tail;
            let (_, tail) = std::mem::take(&mut rest_masses).split_at_mut(rows.start - consumed);
            let (mass_piece, tail) = tail.split_at_mut(rows.len());
            rest_masses = tail;
            consumed = rows.end;
            pieces.push((s, rows, piece, mass_piece));
        }
        pieces
            .into_par_iter()
            .for_each(|(s, rows, piece, mass_piece)| {
                let base = row_offsets[rows.start];
                let layer = s * layers.cells..((s + 1) * layers.cells).min(cells.len());
                for cell in layer {
                    let terms = complex.cell_terms(cell, params);
                    if terms.degenerate {
                        continue;
                    }
                    let g = conductance.map_or(1.0, |g| g[cell]);
                    let vertices = &cells[cell];
                    for (a, &i) in vertices.iter().enumerate() {
                        let i = i as usize;
                        assert!(
                            rows.contains(&i),
                            "cell {cell} of layer {s} uses vertex {i}, outside its planes {rows:?}"
                        );
                        mass_piece[i - rows.start] += terms.masses[a];
                        let range = row_offsets[i]..row_offsets[i + 1];
                        let row_cols = &columns[range.clone()];
                        let row = &mut piece[range.start - base..range.end - base];
                        for (b, &j) in vertices.iter().enumerate() {
                            if b != a {
                                let slot =
                                    row_cols.binary_search(&j).expect("neighbour in pattern");
                                row[slot] -= g * terms.weights[a][b];
                            }
                        }
                    }
                }
            });
    }
    split_rows_mut(values, row_offsets, VERTEX_CHUNK)
        .into_par_iter()
        .for_each(|(first, piece)| {
            let mut at = 0;
            for i in first..(first + VERTEX_CHUNK).min(n) {
                let range = row_offsets[i]..row_offsets[i + 1];
                set_diagonal(i, &columns[range.clone()], &mut piece[at..at + range.len()]);
                at += range.len();
            }
        });
}

/// Sets row `i`'s diagonal (columns `row_cols`, values `row`) to minus the sum of the rest,
/// so that `L 1 = 0` row by row.
#[inline]
fn set_diagonal(i: usize, row_cols: &[u32], row: &mut [f64]) {
    let diagonal = row_cols
        .binary_search(&(i as u32))
        .expect("diagonal in pattern");
    row[diagonal] = 0.0;
    row[diagonal] = -row.iter().sum::<f64>();
}

/// `L` and the diagonal of `M` of `complex` (pattern, values, masses).
pub fn stiffness_and_masses<const K: usize>(
    complex: &Complex<K>,
    topology: &impl VertexAdjacency,
    params: &RingParams,
) -> (CsrMatrix, Vec<f64>)
where
    Complex<K>: Simplicial<K>,
{
    let mut matrix = stiffness_pattern(topology);
    let mut masses = vec![0.0; topology.vertex_count()];
    fill_stiffness(&mut matrix, &mut masses, complex, topology, params, None);
    (matrix, masses)
}

/// `out_i = sum_{j != i} A_ij (y_j - y_i)` for a field `y` of `width` columns stored in rows of
/// `stride` values from column `offset` of `field` (`out` is `#V x width`). For `A = L` (zero
/// row sums) this is `L y` in difference form: a constant field gives exactly 0, and the
/// diagonal of `A` is not read, so `A = M + dt L` gives `dt L y`.
pub fn off_diagonal_difference(
    matrix: &CsrMatrix,
    field: &[f64],
    stride: usize,
    offset: usize,
    width: usize,
    out: &mut [f64],
) {
    let n = matrix.dimension();
    assert_eq!(out.len(), n * width, "output shape");
    out.par_chunks_mut(VERTEX_CHUNK * width)
        .enumerate()
        .for_each(|(chunk, piece)| {
            for (local, acc) in piece.chunks_exact_mut(width).enumerate() {
                let i = chunk * VERTEX_CHUNK + local;
                acc.fill(0.0);
                let yi = &field[i * stride + offset..i * stride + offset + width];
                let (cols, vals) = matrix.row(i);
                for (&j, &a) in cols.iter().zip(vals) {
                    let j = j as usize;
                    if j == i {
                        continue;
                    }
                    let yj = &field[j * stride + offset..j * stride + offset + width];
                    for k in 0..width {
                        acc[k] += a * (yj[k] - yi[k]);
                    }
                }
            }
        });
}

/// Runs `body(v, row)` for every vertex in parallel chunks, `row` being vertex `v`'s zeroed
/// `width`-wide row of a `#V x width` output; returns each vertex's record and the rows.
/// Deterministic whatever the thread count (each chunk is written by one task).
pub(crate) fn per_vertex_rows<R: Send + Copy + Default>(
    vertex_count: usize,
    width: usize,
    body: impl Fn(usize, &mut [f64]) -> R + Sync,
) -> (Vec<R>, Vec<f64>) {
    let mut records = vec![R::default(); vertex_count];
    let mut rows = vec![0.0; vertex_count * width];
    records
        .par_chunks_mut(VERTEX_CHUNK)
        .zip(rows.par_chunks_mut(VERTEX_CHUNK * width))
        .enumerate()
        .for_each(|(chunk, (records, rows))| {
            for (local, record) in records.iter_mut().enumerate() {
                let v = chunk * VERTEX_CHUNK + local;
                *record = body(v, &mut rows[local * width..(local + 1) * width]);
            }
        });
    (records, rows)
}

/// `acc += w (x_i - x_j)`.
#[inline(always)]
pub(crate) fn add_weighted_difference(acc: &mut [f64], w: f64, xi: &[f64], xj: &[f64]) {
    for ((a, &p), &q) in acc.iter_mut().zip(xi).zip(xj) {
        *a += w * (p - q);
    }
}

/// Divides each `width`-wide row of `rows` by `measure[v]` where `defined(v)`, else sets it
/// to NaN; returns the rows' Euclidean norms (NaN where undefined).
pub(crate) fn divide_rows(
    rows: &mut [f64],
    width: usize,
    measure: impl Fn(usize) -> Option<f64> + Sync,
) -> Vec<f64> {
    rows.par_chunks_mut(width)
        .enumerate()
        .map(|(v, row)| match measure(v) {
            Some(m) => {
                let inverse = 1.0 / m;
                row.iter_mut().for_each(|x| *x *= inverse);
                row.iter().map(|x| x * x).sum::<f64>().sqrt()
            }
            None => {
                row.fill(f64::NAN);
                f64::NAN
            }
        })
        .collect()
}

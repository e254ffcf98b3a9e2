//! The cotangent stiffness matrix `L` and the lumped mass matrix `M = diag(A_i)`.
//!
//! Convention (positive semi-definite, as in ARCHITECTURE.md):
//! `L_ij = -w_ij` for neighbours, `L_ii = sum_j w_ij`, `w_ij = (cot a_ij + cot b_ij) / 2`,
//! so `x^T L x` is the Dirichlet energy, `L 1 = 0`, and the mean curvature normal of eq. (8) is
//! `K = M^-1 L x`. Libigl's `cotmatrix` is `-L`.
//!
//! The sparsity pattern depends on the topology only (row `i` holds `i` and its neighbours, in
//! ascending column order), so a flow can refill the values each step and reuse a symbolic
//! factorisation.

use std::mem::MaybeUninit;

use rayon::prelude::*;

use crate::engine::memory::{assume_filled, populate_for_write, unfilled};
use crate::engine::mesh::{SurfaceMesh, Topology};
use crate::engine::operators::face_terms::face_terms;
use crate::engine::operators::ring::{RingParams, RingScratch, ring_sums};
use crate::engine::parallel::{VERTEX_CHUNK, row_offsets, split_rows_mut};

/// A square sparse matrix in compressed sparse row form with sorted columns per row.
#[derive(Debug, Clone, PartialEq)]
pub struct CsrMatrix {
    /// `#V + 1` offsets into `columns` / `values`.
    pub row_offsets: Vec<usize>,
    pub columns: Vec<u32>,
    pub values: Vec<f64>,
}

impl CsrMatrix {
    pub fn dimension(&self) -> usize {
        self.row_offsets.len() - 1
    }

    /// `(columns, values)` of row `r`.
    pub fn row(&self, r: usize) -> (&[u32], &[f64]) {
        let range = self.row_offsets[r]..self.row_offsets[r + 1];
        (&self.columns[range.clone()], &self.values[range])
    }

    /// Entry `(r, c)`, 0 where not stored.
    pub fn get(&self, r: usize, c: usize) -> f64 {
        let (cols, vals) = self.row(r);
        cols.binary_search(&(c as u32)).map_or(0.0, |p| vals[p])
    }

    /// `y = A x` for a field of `N`-vectors, in parallel over rows.
    pub fn multiply<const N: usize>(&self, x: &[[f64; N]]) -> Vec<[f64; N]> {
        (0..self.dimension())
            .into_par_iter()
            .map(|r| {
                let (cols, vals) = self.row(r);
                let mut acc = [0.0; N];
                for (&c, &a) in cols.iter().zip(vals) {
                    for k in 0..N {
                        acc[k] += a * x[c as usize][k];
                    }
                }
                acc
            })
            .collect()
    }
}

/// The sparsity pattern of `L`: row `i` holds `i` and its neighbours, sorted. Values are zero.
pub fn laplacian_pattern(topology: &Topology) -> CsrMatrix {
    vertex_pattern(topology.vertex_count(), |i| topology.neighbors(i))
}

/// The pattern of an operator coupling each vertex to its neighbours: row `i` holds `i` and
/// `neighbors(i)` (sorted ascending, without `i`), in ascending column order. Values are zero.
/// Shared by triangle meshes and the complexes of [`crate::engine::nd`].
pub fn vertex_pattern<'a>(n: usize, neighbors: impl Fn(usize) -> &'a [u32] + Sync) -> CsrMatrix {
    let mut matrix = UnfilledCsr::new(n, |i| neighbors(i).len());
    let UnfilledCsr {
        row_offsets,
        columns,
        values,
    } = &mut matrix;
    split_rows_mut(columns, row_offsets, VERTEX_CHUNK)
        .into_par_iter()
        .zip(split_rows_mut(values, row_offsets, VERTEX_CHUNK))
        .for_each(|((first, columns), (_, values))| {
            populate_for_write(columns);
            populate_for_write(values);
            values.fill(MaybeUninit::new(0.0));
            let mut at = 0;
            for i in first..(first + VERTEX_CHUNK).min(n) {
                let ring = neighbors(i);
                let len = ring.len() + 1;
                write_pattern_row(i, ring, &mut columns[at..at + len]);
                at += len;
            }
            assert_eq!(at, columns.len(), "the rows cover the piece");
        });
    // SAFETY: each piece's values were filled and its rows' columns written (the rows cover
    // the piece, as asserted), and the pieces cover the matrix.
    unsafe { matrix.assume_filled() }
}

/// A CSR matrix with the row offsets of [`vertex_pattern`] (row `i` has `neighbor_count(i) + 1`
/// entries) whose columns and values are allocated but not yet written: the pass that computes
/// the rows writes each entry once ([`write_pattern_row`], or
/// [`write_laplacian_row_and_columns`] in the curvature pass), with no zero-filling first.
pub(crate) struct UnfilledCsr {
    pub row_offsets: Vec<usize>,
    pub columns: Vec<MaybeUninit<u32>>,
    pub values: Vec<MaybeUninit<f64>>,
}

impl UnfilledCsr {
    pub(crate) fn new(n: usize, neighbor_count: impl Fn(usize) -> usize + Sync) -> Self {
        let row_offsets = row_offsets(n, |i| neighbor_count(i) + 1);
        let entries = row_offsets[n];
        Self {
            row_offsets,
            columns: unfilled(entries),
            values: unfilled(entries),
        }
    }

    /// The matrix.
    ///
    /// # Safety
    /// Every column and value must have been written.
    pub(crate) unsafe fn assume_filled(self) -> CsrMatrix {
        // SAFETY: the caller promises both arrays are written.
        unsafe {
            CsrMatrix {
                row_offsets: self.row_offsets,
                columns: assume_filled(self.columns),
                values: assume_filled(self.values),
            }
        }
    }
}

/// Writes the columns of row `i` of [`vertex_pattern`] into `row`: `i` among its sorted
/// neighbours. Writes every entry of `row`, which must have `neighbors.len() + 1` of them.
#[inline]
pub(crate) fn write_pattern_row(i: usize, neighbors: &[u32], row: &mut [MaybeUninit<u32>]) {
    assert_eq!(
        row.len(),
        neighbors.len() + 1,
        "row {i}: one entry per neighbour and i"
    );
    let split = neighbors.partition_point(|&j| (j as usize) < i);
    for (k, &j) in neighbors.iter().enumerate() {
        row[k + (k >= split) as usize] = MaybeUninit::new(j);
    }
    row[split] = MaybeUninit::new(i as u32);
}

/// Writes row `i` of `L` into `row` (the pattern's columns: `i` and its sorted neighbours) from
/// the edge weights `w_ij = (cot a_ij + cot b_ij) / 2`, in `neighbors` order: `-w_ij` off the
/// diagonal and their sum on it, so `L 1 = 0` holds row by row.
#[inline]
pub(crate) fn write_laplacian_row(i: usize, neighbors: &[u32], weights: &[f64], row: &mut [f64]) {
    let split = neighbors.partition_point(|&j| (j as usize) < i);
    let mut diagonal = 0.0;
    for (k, &w) in weights.iter().enumerate() {
        diagonal += w;
        row[k + (k >= split) as usize] = -w;
    }
    row[split] = diagonal;
}

/// [`write_pattern_row`] and [`write_laplacian_row`] in one loop (the curvature pass writes
/// both): the columns into `columns`, the values into `values`. Writes every entry of both,
/// which must have `neighbors.len() + 1` entries, and panics unless `weights` holds one weight
/// per neighbour.
#[inline]
pub(crate) fn write_laplacian_row_and_columns(
    i: usize,
    neighbors: &[u32],
    weights: impl IntoIterator<Item = f64>,
    values: &mut [MaybeUninit<f64>],
    columns: &mut [MaybeUninit<u32>],
) {
    assert!(
        values.len() == neighbors.len() + 1 && columns.len() == values.len(),
        "row {i}: one entry per neighbour and i"
    );
    let split = neighbors.partition_point(|&j| (j as usize) < i);
    let mut diagonal = 0.0;
    let mut written = 0;
    for (k, (&j, w)) in neighbors.iter().zip(weights).enumerate() {
        let at = k + (k >= split) as usize;
        diagonal += w;
        values[at] = MaybeUninit::new(-w);
        columns[at] = MaybeUninit::new(j);
        written += 1;
    }
    assert_eq!(
        written,
        neighbors.len(),
        "row {i}: one weight per neighbour"
    );
    values[split] = MaybeUninit::new(diagonal);
    columns[split] = MaybeUninit::new(i as u32);
}

/// Fills `matrix` (with the pattern of [`laplacian_pattern`]) with the cotangent stiffness `L`
/// of the current positions. Degenerate faces contribute nothing.
pub fn fill_cotan_laplacian<const N: usize>(
    matrix: &mut CsrMatrix,
    mesh: &SurfaceMesh<N>,
    topology: &Topology,
    params: &RingParams,
) {
    fill_stiffness_and_mass(matrix, mesh, topology, params);
}

/// [`fill_cotan_laplacian`] and [`vertex_areas`] in one pass (what every step of a flow needs):
/// fills `matrix` and returns the areas.
pub fn fill_stiffness_and_mass<const N: usize>(
    matrix: &mut CsrMatrix,
    mesh: &SurfaceMesh<N>,
    topology: &Topology,
    params: &RingParams,
) -> Vec<f64> {
    let faces = face_terms(mesh, params.degenerate_tolerance);
    let mut areas = vec![0.0; topology.vertex_count()];
    let CsrMatrix {
        row_offsets,
        values,
        ..
    } = matrix;
    split_rows_mut(values, row_offsets, VERTEX_CHUNK)
        .into_par_iter()
        .zip(areas.par_chunks_mut(VERTEX_CHUNK))
        .for_each_init(RingScratch::default, |scratch, ((first, piece), areas)| {
            let mut at = 0;
            for (local, area) in areas.iter_mut().enumerate() {
                let i = first + local;
                let neighbors = topology.neighbors(i);
                // The weights are summed per corner, in face order: both vertices of an
                // edge add the same canonical cotangents in the same order, so L is
                // exactly symmetric.
                *area = ring_sums(i, mesh, topology, &faces, params, scratch, |_| {}).area;
                let len = neighbors.len() + 1;
                write_laplacian_row(i, neighbors, &scratch.weights, &mut piece[at..at + len]);
                at += len;
            }
        });
    areas
}

/// The cotangent stiffness matrix `L` of `mesh` (pattern and values).
pub fn cotan_laplacian<const N: usize>(
    mesh: &SurfaceMesh<N>,
    topology: &Topology,
    params: &RingParams,
) -> CsrMatrix {
    let mut matrix = laplacian_pattern(topology);
    fill_cotan_laplacian(&mut matrix, mesh, topology, params);
    matrix
}

/// The diagonal of the mass matrix `M`: each vertex's area of the requested kind.
pub fn vertex_areas<const N: usize>(
    mesh: &SurfaceMesh<N>,
    topology: &Topology,
    params: &RingParams,
) -> Vec<f64> {
    let faces = face_terms(mesh, params.degenerate_tolerance);
    (0..topology.vertex_count())
        .into_par_iter()
        .with_min_len(VERTEX_CHUNK)
        .map_init(RingScratch::default, |scratch, v| {
            ring_sums(v, mesh, topology, &faces, params, scratch, |_| {}).area
        })
        .collect()
}

//! Tests of the nD operators against the 3D path, independent finite-element formulas and
//! analytic facts (flat complexes, linear fields, isometric embeddings), of the grids, and of
//! the flows.

mod flows;
mod grids;
mod surfaces;
mod volumes;

use crate::engine::nd::*;
use crate::engine::operators::laplacian::CsrMatrix;
use crate::engine::operators::ring::RingParams;
use crate::engine::shapes::SplitMix64;

pub(super) fn limits() -> ComplexLimits {
    ComplexLimits::default()
}

/// `count` values drawn uniformly from `[-1, 1]` by `rng`.
pub(super) fn random_values(count: usize, rng: &mut SplitMix64) -> Vec<f64> {
    (0..count).map(|_| rng.symmetric(1.0)).collect()
}

/// An `n x k` matrix with orthonormal columns, from random vectors by Gram-Schmidt.
pub(super) fn orthonormal_frame(n: usize, k: usize, rng: &mut SplitMix64) -> Vec<Vec<f64>> {
    let mut columns: Vec<Vec<f64>> = Vec::new();
    while columns.len() < k {
        let mut v = random_values(n, rng);
        for _ in 0..2 {
            for q in &columns {
                let d: f64 = v.iter().zip(q).map(|(a, b)| a * b).sum();
                v.iter_mut().zip(q).for_each(|(a, b)| *a -= d * b);
            }
        }
        let norm = v.iter().map(|a| a * a).sum::<f64>().sqrt();
        if norm > 0.1 {
            columns.push(v.iter().map(|a| a / norm).collect());
        }
    }
    (0..n)
        .map(|r| columns.iter().map(|c| c[r]).collect())
        .collect()
}

/// `(L f)_i` for a scalar field `f` (one value per vertex).
pub(super) fn apply(l: &CsrMatrix, f: &[f64]) -> Vec<f64> {
    let rows: Vec<[f64; 1]> = f.iter().map(|&v| [v]).collect();
    l.multiply(&rows).iter().map(|r| r[0]).collect()
}

/// `(L f)_i` for a scalar field `f` on `complex`, with `L` assembled through `topology` with
/// the default ring parameters.
pub(super) fn default_laplacian_of<const K: usize>(
    complex: &Complex<K>,
    topology: &impl VertexAdjacency,
    f: &[f64],
) -> Vec<f64>
where
    Complex<K>: Simplicial<K>,
{
    let (l, _) = stiffness_and_masses(complex, topology, &RingParams::default());
    apply(&l, f)
}

/// A Kuhn grid of `size^3` points with interior points jittered by up to `jitter` spacings.
pub(super) fn tet_grid(size: usize, jitter: f64, seed: u64) -> (Vec<[f64; 3]>, Vec<[u32; 4]>) {
    let zeros = vec![0.0; size * size * size];
    let grid = VolumeComplex::volume(&zeros, [size; 3], 1, &GridParams::default()).unwrap();
    let mut rng = SplitMix64::new(seed);
    let points: Vec<[f64; 3]> = (0..grid.complex().vertex_count())
        .map(|v| {
            let p = grid.complex().point(v);
            let interior = p[..3].iter().all(|&c| c > 0.0 && c < (size - 1) as f64);
            let mut q = [p[0], p[1], p[2]];
            if interior {
                q.iter_mut().for_each(|c| *c += rng.symmetric(jitter));
            }
            q
        })
        .collect();
    (points, grid.complex().cells().to_vec())
}

pub(super) fn sub3(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(super) fn dot3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

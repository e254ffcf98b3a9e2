//! The conductance of the anisotropic flow: per cell, how much of its stiffness takes part in
//! the diffusion (section 6.3's idea of a weighted flow that keeps features, for fields).
//!
//! Each cell `c` gets an edge indicator `s_c >= 0` and a conductance `g_c = g(s_c / lambda)` in
//! `[0, 1]`: close to 1 in homogeneous, noisy regions (they diffuse as in the isotropic flow),
//! close to 0 on cells that straddle a discontinuity (no diffusion across it). Weighting cells
//! keeps `L` symmetric positive semi-definite (each cell's element matrix is PSD), so the
//! implicit step stays an SPD solve; and a vertex next to an edge still diffuses with its
//! neighbours on its own side, so noise is removed right up to the discontinuity.
//!
//! Indicators:
//! - [`EdgeIndicator::ValueGradient`] (for grids and any complex whose leading coordinates are a
//!   chart): the Frobenius norm of the Jacobian of the moving coordinates with respect to the
//!   fixed ones on the cell, `|J|_F`, `J = V P^-1` with `P` the cell's edge vectors in the fixed
//!   coordinates and `V` in the moving ones. On a grid: the value gradient in
//!   `beta * value` units per grid spacing.
//! - [`EdgeIndicator::MeanCurvature`] (any complex): the largest `|K_v| = |(L x)_v| / M_v`
//!   (moving coordinates) over the cell's vertices, the curvature cue of section 6.3.
//!
//! Threshold `lambda`: [`EdgeThreshold::Relative`]`(kappa)` sets `lambda = kappa * median(s_c)`
//! over the input's cells, the typical (mostly noise) indicator, so a client needs no knowledge
//! of the data's scale: "an edge is `kappa` times steeper than the median cell". It is computed
//! once from the input and kept for every step. [`EdgeThreshold::Absolute`] gives `lambda` in
//! the indicator's units.

// Coordinate loops index the corners of a cell side by side (`p[1][k] - p[0][k]`).
#![allow(clippy::needless_range_loop)]

use rayon::prelude::*;

use crate::engine::operators::laplacian::CsrMatrix;
use crate::engine::operators::ring::RingParams;

use super::cell::Simplicial;
use super::complex::Complex;
use super::operator::off_diagonal_difference;

/// Which per-cell quantity signals a discontinuity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EdgeIndicator {
    /// `ValueGradient` when the flow's fixed coordinates form a chart (as many as the manifold's
    /// dimension, as on grids), else `MeanCurvature`.
    #[default]
    Auto,
    /// `|J|_F` of the moving coordinates over the fixed ones (module docs).
    ValueGradient,
    /// The largest `|K|` over the cell's vertices (module docs).
    MeanCurvature,
}

/// How the threshold `lambda` is set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EdgeThreshold {
    /// `lambda = kappa * median(s_c)` over the input's cells (dimensionless `kappa > 0`).
    Relative(f64),
    /// `lambda` in the indicator's units (`>= 0`).
    Absolute(f64),
}

/// The conductance as a function of `t = s / lambda`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StoppingFunction {
    /// Perona and Malik's `1 / (1 + t^2)`: never exactly 0.
    PeronaMalik,
    /// Tukey's biweight `(1 - t^2)^2` for `t < 1`, else 0 (Black, Sapiro, Marimont and Heeger,
    /// "Robust anisotropic diffusion", 1998): cells beyond the threshold do not diffuse at all.
    #[default]
    Tukey,
}

/// Default `kappa` of [`EdgeThreshold::Relative`] (tuned on the denoising benchmark, README).
pub const DEFAULT_RELATIVE_THRESHOLD: f64 = 2.5;

/// Options of the anisotropic flow's conductance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeStopping {
    pub indicator: EdgeIndicator,
    pub threshold: EdgeThreshold,
    pub function: StoppingFunction,
}

impl Default for EdgeStopping {
    fn default() -> Self {
        Self {
            indicator: EdgeIndicator::Auto,
            threshold: EdgeThreshold::Relative(DEFAULT_RELATIVE_THRESHOLD),
            function: StoppingFunction::Tukey,
        }
    }
}

impl StoppingFunction {
    /// `g(s / lambda)`; with `lambda = 0` (a field whose median indicator is 0), 1 where
    /// `s = 0` and 0 elsewhere.
    #[inline]
    pub fn conductance(self, s: f64, lambda: f64) -> f64 {
        if !(lambda > 0.0) {
            return if s == 0.0 { 1.0 } else { 0.0 };
        }
        let t2 = (s / lambda) * (s / lambda);
        match self {
            Self::PeronaMalik => 1.0 / (1.0 + t2),
            Self::Tukey => {
                if t2 < 1.0 {
                    (1.0 - t2) * (1.0 - t2)
                } else {
                    0.0
                }
            }
        }
    }
}

/// The resolved indicator: `ValueGradient` needs a chart.
pub(crate) fn resolve(
    indicator: EdgeIndicator,
    fixed: usize,
    manifold_dimension: usize,
) -> EdgeIndicator {
    match indicator {
        EdgeIndicator::Auto if fixed == manifold_dimension => EdgeIndicator::ValueGradient,
        EdgeIndicator::Auto => EdgeIndicator::MeanCurvature,
        other => other,
    }
}

/// Per-cell indicators `s_c` of `complex` whose first `fixed` coordinates are held.
/// `ValueGradient` needs `fixed == K - 1`; a cell whose chart is singular gets `+inf` (it does
/// not diffuse). `MeanCurvature` needs the unweighted stiffness `stiffness` and `masses` of the
/// current coordinates.
pub(crate) fn cell_indicators<const K: usize>(
    complex: &Complex<K>,
    indicator: EdgeIndicator,
    fixed: usize,
    stiffness: &CsrMatrix,
    masses: &[f64],
    out: &mut [f64],
) where
    Complex<K>: Simplicial<K>,
{
    let n = complex.dimension();
    let m = n - fixed;
    match indicator {
        EdgeIndicator::ValueGradient | EdgeIndicator::Auto => {
            out.par_iter_mut().enumerate().for_each(|(c, s)| {
                *s = chart_gradient_norm(&complex.cell_points(c), fixed);
            });
        }
        EdgeIndicator::MeanCurvature => {
            let mut lx = vec![0.0; complex.vertex_count() * m];
            off_diagonal_difference(stiffness, complex.coordinates(), n, fixed, m, &mut lx);
            let norms: Vec<f64> = lx
                .par_chunks(m)
                .zip(masses)
                .map(|(row, &mass)| {
                    if mass > 0.0 {
                        row.iter().map(|x| x * x).sum::<f64>().sqrt() / mass
                    } else {
                        0.0
                    }
                })
                .collect();
            let cells = complex.cells();
            out.par_iter_mut().zip(cells).for_each(|(s, cell)| {
                *s = cell.iter().map(|&v| norms[v as usize]).fold(0.0, f64::max);
            });
        }
    }
}

/// `|J|_F` for a cell with `points.len() - 1 == d == fixed` chart coordinates (d = 2 or 3).
fn chart_gradient_norm(points: &[&[f64]], d: usize) -> f64 {
    let n = points[0].len();
    // P[r][c] = (p_{c+1} - p_0)[r] for the chart rows r < d.
    let mut p = [[0.0; 3]; 3];
    for (c, q) in points[1..].iter().enumerate() {
        for r in 0..d {
            p[r][c] = q[r] - points[0][r];
        }
    }
    let Some(inverse) = invert(&p, d) else {
        return f64::INFINITY;
    };
    let mut sum = 0.0;
    for r in d..n {
        // Row r of V times P^-1.
        for c in 0..d {
            let mut j = 0.0;
            for (k, q) in points[1..].iter().enumerate() {
                j += (q[r] - points[0][r]) * inverse[k][c];
            }
            sum += j * j;
        }
    }
    sum.sqrt()
}

/// The inverse of the leading `d x d` block (d = 2 or 3) by cofactors; `None` when singular
/// relative to the block's scale.
fn invert(p: &[[f64; 3]; 3], d: usize) -> Option<[[f64; 3]; 3]> {
    let scale = p.iter().flatten().fold(0.0f64, |a, &v| a.max(v.abs()));
    let mut inv = [[0.0; 3]; 3];
    if d == 2 {
        let det = p[0][0] * p[1][1] - p[0][1] * p[1][0];
        if !(det.abs() > 1e-12 * scale * scale) {
            return None;
        }
        inv[0][0] = p[1][1] / det;
        inv[0][1] = -p[0][1] / det;
        inv[1][0] = -p[1][0] / det;
        inv[1][1] = p[0][0] / det;
        return Some(inv);
    }
    let cof = |r: usize, c: usize| {
        let (r1, r2) = ((r + 1) % 3, (r + 2) % 3);
        let (c1, c2) = ((c + 1) % 3, (c + 2) % 3);
        p[r1][c1] * p[r2][c2] - p[r1][c2] * p[r2][c1]
    };
    let det = p[0][0] * cof(0, 0) + p[0][1] * cof(0, 1) + p[0][2] * cof(0, 2);
    if !(det.abs() > 1e-12 * scale * scale * scale) {
        return None;
    }
    for r in 0..3 {
        for c in 0..3 {
            inv[c][r] = cof(r, c) / det;
        }
    }
    Some(inv)
}

/// `lambda` from the threshold and the input's indicators (finite, non-degenerate cells).
pub(crate) fn threshold<const K: usize>(
    threshold: EdgeThreshold,
    indicators: &[f64],
    complex: &Complex<K>,
    params: &RingParams,
) -> f64
where
    Complex<K>: Simplicial<K>,
{
    match threshold {
        EdgeThreshold::Absolute(lambda) => lambda,
        EdgeThreshold::Relative(kappa) => {
            let mut values: Vec<f64> = indicators
                .par_iter()
                .enumerate()
                .filter(|&(c, s)| s.is_finite() && !complex.cell_terms(c, params).degenerate)
                .map(|(_, &s)| s)
                .collect();
            if values.is_empty() {
                return 0.0;
            }
            let middle = values.len() / 2;
            let (_, median, _) = values.select_nth_unstable_by(middle, f64::total_cmp);
            kappa * *median
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chart_gradient_of_linear_fields() {
        // f = 2x - 3y + 1 and g = 0.5y on a triangle: |J|_F = sqrt(4 + 9 + 0.25).
        let f = |x: f64, y: f64| [x, y, 2.0 * x - 3.0 * y + 1.0, 0.5 * y];
        let p = [f(0.1, 0.2), f(1.3, 0.1), f(0.4, 0.9)];
        let s = chart_gradient_norm(&[&p[0], &p[1], &p[2]], 2);
        assert!((s - 13.25f64.sqrt()).abs() < 1e-12);
        // In 3D: f = x + 2y + 2z, |grad| = 3.
        let g = |x: f64, y: f64, z: f64| [x, y, z, x + 2.0 * y + 2.0 * z];
        let q = [
            g(0.0, 0.0, 0.0),
            g(1.0, 0.2, 0.0),
            g(0.1, 1.0, 0.3),
            g(0.2, 0.1, 0.9),
        ];
        let s = chart_gradient_norm(&[&q[0], &q[1], &q[2], &q[3]], 3);
        assert!((s - 3.0).abs() < 1e-12);
        let flat = [[0.0, 0.0, 1.0], [1.0, 0.0, 2.0], [2.0, 0.0, 0.0]];
        assert_eq!(
            chart_gradient_norm(&[&flat[0], &flat[1], &flat[2]], 2),
            f64::INFINITY
        );
    }

    #[test]
    fn stopping_functions() {
        for f in [StoppingFunction::PeronaMalik, StoppingFunction::Tukey] {
            assert_eq!(f.conductance(0.0, 1.0), 1.0);
            assert!(f.conductance(0.5, 1.0) < 1.0 && f.conductance(0.5, 1.0) > 0.0);
            assert_eq!(f.conductance(0.0, 0.0), 1.0);
            assert_eq!(f.conductance(1e-3, 0.0), 0.0);
        }
        assert_eq!(StoppingFunction::Tukey.conductance(2.0, 1.0), 0.0);
        assert!((StoppingFunction::PeronaMalik.conductance(1.0, 1.0) - 0.5).abs() < 1e-15);
    }
}

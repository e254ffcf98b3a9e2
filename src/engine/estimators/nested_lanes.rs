//! The nested jets through the vertex ([`super::jet::nested_fitted_normals`], `icc`'s normals)
//! of four vertices at once, one vertex per lane: the power sums of their normal equations,
//! the root-free Cholesky factorisation `L P L^T` of the equilibrated equations, the F-test
//! between degree 3 and degree 4 and the back substitution, each lane doing exactly the
//! scalar path's operations in its order ([`super::jet`]'s `normal_equations` and
//! [`super::dense::NormalEquations::solve_nested`]), so each lane gives the scalar bits. The
//! lanes are [`Lanes`] (four `f64`, no fused multiply-add), compiled a second time for AVX2 and
//! chosen at run time ([`crate::engine::simd`]), as the paper pass's lane kernel: one vertex's
//! 14 x 14 factorisation is a chain of dependent scalar operations, four vertices' are the
//! same chain four wide.
//!
//! Only the common case runs here: more than 14 points besides the vertex, no negligible
//! column, every pivot above [`MIN_NORMAL_PIVOT`] and a finite solution. A lane outside it
//! gives `None`, and the caller runs the scalar path for that vertex, which decides what
//! happens there (degree 3 alone, QR, no normal).

use crate::engine::estimators::dense::MIN_NORMAL_PIVOT;
use crate::engine::estimators::jet::{
    F_QUANTILE_99, GRAM_POWER_SUM, NESTED_FULL, NESTED_LEADING, with_power_sum_exponents,
};
use crate::engine::operators::curvature::lane_math::{LANES, Lanes};
use crate::engine::simd::avx2_or_portable;

/// The unknowns of the full (degree 4) and leading (degree 3) models.
const N: usize = NESTED_FULL;
const L: usize = NESTED_LEADING;
/// The power sums of degree 4's Gram matrix without the constant monomial: `x^a y^b` with
/// `2 <= a + b <= 8`, at their indices in degree order (`3..45`; see `jet::EXPONENTS`).
const SUMS: usize = 45;

/// The chosen model's coefficients of each lane's jet through the vertex (degree order from
/// `x`, zero beyond the model's columns), from `local[i]`, the scaled local coordinates of
/// lane `i`'s neighbourhood (the vertex's own, zero, first, as `jet::local_frame` leaves them;
/// more than [`NESTED_FULL`] points besides it): the scalar path's `in_degree_order` input, bit
/// for bit. `None` for a lane outside the common case (module docs), or with fewer points (an
/// unused lane: empty).
pub(super) fn nested_coefficients(local: [&[[f64; 3]]; LANES]) -> [Option<[f64; N]>; LANES] {
    avx2_or_portable!(
        nested_coefficients_avx2,
        nested_coefficients_portable(local)
    )
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn nested_coefficients_avx2(local: [&[[f64; 3]]; LANES]) -> [Option<[f64; N]>; LANES] {
    nested_coefficients_portable(local)
}

#[inline(always)]
fn nested_coefficients_portable(local: [&[[f64; 3]]; LANES]) -> [Option<[f64; N]>; LANES] {
    let (power_sums, rhs, zz) = power_sums(local);
    // Points besides the vertex.
    let points = local.map(|l| l.len().saturating_sub(1));
    // The Gram matrix's lower triangle from the power sums (the scalar path's table).
    let mut gram = [[Lanes::ZERO; N]; N];
    for (r, row) in gram.iter_mut().enumerate() {
        for (c, entry) in row.iter_mut().enumerate().take(r + 1) {
            *entry = power_sums[GRAM_POWER_SUM[r + 1][c + 1]];
        }
    }
    let mut usable: [bool; LANES] = std::array::from_fn(|i| points[i] > NESTED_FULL);
    // `NormalEquations::negligible_column`, lane by lane.
    for (i, ok) in usable.iter_mut().enumerate() {
        let largest = (0..N).map(|k| gram[k][k].0[i]).fold(0.0, f64::max);
        *ok &= (0..N).all(|k| gram[k][k].0[i] > 1e-18 * largest);
    }
    // `solve_nested`'s equilibration: every diagonal positive and finite in the common case.
    let mut scale = [Lanes::ZERO; N];
    for k in 0..N {
        let d = gram[k][k];
        for (i, ok) in usable.iter_mut().enumerate() {
            *ok &= d.0[i] > 0.0 && d.0[i].is_finite();
        }
        scale[k] = Lanes::splat(1.0) / d.sqrt();
    }
    // The factorisation, column by column as `factor_column` computes it.
    let mut factor = [[Lanes::ZERO; N]; N];
    let (mut pivots, mut inverse_pivot, mut z) =
        ([Lanes::ZERO; N], [Lanes::ZERO; N], [Lanes::ZERO; N]);
    for j in 0..N {
        let mut row_times_pivot = [Lanes::ZERO; N];
        let mut pivot = gram[j][j] * scale[j] * scale[j];
        for k in 0..j {
            row_times_pivot[k] = factor[j][k] * pivots[k];
            pivot = pivot - factor[j][k] * row_times_pivot[k];
        }
        for (i, ok) in usable.iter_mut().enumerate() {
            *ok &= pivot.0[i] >= MIN_NORMAL_PIVOT;
        }
        let inverse = Lanes::splat(1.0) / pivot;
        pivots[j] = pivot;
        inverse_pivot[j] = inverse;
        for i in j + 1..N {
            let mut x = gram[i][j] * scale[i] * scale[j];
            for k in 0..j {
                x = x - factor[i][k] * row_times_pivot[k];
            }
            factor[i][j] = x * inverse;
        }
        let mut acc = rhs[j] * scale[j];
        for k in 0..j {
            acc = acc - factor[j][k] * z[k];
        }
        z[j] = acc;
    }
    let full = back_substitution::<N>(&factor, &z, &inverse_pivot, &scale);
    let leading = back_substitution::<L>(&factor, &z, &inverse_pivot, &scale);
    std::array::from_fn(|i| {
        if !usable[i] {
            return None;
        }
        // The F-test of `nested_normal`, with `solve_nested`'s explained sums of squares.
        let explained = |range: std::ops::Range<usize>| -> f64 {
            range
                .map(|k| z[k].0[i] * z[k].0[i] * inverse_pivot[k].0[i])
                .sum()
        };
        let (extra, reduced) = (explained(L..N), explained(0..L));
        let points = points[i];
        let threshold = F_QUANTILE_99[(points - NESTED_FULL).min(64) - 1];
        let rss_full = (zz.0[i] - (reduced + extra)).max(0.0);
        let use_full =
            extra * (points - NESTED_FULL) as f64 > threshold * (N - L) as f64 * rss_full;
        let x: [f64; N] = if use_full {
            std::array::from_fn(|k| full[k].0[i])
        } else {
            std::array::from_fn(|k| if k < L { leading[k].0[i] } else { 0.0 })
        };
        x.iter().all(|v| v.is_finite()).then_some(x)
    })
}

/// For each `m = a b` of the list: `$sums[m] += $x[a] * $y[b]` where `m >= 3` and
/// `$rhs[m - 1] += $x[a] * $y[b] * $z` where `m <= 14`, the tests on the constant `m` folding
/// away.
macro_rules! lane_power_sums {
    ($sums:ident, $rhs:ident, $x:ident, $y:ident, $z:ident: $($m:literal = $a:literal $b:literal),* $(,)?) => {
        $(
            if $m >= 3 {
                $sums[$m] = $sums[$m] + $x[$a] * $y[$b];
            }
            if (1..=N).contains(&$m) {
                let r = ($m as usize).saturating_sub(1);
                $rhs[r] = $rhs[r] + $x[$a] * $y[$b] * $z;
            }
        )*
    };
}

/// The power sums `sum x^a y^b` (`2 <= a + b <= 8`, degree order), the right side
/// `sum z x^a y^b` (`1 <= a + b <= 4`) and `sum z^2` of each lane's points, in the points'
/// order (`jet::normal_equations` with the constant left out); a lane with fewer points adds
/// zeros, which change no sum.
#[inline(always)]
fn power_sums(local: [&[[f64; 3]]; LANES]) -> ([Lanes; SUMS], [Lanes; N], Lanes) {
    let mut sums = [Lanes::ZERO; SUMS];
    let mut rhs = [Lanes::ZERO; N];
    let mut zz = Lanes::ZERO;
    let count = local.iter().map(|l| l.len()).max().unwrap_or(0);
    for p in 0..count {
        let coordinate = |k: usize| Lanes::from_fn(|i| local[i].get(p).map_or(0.0, |q| q[k]));
        let (x, y, z) = (coordinate(0), coordinate(1), coordinate(2));
        let x_powers: [Lanes; 9] = std::array::from_fn(|k| x.map(|c| c.powi(k as i32)));
        let y_powers: [Lanes; 9] = std::array::from_fn(|k| y.map(|c| c.powi(k as i32)));
        // `m = a b`: sums[m] += x^a y^b for m >= 3, rhs[m - 1] += x^a y^b z for 1 <= m <= 14,
        // written out so that every index is a constant (as the scalar path's).
        with_power_sum_exponents!(lane_power_sums!(sums, rhs, x_powers, y_powers, z));
        zz = zz + z * z;
    }
    (sums, rhs, zz)
}

/// `L^T x = P^-1 z` over the first `S` columns, each sum from the far end, then `x` times the
/// equilibration (`solve_nested`'s); zero beyond `S`.
#[inline(always)]
fn back_substitution<const S: usize>(
    factor: &[[Lanes; N]; N],
    z: &[Lanes; N],
    inverse_pivot: &[Lanes; N],
    scale: &[Lanes; N],
) -> [Lanes; N] {
    let mut x = [Lanes::ZERO; N];
    for i in (0..S).rev() {
        let mut acc = z[i] * inverse_pivot[i];
        for k in (i + 1..S).rev() {
            acc = acc - factor[k][i] * x[k];
        }
        x[i] = acc;
    }
    for k in 0..S {
        x[k] = x[k] * scale[k];
    }
    x
}

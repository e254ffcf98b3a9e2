//! Jets of four vertices at once, one vertex per lane: the power sums of their normal
//! equations, the root-free Cholesky factorisation `L P L^T` of the equilibrated equations and
//! the back substitution, each lane doing exactly the scalar path's operations in its order
//! ([`super::jet`]'s `normal_equations` and [`super::dense::NormalEquations::solve_nested`]),
//! so each lane gives the scalar bits. Two fits run here:
//!
//! - [`jet_coefficients_degree_2`]: the degree-2 jet with its constant term (`jet`'s default
//!   fit and `rusinkiewicz`'s one-ring normals; [`super::dense::NormalEquations::solve`]);
//! - [`nested_coefficients`]: the nested jets through the vertex (`icc`'s normals), degree 4
//!   or 3 as the F-test of [`super::jet`]'s `nested_normal` chooses.
//!
//! The lanes are [`Lanes`] (four `f64`, no fused multiply-add), compiled a second time for AVX2
//! and chosen at run time ([`crate::engine::simd`]), as the paper pass's lane kernel: one
//! vertex's factorisation is a chain of dependent scalar operations, four vertices' are the
//! same chain four wide.
//!
//! Only the common case runs here: enough points, no negligible column, every pivot above
//! [`MIN_NORMAL_PIVOT`] and a finite solution. A lane outside it gives `None`, and the caller
//! runs the scalar path for that vertex, which decides what happens there (another model, QR,
//! one more ring, no estimate).

use crate::engine::estimators::dense::MIN_NORMAL_PIVOT;
use crate::engine::estimators::jet::{
    F_QUANTILE_99, GRAM_POWER_SUM, NESTED_FULL, NESTED_LEADING, with_power_sum_exponents,
};
use crate::engine::operators::curvature::lane_math::{LANES, Lanes};
use crate::engine::simd::avx2_or_portable;

/// The power sums of the largest Gram matrix (degree 4): `x^a y^b` with `a + b <= 8`, in
/// degree order (see `jet::EXPONENTS`).
const SUMS: usize = 45;

/// The coefficients of each lane's degree-2 jet `1, x, y, x^2, xy, y^2` (degree order) fitted
/// to `local[i]`, the scaled local coordinates of lane `i`'s neighbourhood (as
/// `jet::local_frame` leaves them; at least 6 points): the scalar path's `solve_jet` by the
/// normal equations, bit for bit. `None` for a lane outside the common case (module docs), or
/// with fewer points (an unused lane: empty).
pub(super) fn jet_coefficients_degree_2(local: [&[[f64; 3]]; LANES]) -> [Option<[f64; 6]>; LANES] {
    avx2_or_portable!(degree_2_avx2, degree_2_portable(local))
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn degree_2_avx2(local: [&[[f64; 3]]; LANES]) -> [Option<[f64; 6]>; LANES] {
    degree_2_portable(local)
}

#[inline(always)]
fn degree_2_portable(local: [&[[f64; 3]]; LANES]) -> [Option<[f64; 6]>; LANES] {
    const N: usize = 6;
    let (power_sums, rhs, _) = power_sums::<N, 2, 0>(local);
    let usable = local.map(|l| l.len() >= N);
    let factored = Factored::<N>::new(&gram::<N, 0>(&power_sums), &rhs, usable);
    let x = factored.back_substitution::<N>();
    std::array::from_fn(|i| {
        let x: [f64; N] = std::array::from_fn(|k| x[k].0[i]);
        (factored.usable[i] && x.iter().all(|v| v.is_finite())).then_some(x)
    })
}

/// The chosen model's coefficients of each lane's jet through the vertex (degree order from
/// `x`, zero beyond the model's columns), from `local[i]`, the scaled local coordinates of
/// lane `i`'s neighbourhood (the vertex's own, zero, first, as `jet::local_frame` leaves them;
/// more than [`NESTED_FULL`] points besides it): the scalar path's `in_degree_order` input, bit
/// for bit. `None` for a lane outside the common case (module docs), or with fewer points (an
/// unused lane: empty).
pub(super) fn nested_coefficients(
    local: [&[[f64; 3]]; LANES],
) -> [Option<[f64; NESTED_FULL]>; LANES] {
    avx2_or_portable!(
        nested_coefficients_avx2,
        nested_coefficients_portable(local)
    )
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn nested_coefficients_avx2(local: [&[[f64; 3]]; LANES]) -> [Option<[f64; NESTED_FULL]>; LANES] {
    nested_coefficients_portable(local)
}

#[inline(always)]
fn nested_coefficients_portable(
    local: [&[[f64; 3]]; LANES],
) -> [Option<[f64; NESTED_FULL]>; LANES] {
    const N: usize = NESTED_FULL;
    const L: usize = NESTED_LEADING;
    let (power_sums, rhs, zz) = power_sums::<N, 4, 1>(local);
    // Points besides the vertex.
    let points = local.map(|l| l.len().saturating_sub(1));
    let usable = points.map(|p| p > NESTED_FULL);
    let factored = Factored::<N>::new(&gram::<N, 1>(&power_sums), &rhs, usable);
    let full = factored.back_substitution::<N>();
    let leading = factored.back_substitution::<L>();
    let Factored {
        z, inverse_pivot, ..
    } = &factored;
    std::array::from_fn(|i| {
        if !factored.usable[i] {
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

/// The lower triangle of the Gram matrix of the `N` monomials from the `C`-th, from the power
/// sums (the scalar path's table).
#[inline(always)]
fn gram<const N: usize, const C: usize>(power_sums: &[Lanes; SUMS]) -> [[Lanes; N]; N] {
    let mut gram = [[Lanes::ZERO; N]; N];
    for (r, row) in gram.iter_mut().enumerate() {
        for (c, entry) in row.iter_mut().enumerate().take(r + 1) {
            *entry = power_sums[GRAM_POWER_SUM[r + C][c + C]];
        }
    }
    gram
}

/// The factorisation `D G D = L P L^T` of each lane's equilibrated equations
/// (`NormalEquations::solve_nested`'s), with the forward substitution `L z = D b`.
struct Factored<const N: usize> {
    /// `L` below its unit diagonal.
    factor: [[Lanes; N]; N],
    z: [Lanes; N],
    inverse_pivot: [Lanes; N],
    /// The equilibration `D`: one over each column's norm.
    scale: [Lanes; N],
    /// The lanes in the common case: given usable, with no negligible column, every diagonal
    /// positive and finite, every pivot at least [`MIN_NORMAL_PIVOT`].
    usable: [bool; LANES],
}

impl<const N: usize> Factored<N> {
    #[inline(always)]
    fn new(gram: &[[Lanes; N]; N], rhs: &[Lanes; N], mut usable: [bool; LANES]) -> Self {
        // `NormalEquations::negligible_column`, lane by lane.
        for (i, ok) in usable.iter_mut().enumerate() {
            let largest = (0..N).map(|k| gram[k][k].0[i]).fold(0.0, f64::max);
            *ok &= (0..N).all(|k| gram[k][k].0[i] > 1e-18 * largest);
        }
        // The equilibration: every diagonal positive and finite in the common case.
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
        Self {
            factor,
            z,
            inverse_pivot,
            scale,
            usable,
        }
    }

    /// `L^T x = P^-1 z` over the first `S` columns, each sum from the far end, then `x` times
    /// the equilibration (`solve_nested`'s); zero beyond `S`.
    #[inline(always)]
    fn back_substitution<const S: usize>(&self) -> [Lanes; N] {
        let mut x = [Lanes::ZERO; N];
        for i in (0..S).rev() {
            let mut acc = self.z[i] * self.inverse_pivot[i];
            for k in (i + 1..S).rev() {
                acc = acc - self.factor[k][i] * x[k];
            }
            x[i] = acc;
        }
        for (value, &scale) in x.iter_mut().zip(&self.scale).take(S) {
            *value = *value * scale;
        }
        x
    }
}

/// Points per block of [`power_sums`]'s lane layout: 1 KiB on the stack, zeroed for each
/// block (a block of 32 took more instructions to zero than the sums it fed).
const BLOCK: usize = 8;

/// `x^0` (given: `zeroth`) to `x^8` in each lane, by the products LLVM expands a constant
/// `powi` into, repeated squaring (`x^3 = x x^2`, `x^4 = x^2 x^2`, `x^5 = x x^4`,
/// `x^6 = x^2 x^4`, `x^7 = x^3 x^4`, `x^8 = x^4 x^4`): the scalar path's `powi` bits, four
/// lanes to an instruction, where `powi` lane by lane is scalar. The tests that hold the
/// lanes to the scalar path fail where a product differs (`x^4 = x^3 x` does).
#[inline(always)]
fn powers(x: Lanes, zeroth: Lanes) -> [Lanes; 9] {
    let x2 = x * x;
    let (x3, x4) = (x * x2, x2 * x2);
    [zeroth, x, x2, x3, x4, x * x4, x2 * x4, x3 * x4, x4 * x4]
}

/// For each `m = a b` of the list: `$sums[m] += $x[a] * $y[b]` where `$first <= m < $count` and
/// `$rhs[m - $c] += $x[a] * $y[b] * $z` where `$c <= m < $c + $n` (the scalar path's
/// `accumulate_power_sums` and `accumulate_rhs`), the tests on the constant `m` folding away.
macro_rules! lane_power_sums {
    ($sums:ident, $first:expr, $count:expr, $rhs:ident, $c:expr, $n:expr, $x:ident, $y:ident, $z:ident: $($m:literal = $a:literal $b:literal),* $(,)?) => {
        $(
            if $first <= $m && $m < $count {
                $sums[$m] = $sums[$m] + $x[$a] * $y[$b];
            }
            if $c <= $m && $m < $c + $n {
                let r = ($m as usize).saturating_sub($c);
                $rhs[r] = $rhs[r] + $x[$a] * $y[$b] * $z;
            }
        )*
    };
}

/// The power sums `sum x^a y^b` of the Gram matrix of the `N` monomials of degree at most `D`
/// from the `C`-th (`3 C <= m < (2 D + 1)(2 D + 2) / 2` in degree order; 0 elsewhere), the
/// right side `sum z x^a y^b` of those monomials and `sum z^2` of each lane's points, in the
/// points' order (`jet::normal_equations`); a lane with fewer points adds nothing past its
/// points.
#[inline(always)]
fn power_sums<const N: usize, const D: usize, const C: usize>(
    local: [&[[f64; 3]]; LANES],
) -> ([Lanes; SUMS], [Lanes; N], Lanes) {
    const { assert!(C <= 1 && N + C == (D + 1) * (D + 2) / 2) };
    let sum_count = (2 * D + 1) * (2 * D + 2) / 2;
    let first_sum = 3 * C;
    let mut sums = [Lanes::ZERO; SUMS];
    let mut rhs = [Lanes::ZERO; N];
    let mut zz = Lanes::ZERO;
    let count = local.iter().map(|l| l.len()).max().unwrap_or(0);
    // The points in lane layout, a block at a time: each lane's `x`, `y`, `z` and 1 where it
    // has the point, zeros past its points (whose zeros would otherwise add 1 to the count
    // `sum x^0 y^0`; the other powers of a zero are zeros). Plain copies, so that the sums
    // read whole vectors: read lane by lane behind a test of each lane's length, with `powi`
    // lane by lane, the fit took twice the instructions.
    for start in (0..count).step_by(BLOCK) {
        let mut block = [[Lanes::ZERO; 4]; BLOCK];
        let rows = &mut block[..BLOCK.min(count - start)];
        for (i, points) in local.iter().enumerate() {
            for (row, q) in rows.iter_mut().zip(points.get(start..).unwrap_or_default()) {
                (row[0].0[i], row[1].0[i], row[2].0[i]) = (q[0], q[1], q[2]);
                row[3].0[i] = 1.0;
            }
        }
        for &[x, y, z, present] in rows.iter() {
            let x_powers = powers(x, present);
            let y_powers = powers(y, Lanes::splat(1.0));
            // Every index a constant (as the scalar path's).
            with_power_sum_exponents!(lane_power_sums!(
                sums, first_sum, sum_count, rhs, C, N, x_powers, y_powers, z
            ));
            zz = zz + z * z;
        }
    }
    (sums, rhs, zz)
}

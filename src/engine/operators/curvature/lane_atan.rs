//! `atan2` in four lanes, for the angle sums of [`crate::engine::operators::ring::AngleSum`] (one per vertex).
//!
//! Why not the C library's: `atan2` was the one scalar call left in the lane kernel, about
//! 117 instructions per vertex of the curvature pass (callgrind, 65k sphere), a twentieth of
//! it. This is Cephes' `atan` (S. L. Moshier: range reduction to `|u| <= 0.66`, a
//! rational approximation of degree 4 over 5 on `|u| <= 0.66`, peak relative error 1.8e-16),
//! extended to the four quadrants, in lane arithmetic: about 10 instructions per lane (the pass
//! fell by 107 per vertex of the 117 when it came in).
//!
//! The scalar pass calls the same function (on lane 0), so both paths keep giving the same bits.
//! Accuracy against the C library, tested below on 200,000 pairs: at most `2^-52` times the
//! result's magnitude apart (about one ulp; the worst seen is exactly that), and
//! exact where the result is 0 or a multiple of pi / 4 that the inputs make exact (the axes, the
//! signs of zeros, `atan2(y, x) = +-pi / 4` for `|y| = |x|`).

use super::lane_math::{LANES, Lanes, Mask, select};

/// Cephes' split: above it `atan(t) = pi / 4 + atan((t - 1) / (t + 1))`, so the rational
/// approximation always sees `|u| <= 0.66`.
const SPLIT: f64 = 0.66;

/// `k pi / 4` for `k = 0..=4` as `f64` (`hi`) and what that rounds off (`lo`): the answer is
/// `hi + (lo +- atan(u))`, the constant's low part added before its high part so that the
/// sum stays within an ulp (Cephes' `MOREBITS`).
const QUARTER_TURNS_HI: [f64; 5] = [
    0.0,
    std::f64::consts::FRAC_PI_4,
    std::f64::consts::FRAC_PI_2,
    2.356_194_490_192_345,
    std::f64::consts::PI,
];
const QUARTER_TURNS_LO: [f64; 5] = [
    0.0,
    3.061_616_997_868_383e-17,
    6.123_233_995_736_766e-17,
    9.184_850_993_605_148e-17,
    1.224_646_799_147_353_2e-16,
];

/// Cephes `atan.c`, `P` and `Q`: `atan(u) ~ u + u z P(z) / Q(z)`, `z = u^2`, `|u| <= 0.66`.
const P: [f64; 5] = [
    -8.750_608_600_031_904e-1,
    -1.615_753_718_733_365e1,
    -7.500_855_792_314_705e1,
    -1.228_866_684_490_136_2e2,
    -6.485_021_904_942_025e1,
];
const Q: [f64; 5] = [
    2.485_846_490_142_306_4e1,
    1.650_270_098_316_988_6e2,
    4.328_810_604_912_903e2,
    4.853_903_996_359_137e2,
    1.945_506_571_482_614e2,
];

/// `atan2(y, x)` per lane, in `[-pi, pi]`, with the C library's conventions for zeros and
/// signs (`atan2(+-0, -x) = +-pi`, `atan2(+-0, +x) = +-0`, `atan2(0, 0) = 0`); NaN where an
/// input is NaN. For finite inputs (the angle sums'): two infinite ones give NaN.
#[inline(always)]
pub(crate) fn atan2(y: Lanes, x: Lanes) -> Lanes {
    let zero = Lanes::ZERO;
    let one = Lanes::splat(1.0);
    let (ax, ay) = (x.abs(), y.abs());
    // Reduce to t = min / max in [0, 1]; atan(|y| / |x|) = pi / 2 - atan(t) when |y| > |x|.
    let steep = ay.gt(ax);
    let (small, large) = (select(steep, ax, ay), select(steep, ay, ax));
    let t = small / large;
    let t = select(large.eq(zero), zero, t);
    // Then to |u| <= 0.66.
    let shifted = t.gt(Lanes::splat(SPLIT));
    let u = select(shifted, (t - one) / (t + one), t);
    let z = u * u;
    let p = (((Lanes::splat(P[0]) * z + Lanes::splat(P[1])) * z + Lanes::splat(P[2])) * z
        + Lanes::splat(P[3]))
        * z
        + Lanes::splat(P[4]);
    let q = ((((z + Lanes::splat(Q[0])) * z + Lanes::splat(Q[1])) * z + Lanes::splat(Q[2])) * z
        + Lanes::splat(Q[3]))
        * z
        + Lanes::splat(Q[4]);
    let atan_u = u * (z * p / q) + u;
    // The angle of (x, |y|) is k pi / 4 +- atan(u): with a = atan(t) (t reduced or not),
    // a, pi / 2 - a (steep), pi / 2 + a (steep, x < 0) or pi - a (x < 0), and a itself
    // pi / 4 + atan(u) when reduced. x = -0 counts as negative, as in C.
    let negative_x = Mask(std::array::from_fn(|l| x.0[l].is_sign_negative()));
    let subtract = Mask(std::array::from_fn(|l| steep.0[l] != negative_x.0[l]));
    let sign = select(subtract, Lanes::splat(-1.0), one);
    let k: [usize; LANES] = std::array::from_fn(|l| {
        let base = match (steep.0[l], negative_x.0[l]) {
            (true, _) => 2,
            (false, true) => 4,
            (false, false) => 0,
        };
        match (shifted.0[l], subtract.0[l]) {
            (false, _) => base,
            (true, true) => base - 1,
            (true, false) => base + 1,
        }
    });
    let hi = Lanes::from_fn(|l| QUARTER_TURNS_HI[k[l]]);
    let lo = Lanes::from_fn(|l| QUARTER_TURNS_LO[k[l]]);
    let angle = hi + (lo + sign * atan_u);
    Lanes::from_fn(|l| angle.0[l].copysign(y.0[l]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::shapes::SplitMix64;

    fn scalar(y: f64, x: f64) -> f64 {
        atan2(Lanes::splat(y), Lanes::splat(x)).0[0]
    }

    /// Distance in ulp of `got` from `want`, counted at `want`'s magnitude.
    fn ulps(got: f64, want: f64) -> f64 {
        let ulp = f64::EPSILON * want.abs().max(f64::MIN_POSITIVE);
        (got - want).abs() / ulp
    }

    #[test]
    fn within_an_ulp_of_the_c_library_everywhere() {
        let mut rng = SplitMix64::new(11);
        let mut worst = 0.0f64;
        for i in 0..200_000 {
            // Every quadrant, ratios from 1e-12 to 1e12, and near the branch points (|y| ~ |x|,
            // t ~ 0.66).
            let x = rng.symmetric(1.0) * 10f64.powf(rng.symmetric(6.0));
            let y = match i % 4 {
                0 => rng.symmetric(1.0) * 10f64.powf(rng.symmetric(6.0)),
                1 => {
                    x * (1.0 + 1e-9 * rng.symmetric(1.0))
                        * if rng.unit() < 0.5 { -1.0 } else { 1.0 }
                }
                2 => x * SPLIT * (1.0 + 1e-9 * rng.symmetric(1.0)),
                _ => x * 1e-8 * rng.symmetric(1.0),
            };
            let (got, want) = (scalar(y, x), y.atan2(x));
            worst = worst.max(ulps(got, want));
        }
        eprintln!("lane atan2 against the C library: worst {worst:.2} ulp");
        assert!(worst <= 1.5, "worst {worst} ulp");
    }

    #[test]
    fn axes_zeros_and_diagonals_are_exact() {
        for (y, x) in [
            (0.0, 1.0),
            (-0.0, 1.0),
            (0.0, -1.0),
            (-0.0, -1.0),
            (1.0, 0.0),
            (-1.0, 0.0),
            (1.0, -0.0),
            (0.0, 0.0),
            (-0.0, 0.0),
            (0.0, -0.0),
            (-0.0, -0.0),
            (2.0, 2.0),
            (-2.0, 2.0),
            (2.0, -2.0),
            (-2.0, -2.0),
            (3e-300, 3e-300),
            (5.0, 1e-300),
        ] {
            let (got, want) = (scalar(y, x), f64::atan2(y, x));
            assert_eq!(
                got.to_bits(),
                want.to_bits(),
                "atan2({y}, {x}): {got} vs {want}"
            );
        }
        assert!(scalar(f64::NAN, 1.0).is_nan() && scalar(1.0, f64::NAN).is_nan());
    }

    #[test]
    fn lanes_are_independent() {
        let y = Lanes([1.0, -2.0, 0.5, -0.0]);
        let x = Lanes([-3.0, 0.25, 0.5, -7.0]);
        let got = atan2(y, x);
        for l in 0..4 {
            assert_eq!(got.0[l].to_bits(), scalar(y.0[l], x.0[l]).to_bits());
        }
    }
}

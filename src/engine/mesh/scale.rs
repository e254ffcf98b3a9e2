//! Exact rescaling of meshes of extreme size.
//!
//! The operators multiply up to four lengths together (squared edges times squared edges in
//! the direction fit, areas squared in the degeneracy test), so a mesh whose extent is beyond
//! about 1e70 overflows and one below about 1e-70 underflows into subnormals: every face then
//! looks degenerate and the sums go wrong (the audit of 2026-12-17: a sphere scaled by 1e78
//! came back all "degenerate" with a total Gaussian curvature of -60 pi). Such a mesh is
//! computed scaled by a power of two that brings its extent into `[1, 2)`, and the results
//! are scaled back. Multiplying by a power of two is exact (short of underflow), so the
//! results equal those of the mesh at a normal size, scaled; meshes of ordinary extent are not
//! touched at all.

use crate::engine::mesh::SurfaceMesh;

/// Meshes whose bounding-box extent (its largest side) lies in `[2^-MAX_EXPONENT,
/// 2^MAX_EXPONENT]` are computed as they are.
pub const MAX_EXPONENT: i32 = 64;

/// A power of two `2^exponent` that a mesh is multiplied by before the computation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PowerOfTwo {
    pub exponent: i32,
}

impl PowerOfTwo {
    /// The scale that brings the extent of `positions` into `[1, 2)`, or `None` when the
    /// extent is within the ordinary range (or zero: nothing to scale).
    pub fn normalizing<const N: usize>(positions: &[[f64; N]]) -> Option<Self> {
        let mut lo = [f64::INFINITY; N];
        let mut hi = [f64::NEG_INFINITY; N];
        for x in positions {
            for k in 0..N {
                lo[k] = lo[k].min(x[k]);
                hi[k] = hi[k].max(x[k]);
            }
        }
        // Half-differences cannot overflow where the difference could.
        let half_extent = (0..N)
            .map(|k| 0.5 * hi[k] - 0.5 * lo[k])
            .fold(0.0, f64::max);
        if !(half_extent > 0.0 && half_extent.is_finite()) {
            return None;
        }
        let exponent = exponent_of(half_extent) + 1;
        (exponent.abs() > MAX_EXPONENT).then_some(Self {
            exponent: -exponent,
        })
    }

    /// The inverse scale.
    pub fn inverse(self) -> Self {
        Self {
            exponent: -self.exponent,
        }
    }

    /// `x * 2^exponent`, exact unless the result under- or overflows; done in two factors so
    /// that each is a normal number.
    pub fn apply(self, x: f64) -> f64 {
        let first = self.exponent / 2;
        x * power_of_two(first) * power_of_two(self.exponent - first)
    }

    /// `x * 2^(k * exponent)`: the factor for a quantity of dimension length^k.
    pub fn apply_power(self, x: f64, k: i32) -> f64 {
        Self {
            exponent: self.exponent * k,
        }
        .apply(x)
    }

    /// A copy of `mesh` scaled by this factor.
    pub fn scaled<const N: usize>(self, mesh: &SurfaceMesh<N>) -> SurfaceMesh<N> {
        let mut out = mesh.clone();
        let positions = mesh
            .positions()
            .iter()
            .map(|x| x.map(|c| self.apply(c)))
            .collect();
        out.set_positions(positions)
            .expect("scaling by a power of two keeps finite coordinates finite");
        out
    }
}

/// `floor(log2(x))` of a positive finite `x` (subnormals included).
fn exponent_of(x: f64) -> i32 {
    let bits = x.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    if biased == 0 {
        // Subnormal: the position of the highest set mantissa bit.
        let mantissa = bits & ((1 << 52) - 1);
        -1074 + (63 - mantissa.leading_zeros() as i32)
    } else {
        biased - 1023
    }
}

/// `2^e` for `e` in the normal range `[-1022, 1023]` (the callers halve larger exponents).
fn power_of_two(e: i32) -> f64 {
    let e = e.clamp(-1022, 1023);
    f64::from_bits(((e + 1023) as u64) << 52)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ordinary_extents_are_left_alone_and_extreme_ones_normalized_exactly() {
        let unit = [[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]];
        assert_eq!(PowerOfTwo::normalizing(&unit), None);
        assert_eq!(PowerOfTwo::normalizing(&[[5.0, 5.0, 5.0]]), None);
        for scale in [1e-300, 1e-100, 1e100, 1e300] {
            let p = [[0.0, 0.0, 0.0], [scale, -scale, 0.5 * scale]];
            let s = PowerOfTwo::normalizing(&p).expect("extreme");
            let extent = s.apply(scale);
            assert!((1.0..2.0).contains(&extent), "{scale}: {extent}");
            // Exact round trip.
            for x in [scale, -scale, 0.5 * scale] {
                assert_eq!(s.inverse().apply(s.apply(x)), x);
            }
        }
        // Near the largest finite numbers the half-extent does not overflow.
        let p = [[-f64::MAX, 0.0, 0.0], [f64::MAX, 1.0, 1.0]];
        let s = PowerOfTwo::normalizing(&p).expect("extreme");
        assert!(s.apply(f64::MAX).is_finite());
        assert_eq!(exponent_of(f64::MIN_POSITIVE / 4.0), -1024);
    }
}

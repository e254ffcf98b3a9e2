//! Arithmetic on four `f64` lanes, the building block of the vector kernels ([`super::lanes`]
//! for vertices, [`crate::engine::operators::face_terms`] for faces).
//!
//! A [`Lanes`] value holds one `f64` per lane; every operation acts lane by lane with the same
//! IEEE operation as the scalar code (no fused multiply-add, no reassociation), so a kernel
//! written with these types gets the scalar bits in every lane. The compiler packs the arrays
//! into vector registers: the kernels are compiled a second time with AVX2 enabled and chosen at
//! run time (four lanes in one register; two registers of two lanes without it).

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Not, Sub};

/// Lanes per value: one AVX register of `f64`.
pub(crate) const LANES: usize = 4;

/// One `f64` per lane.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C, align(32))]
pub(crate) struct Lanes(pub(crate) [f64; LANES]);

/// One `bool` per lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Mask(pub(crate) [bool; LANES]);

pub(crate) type Lanes3 = [Lanes; 3];

impl Lanes {
    pub(crate) const ZERO: Self = Self([0.0; LANES]);

    #[inline(always)]
    pub(crate) fn splat(x: f64) -> Self {
        Self([x; LANES])
    }

    #[inline(always)]
    pub(crate) fn from_fn(f: impl FnMut(usize) -> f64) -> Self {
        Self(std::array::from_fn(f))
    }

    #[inline(always)]
    pub(crate) fn map(self, f: impl Fn(f64) -> f64) -> Self {
        Self::from_fn(|l| f(self.0[l]))
    }

    #[inline(always)]
    pub(crate) fn compare(self, other: Self, f: impl Fn(f64, f64) -> bool) -> Mask {
        Mask(std::array::from_fn(|l| f(self.0[l], other.0[l])))
    }

    #[inline(always)]
    pub(crate) fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }

    /// `f64::max` per lane (the non-NaN operand where one is NaN).
    #[inline(always)]
    pub(crate) fn max(self, other: Self) -> Self {
        Self::from_fn(|l| self.0[l].max(other.0[l]))
    }

    #[inline(always)]
    pub(crate) fn abs(self) -> Self {
        self.map(f64::abs)
    }

    #[inline(always)]
    pub(crate) fn gt(self, other: Self) -> Mask {
        self.compare(other, |a, b| a > b)
    }

    #[inline(always)]
    pub(crate) fn ge(self, other: Self) -> Mask {
        self.compare(other, |a, b| a >= b)
    }

    #[inline(always)]
    pub(crate) fn lt(self, other: Self) -> Mask {
        self.compare(other, |a, b| a < b)
    }

    #[inline(always)]
    pub(crate) fn eq(self, other: Self) -> Mask {
        self.compare(other, |a, b| a == b)
    }

    /// `f64::is_finite` per lane.
    #[inline(always)]
    pub(crate) fn is_finite(self) -> Mask {
        self.abs().lt(Self::splat(f64::INFINITY))
    }
}

/// `mask ? a : b` per lane.
#[inline(always)]
pub(crate) fn select(mask: Mask, a: Lanes, b: Lanes) -> Lanes {
    Lanes::from_fn(|l| if mask.0[l] { a.0[l] } else { b.0[l] })
}

impl Mask {
    #[inline(always)]
    pub(crate) fn any(self) -> bool {
        self.0.iter().any(|&m| m)
    }
}

macro_rules! lanewise {
    ($trait:ident, $method:ident, $ty:ident, $op:tt) => {
        impl $trait for $ty {
            type Output = Self;
            #[inline(always)]
            fn $method(self, other: Self) -> Self {
                Self(std::array::from_fn(|l| self.0[l] $op other.0[l]))
            }
        }
    };
}
lanewise!(Add, add, Lanes, +);
lanewise!(Sub, sub, Lanes, -);
lanewise!(Mul, mul, Lanes, *);
lanewise!(Div, div, Lanes, /);
lanewise!(BitAnd, bitand, Mask, &);
lanewise!(BitOr, bitor, Mask, |);

impl std::ops::Neg for Lanes {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|x| -x)
    }
}

impl Not for Mask {
    type Output = Self;
    #[inline(always)]
    fn not(self) -> Self {
        Self(self.0.map(|m| !m))
    }
}

/// `crate::engine::vector::dot` per lane, same order: `((0 + a0 b0) + a1 b1) + ...`.
#[inline(always)]
pub(crate) fn dot<const N: usize>(a: &[Lanes; N], b: &[Lanes; N]) -> Lanes {
    let mut s = Lanes::ZERO;
    for k in 0..N {
        s = s + a[k] * b[k];
    }
    s
}

#[inline(always)]
pub(crate) fn cross3(a: &Lanes3, b: &Lanes3) -> Lanes3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline(always)]
pub(crate) fn scale3(a: &Lanes3, s: Lanes) -> Lanes3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

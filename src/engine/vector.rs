//! Small fixed-size vector arithmetic on `[f64; N]`.
//!
//! The engine stores points as plain arrays so that one generic code path serves surfaces in
//! R^3 and in R^n (section 7.1 of Meyer et al. 2002): everything intrinsic (lengths, angles,
//! cotangents, areas) is written once over `[f64; N]`; only the 3D extras (cross products,
//! oriented normals) are specialised.
//!
//! glam's [`DVec3`] does the 3D-only arithmetic where its operations are the engine's to the
//! bit: [`cross`] here (every cross product of the engine, the curvature pass's included), and
//! the face normals, centroids and normal sums of the smoothing (`smoothing::normal_filter`,
//! `smoothing::volume`). Its component-wise `+`, `-`, `* s`, `cross`, `length` and
//! `length_squared` are the same IEEE operations in the same order as the helpers below (no
//! fused multiply-add). Not from glam: [`dot`], which sums from `+0.0` as the lane kernel does
//! (glam's `dot` starts at the first product, and differs in the sign of an all-`-0.0` sum);
//! [`normalized`], whose test (`|a|` finite and > 0, then `a * (1 / |a|)`) differs from glam's
//! `try_normalize` on subnormal lengths; everything generic over `N` (R^n surfaces); and the
//! rest of the per-vertex curvature pass, whose scalar path is the reference that the
//! four-lane kernel (`[f64; 4]` lanes, `operators::curvature::lane_math`) matches bit for bit,
//! both spelled out component by component.

use glam::DVec3;

/// `a - b`.
#[inline(always)]
pub fn sub<const N: usize>(a: &[f64; N], b: &[f64; N]) -> [f64; N] {
    std::array::from_fn(|k| a[k] - b[k])
}

/// `a + b`.
#[inline(always)]
pub fn add<const N: usize>(a: &[f64; N], b: &[f64; N]) -> [f64; N] {
    std::array::from_fn(|k| a[k] + b[k])
}

/// `s * a`.
#[inline(always)]
pub fn scale<const N: usize>(a: &[f64; N], s: f64) -> [f64; N] {
    std::array::from_fn(|k| a[k] * s)
}

/// `acc += s * a`.
#[inline(always)]
pub fn axpy<const N: usize>(acc: &mut [f64; N], s: f64, a: &[f64; N]) {
    for k in 0..N {
        acc[k] += s * a[k];
    }
}

/// Euclidean dot product.
#[inline(always)]
pub fn dot<const N: usize>(a: &[f64; N], b: &[f64; N]) -> f64 {
    let mut s = 0.0;
    for k in 0..N {
        s += a[k] * b[k];
    }
    s
}

/// Squared Euclidean norm.
#[inline(always)]
pub fn norm2<const N: usize>(a: &[f64; N]) -> f64 {
    dot(a, a)
}

/// Euclidean norm.
#[inline(always)]
pub fn norm<const N: usize>(a: &[f64; N]) -> f64 {
    norm2(a).sqrt()
}

/// Norm of the bivector `a ∧ b`, i.e. `|a| |b| sin(a, b)`, twice the area of the triangle
/// spanned by `a` and `b`, in any dimension.
///
/// It sums the squared 2x2 minors `(a_p b_q - a_q b_p)^2` instead of evaluating the paper's
/// `sqrt(|a|^2 |b|^2 - (a.b)^2)` (eq. 13): the two are equal in exact arithmetic, but the minors
/// do not cancel catastrophically on slivers. For `N = 3` this is exactly `|a x b|`.
#[inline(always)]
pub fn wedge_norm<const N: usize>(a: &[f64; N], b: &[f64; N]) -> f64 {
    if N == 3 {
        return norm(&cross(&[a[0], a[1], a[2]], &[b[0], b[1], b[2]]));
    }
    let mut s = 0.0;
    for p in 0..N {
        for q in p + 1..N {
            let m = a[p] * b[q] - a[q] * b[p];
            s += m * m;
        }
    }
    s.sqrt()
}

/// Cross product in R^3: `[a1 b2 - a2 b1, a2 b0 - a0 b2, a0 b1 - a1 b0]` (glam's, whose
/// products are the same up to the order of their two factors, which IEEE multiplication
/// ignores).
#[inline(always)]
pub fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    DVec3::from_array(*a)
        .cross(DVec3::from_array(*b))
        .to_array()
}

/// `a / |a|`, or `None` when `|a|` is zero or not finite.
#[inline(always)]
pub fn normalized<const N: usize>(a: &[f64; N]) -> Option<[f64; N]> {
    let n = norm(a);
    if n > 0.0 && n.is_finite() {
        Some(scale(a, 1.0 / n))
    } else {
        None
    }
}

/// An orthonormal tangent basis `(t1, t2)` of the plane orthogonal to the unit vector `n`, with
/// `t1 x t2 = n` (Duff et al. 2017, "Building an orthonormal basis, revisited"; branch-free and
/// continuous except across `n_z = 0`).
pub fn tangent_basis(n: &[f64; 3]) -> ([f64; 3], [f64; 3]) {
    let sign = 1.0f64.copysign(n[2]);
    let a = -1.0 / (sign + n[2]);
    let b = n[0] * n[1] * a;
    let t1 = [1.0 + sign * n[0] * n[0] * a, sign * b, -sign * n[0]];
    let t2 = [b, sign + n[1] * n[1] * a, -n[1]];
    (t1, t2)
}

/// The all-NaN vector, the engine's internal marker for "undefined" (see `VertexStatus`).
pub const fn nan_vec<const N: usize>() -> [f64; N] {
    [f64::NAN; N]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wedge_norm_matches_cross_product_and_lagrange_identity() {
        let a = [0.3, -1.2, 2.0];
        let b = [1.5, 0.25, -0.7];
        let c = norm(&cross(&a, &b));
        assert!((wedge_norm(&a, &b) - c).abs() < 1e-14);
        let a5 = [0.3, -1.2, 2.0, 0.0, 0.0];
        let b5 = [1.5, 0.25, -0.7, 0.0, 0.0];
        assert!((wedge_norm(&a5, &b5) - c).abs() < 1e-14);
        let lagrange = (norm2(&a) * norm2(&b) - dot(&a, &b).powi(2)).sqrt();
        assert!((lagrange - c).abs() < 1e-12);
    }

    /// glam's cross product is the component formula to the bit, signed zeros and
    /// non-finite components included.
    #[test]
    fn cross_is_the_component_formula_bit_for_bit() {
        let formula = |a: &[f64; 3], b: &[f64; 3]| {
            [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ]
        };
        let mut rng = crate::engine::shapes::SplitMix64::new(5);
        let special = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            1e-310,
            f64::INFINITY,
            f64::NAN,
            3.0e300,
        ];
        for i in 0..20_000 {
            let mut pick = || {
                if i % 3 == 0 {
                    special[rng.below(special.len() as u64) as usize]
                } else {
                    rng.symmetric(1.0) * 10f64.powf(rng.symmetric(8.0))
                }
            };
            let a = [pick(), pick(), pick()];
            let b = [pick(), pick(), pick()];
            assert_eq!(
                cross(&a, &b).map(f64::to_bits),
                formula(&a, &b).map(f64::to_bits),
                "{a:?} x {b:?}"
            );
        }
    }

    #[test]
    fn tangent_basis_is_right_handed_and_orthonormal() {
        for n in [
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
            [0.6, 0.0, 0.8],
            [-0.36, 0.48, -0.8],
        ] {
            let (t1, t2) = tangent_basis(&n);
            assert!((norm(&t1) - 1.0).abs() < 1e-14);
            assert!((norm(&t2) - 1.0).abs() < 1e-14);
            assert!(dot(&t1, &t2).abs() < 1e-14);
            assert!(dot(&t1, &n).abs() < 1e-14);
            let c = cross(&t1, &t2);
            assert!(norm(&sub(&c, &n)) < 1e-14);
        }
    }
}

//! The smoothing weights of the anisotropic flow (Meyer et al. 2002, section 6.3).
//!
//! With principal curvatures `k1, k2`, mean curvature `H = (k1 + k2) / 2` and threshold `T`:
//!
//! | case | condition | `w_i` | class |
//! |---|---|---|---|
//! | 1 | `abs(k1) <= T` and `abs(k2) <= T` | 1 | flat |
//! | 2 | `abs(k1) > T`, `abs(k2) > T`, `k1 k2 > 0` | 0 | corner |
//! | 3 | `abs(k1)` least of `abs(k1), abs(k2), abs(H)` | `k1 / H` | edge |
//! | 4 | `abs(k2)` least of the three | `k2 / H` | edge |
//! | 5 | `abs(H)` least of the three | 1 | flat |
//!
//! clamped below at `min_weight` (the paper uses -0.1 "to avoid strong inverse diffusion"). On an
//! edge the speed is proportional to the smaller curvature, which is along the edge, so the
//! edge is smoothed along its length but not rounded; slightly negative weights sharpen it.
//!
//! Curvatures of single noisy vertices are large at every scale once the noise exceeds an edge
//! length, so the classification reads the curvatures of a *pre-mollified* copy of the surface
//! (one isotropic implicit step of `mollify * h^2`, the remedy the paper cites from [PR99]); the
//! flow itself moves the unmollified surface. Where a curvature is undefined (boundary,
//! degenerate or folded vertices) the weight is 1.

use crate::engine::operators::curvature::VertexCurvatures;

/// Options of the weights. Lengths are relative to the mesh's mean edge length `h`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WeightParams {
    /// The feature threshold `T` in units of `1 / h`: a vertex is on a feature where a
    /// principal curvature exceeds `threshold / h`.
    pub threshold: f64,
    /// Lower clamp of the weights (the paper: -0.1).
    pub min_weight: f64,
    /// Time step of the pre-mollification that the classification reads, in units of `h^2`;
    /// 0 classifies the current surface as the paper does.
    pub mollify: f64,
}

impl Default for WeightParams {
    fn default() -> Self {
        Self {
            threshold: 0.5,
            min_weight: -0.1,
            mollify: 4.0,
        }
    }
}

/// The classification of a vertex by its weight's case.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum VertexClass {
    /// Cases 1 and 5: smoothed isotropically.
    Flat = 0,
    /// Cases 3 and 4: smoothed along the feature only.
    Edge = 1,
    /// Case 2: held in place.
    Corner = 2,
}

/// The weight of one vertex (before the clamp) and its class, for threshold `t` (1 / mesh
/// units). NaN curvatures give `(1, Flat)`.
pub fn vertex_weight(k1: f64, k2: f64, t: f64) -> (f64, VertexClass) {
    if !(k1.is_finite() && k2.is_finite()) {
        return (1.0, VertexClass::Flat);
    }
    let (a1, a2) = (k1.abs(), k2.abs());
    if a1 <= t && a2 <= t {
        return (1.0, VertexClass::Flat);
    }
    if a1 > t && a2 > t && k1 * k2 > 0.0 {
        return (0.0, VertexClass::Corner);
    }
    let h = 0.5 * (k1 + k2);
    let ah = h.abs();
    // Ties go to the isotropic case 5, which also covers H = 0.
    if ah <= a1 && ah <= a2 {
        (1.0, VertexClass::Flat)
    } else if a1 <= a2 {
        (k1 / h, VertexClass::Edge)
    } else {
        (k2 / h, VertexClass::Edge)
    }
}

/// The speed of an edge vertex from the principal curvatures of the surface it moves on:
/// `k / H` with `k` the curvature of least magnitude (cases 3 and 4), 0 where `H = 0`.
pub fn edge_weight(k1: f64, k2: f64) -> f64 {
    let h = 0.5 * (k1 + k2);
    let k = if k1.abs() <= k2.abs() { k1 } else { k2 };
    if h == 0.0 || !h.is_finite() || !k.is_finite() {
        0.0
    } else {
        k / h
    }
}

/// The weights `w_i`, clamped to `[min_weight, 1]`, and classes of every vertex, for mean edge
/// length `h`. `classifier` holds the curvatures that decide each vertex's case (the
/// pre-mollified surface), `actual` those of the surface that moves: an edge vertex's speed
/// `k / H` is read from `actual`, since `w_i` multiplies the actual `K_i` (with `classifier`
/// and `actual` the same, this is exactly the paper's rule).
pub fn anisotropic_weights(
    classifier: &VertexCurvatures,
    actual: &VertexCurvatures,
    params: &WeightParams,
    h: f64,
) -> (Vec<f64>, Vec<VertexClass>) {
    let t = params.threshold / h;
    (0..classifier.len())
        .map(|v| {
            let (w, class) = vertex_weight(classifier.k1[v], classifier.k2[v], t);
            let w = match class {
                VertexClass::Edge => edge_weight(actual.k1[v], actual.k2[v]),
                _ => w,
            };
            (w.clamp(params.min_weight, 1.0), class)
        })
        .unzip()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_five_cases_of_section_6_3() {
        let t = 1.0;
        assert_eq!(vertex_weight(0.5, -0.9, t), (1.0, VertexClass::Flat));
        assert_eq!(vertex_weight(3.0, 2.0, t), (0.0, VertexClass::Corner));
        assert_eq!(vertex_weight(-3.0, -2.0, t), (0.0, VertexClass::Corner));
        // A cube edge: k1 large, k2 ~ 0 -> speed k2 / H, small.
        let (w, c) = vertex_weight(4.0, 0.2, t);
        assert_eq!(c, VertexClass::Edge);
        assert!((w - 0.2 / 2.1).abs() < 1e-15);
        // Negative minimal curvature: inverse diffusion, clamped by the caller.
        let (w, _) = vertex_weight(4.0, -0.4, t);
        assert!(w < 0.0);
        // A saddle: |H| is the least, isotropic.
        assert_eq!(vertex_weight(3.0, -2.5, t), (1.0, VertexClass::Flat));
        assert_eq!(vertex_weight(3.0, -3.0, t), (1.0, VertexClass::Flat));
        assert_eq!(vertex_weight(f64::NAN, 1.0, t), (1.0, VertexClass::Flat));
    }

    #[test]
    fn weights_never_exceed_one_in_magnitude() {
        let t = 0.3;
        for i in -40..=40 {
            for j in -40..=40 {
                let (w, _) = vertex_weight(i as f64 * 0.1, j as f64 * 0.1, t);
                assert!(w.abs() <= 1.0 + 1e-12, "{i} {j} {w}");
            }
        }
    }
}

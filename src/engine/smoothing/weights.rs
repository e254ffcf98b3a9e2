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
//! (the remedy the paper cites from \[PR99\]): by default the feature-preserving
//! [`super::normal_filter`], guided by one isotropic implicit step of `mollify * h^2`
//! ([`Mollifier::GuidedNormals`]), or that isotropic step alone ([`Mollifier::Linear`]). The
//! flow itself moves the unmollified surface. Where a curvature is undefined (boundary,
//! degenerate or folded vertices) the weight is 1.
//!
//! The classification's `k1`, `k2` (and the directions that thin the edge band) are the
//! paper's one-ring operators by default, or those of a neighbourhood estimator
//! ([`WeightParams::estimator`], at its default radius) on the same mollified copy; the edge
//! speeds `k / H` stay the paper's on the actual surface.

use crate::engine::estimators::Estimator;
use crate::engine::operators::curvature::VertexCurvatures;

use super::normal_filter::NormalFilterParams;

/// How the classification's copy of the surface is mollified.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mollifier {
    /// One isotropic implicit step of `mollify * h^2` (blurs features with the noise).
    Linear,
    /// Face normals filtered by a joint bilateral filter guided by the linear step, then the
    /// vertices fitted to them ([`super::normal_filter`]): keeps sharp features.
    #[default]
    GuidedNormals,
}

/// Options of the weights. Lengths are relative to the mesh's mean edge length `h`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WeightParams {
    /// The feature threshold `T` in units of `1 / h`: a vertex is on a feature where a
    /// principal curvature exceeds `threshold / h`.
    pub threshold: f64,
    /// Lower clamp of the weights (the paper: -0.1).
    pub min_weight: f64,
    /// Time step of the isotropic pre-mollification that the classification reads (or that
    /// guides the normal filter), in units of `h^2`; 0 classifies the current surface as the
    /// paper does.
    pub mollify: f64,
    /// Which mollifier the classification reads.
    pub mollifier: Mollifier,
    /// Options of [`Mollifier::GuidedNormals`].
    pub normal_filter: NormalFilterParams,
    /// The estimator of the classification's principal curvatures and directions, at its
    /// default radius ([`crate::engine::estimators`]); [`Estimator::Meyer`]: the paper's.
    pub estimator: Estimator,
}

impl Default for WeightParams {
    fn default() -> Self {
        Self {
            threshold: 0.5,
            min_weight: -0.1,
            mollify: 8.0,
            mollifier: Mollifier::default(),
            normal_filter: NormalFilterParams::default(),
            estimator: Estimator::Meyer,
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

/// The class of every vertex by the paper's five cases, read from `classifier` (the
/// pre-mollified surface's curvatures) with threshold `params.threshold / h`.
pub fn classify(classifier: &VertexCurvatures, params: &WeightParams, h: f64) -> Vec<VertexClass> {
    let t = params.threshold / h;
    (0..classifier.len())
        .map(|v| vertex_weight(classifier.k1[v], classifier.k2[v], t).1)
        .collect()
}

/// The weights `w_i` of `classes`, clamped to `[min_weight, 1]`: 1 on flat vertices, 0 on
/// corners, and on edges the speed `k / H` of [`edge_weight`] read from `actual`, the
/// curvatures of the surface that moves (since `w_i` multiplies the actual `K_i`).
pub fn class_weights(
    classes: &[VertexClass],
    actual: &VertexCurvatures,
    min_weight: f64,
) -> Vec<f64> {
    classes
        .iter()
        .enumerate()
        .map(|(v, class)| {
            let w = match class {
                VertexClass::Flat => 1.0,
                VertexClass::Corner => 0.0,
                VertexClass::Edge => edge_weight(actual.k1[v], actual.k2[v]),
            };
            w.clamp(min_weight, 1.0)
        })
        .collect()
}

/// The weights `w_i`, clamped to `[min_weight, 1]`, and classes of every vertex, for mean edge
/// length `h`: [`classify`] then [`class_weights`]. With `classifier` and `actual` the same,
/// this is exactly the paper's rule.
pub fn anisotropic_weights(
    classifier: &VertexCurvatures,
    actual: &VertexCurvatures,
    params: &WeightParams,
    h: f64,
) -> (Vec<f64>, Vec<VertexClass>) {
    let classes = classify(classifier, params, h);
    (class_weights(&classes, actual, params.min_weight), classes)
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

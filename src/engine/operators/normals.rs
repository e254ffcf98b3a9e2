//! The vertex normal rule.
//!
//! The paper normalises the mean curvature normal `K` (section 3.5) and falls back to the
//! averaged face normals where `K` vanishes. We state the rule precisely:
//!
//! 1. `n_area` is the area-weighted sum of the incident non-degenerate faces' normals, oriented
//!    by the faces' winding (free: it is the sum of the faces' cross products).
//! 2. Where `K` is defined (interior manifold vertex, no degenerate face), is not negligible
//!    (`|K| * l > 1e-10`, with `l` the RMS length of the incident edges, a scale-free test) and
//!    agrees with the faces (`|cos(K, n_area)| >= 0.5`), the normal is `K / |K|` flipped to the
//!    side of `n_area`: exact on spheres, and the paper's choice.
//! 3. Otherwise (flat points, saddles with `H ~ 0`, boundary, non-manifold or degenerate
//!    vertices) the normal is the angle-weighted average of the face normals (Thürmer and
//!    Wüthrich 1998), which does not depend on how the faces are subdivided: `K` is then
//!    dominated by tangential discretisation error or measures something else (the boundary's
//!    geodesic curvature).

use crate::engine::vector::{dot, norm, normalized, scale};

/// Thresholds of the normal rule.
#[derive(Debug, Clone, Copy)]
pub struct NormalParams {
    /// Minimum `|cos|` between `K` and the face normal for `K` to be used.
    pub agreement: f64,
    /// Minimum `|K| * l` (dimensionless) for `K` to be used.
    pub min_relative_magnitude: f64,
}

impl Default for NormalParams {
    fn default() -> Self {
        Self {
            agreement: 0.5,
            min_relative_magnitude: 1e-10,
        }
    }
}

/// The unit normal of a vertex by the rule above; `None` when no incident face has a normal.
///
/// `mean_curvature_normal` is `K` (or `None` where undefined), `area_weighted_sum` the sum of
/// the incident faces' cross products, `length_scale` the RMS incident edge length, and
/// `angle_weighted_sum` computes the angle-weighted sum of unit face normals, called only when
/// the rule falls back to it.
pub fn vertex_normal(
    mean_curvature_normal: Option<&[f64; 3]>,
    area_weighted_sum: &[f64; 3],
    length_scale: f64,
    params: &NormalParams,
    angle_weighted_sum: impl FnOnce() -> [f64; 3],
) -> Option<[f64; 3]> {
    let faces = normalized(area_weighted_sum)?;
    if let Some(k) = mean_curvature_normal {
        let magnitude = norm(k);
        if magnitude * length_scale > params.min_relative_magnitude {
            let cos = dot(k, &faces) / magnitude;
            if cos.abs() >= params.agreement {
                return Some(scale(k, cos.signum() / magnitude));
            }
        }
    }
    Some(normalized(&angle_weighted_sum()).unwrap_or(faces))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_rule() {
        let p = NormalParams::default();
        let faces = [0.0, 0.1, 2.0];
        let by_angle = || [0.0, 0.0, 5.0];
        // K agrees (up to sign): K's direction, on the faces' side.
        let n = vertex_normal(Some(&[0.0, 0.0, -3.0]), &faces, 1.0, &p, || unreachable!()).unwrap();
        assert_eq!(n, [0.0, 0.0, 1.0]);
        // K nearly tangent, K negligible, K undefined: the angle-weighted normal.
        for k in [Some(&[1.0, 0.0, 0.1]), Some(&[0.0, 0.0, 1e-12]), None] {
            let n = vertex_normal(k, &faces, 1.0, &p, by_angle).unwrap();
            assert_eq!(n, [0.0, 0.0, 1.0]);
        }
        assert!(vertex_normal(None, &[0.0; 3], 1.0, &p, by_angle).is_none());
    }
}

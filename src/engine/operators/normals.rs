//! The vertex normal rule.
//!
//! The paper normalises the mean curvature normal `K` (section 3.5) and falls back to the
//! averaged face normals where `K` vanishes. We state the rule precisely:
//!
//! 1. `n_faces` is the angle-weighted average of the incident non-degenerate faces' unit normals
//!    (Thürmer and Wüthrich 1998), oriented by the faces' winding.
//! 2. Where `K` is defined (interior manifold vertex, no degenerate face), is not negligible
//!    (`|K| * l > 1e-10`, with `l` the RMS length of the incident edges, a scale-free test) and
//!    agrees with the faces (`|cos(K, n_faces)| >= 0.5`), the normal is `K / |K|` flipped to the
//!    side of `n_faces`: exact on spheres, and the paper's choice.
//! 3. Otherwise (flat points, saddles with `H ~ 0`, boundary, non-manifold or degenerate
//!    vertices) the normal is `n_faces`: `K` is then dominated by tangential discretisation error
//!    or measures something else (the boundary's geodesic curvature).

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
/// `mean_curvature_normal` is `K` (or `None` where undefined), `face_normal_sum` the
/// angle-weighted sum of incident unit face normals, `length_scale` the RMS incident edge
/// length.
pub fn vertex_normal(
    mean_curvature_normal: Option<&[f64; 3]>,
    face_normal_sum: &[f64; 3],
    length_scale: f64,
    params: &NormalParams,
) -> Option<[f64; 3]> {
    let faces = normalized(face_normal_sum)?;
    if let Some(k) = mean_curvature_normal {
        let magnitude = norm(k);
        if magnitude * length_scale > params.min_relative_magnitude {
            let cos = dot(k, &faces) / magnitude;
            if cos.abs() >= params.agreement {
                return Some(scale(k, cos.signum() / magnitude));
            }
        }
    }
    Some(faces)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_rule() {
        let p = NormalParams::default();
        let faces = [0.0, 0.1, 2.0];
        // K agrees (up to sign): K's direction, on the faces' side.
        let n = vertex_normal(Some(&[0.0, 0.0, -3.0]), &faces, 1.0, &p).unwrap();
        assert_eq!(n, [0.0, 0.0, 1.0]);
        // K nearly tangent: faces win.
        let n = vertex_normal(Some(&[1.0, 0.0, 0.1]), &faces, 1.0, &p).unwrap();
        assert!((n[2] - 2.0 / (4.01f64).sqrt()).abs() < 1e-12);
        // K negligible: faces win.
        let n = vertex_normal(Some(&[0.0, 0.0, 1e-12]), &faces, 1.0, &p).unwrap();
        assert!((n[1] - 0.1 / (4.01f64).sqrt()).abs() < 1e-12);
        assert!(vertex_normal(None, &[0.0; 3], 1.0, &p).is_none());
    }
}

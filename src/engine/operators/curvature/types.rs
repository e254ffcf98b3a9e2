//! The types the curvature pass shares with its lane kernel ([`super::lanes`]): the pass's
//! parameters and one vertex's values.

use crate::engine::operators::directions::DirectionFit;
use crate::engine::operators::normals::NormalParams;
use crate::engine::operators::ring::RingParams;
use crate::engine::status::VertexStatus;
use crate::engine::vector::nan_vec;

/// Options of the curvature pass.
#[derive(Debug, Clone, Copy)]
pub struct CurvatureParams {
    pub ring: RingParams,
    pub normals: NormalParams,
    /// Relative spread `(l1 - l2) / max(|l1|, |l2|)` of the fitted tensor's eigenvalues below
    /// which a vertex is flagged umbilic (dimensionless).
    pub umbilic_tolerance: f64,
    /// Whether to fit principal directions (the only part that needs a second loop).
    pub principal_directions: bool,
    /// The unknowns of the direction fit.
    pub direction_fit: DirectionFit,
}

impl Default for CurvatureParams {
    fn default() -> Self {
        Self {
            ring: RingParams::default(),
            normals: NormalParams::default(),
            umbilic_tolerance: 0.01,
            principal_directions: true,
            direction_fit: DirectionFit::default(),
        }
    }
}

/// The values of one vertex, written to the output arrays at once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct VertexRecord {
    pub area: f64,
    pub mean_curvature_normal: [f64; 3],
    pub normal: [f64; 3],
    pub mean_curvature: f64,
    pub gaussian_curvature: f64,
    pub angle_defect: f64,
    pub k1: f64,
    pub k2: f64,
    pub e1: [f64; 3],
    pub e2: [f64; 3],
    pub status: VertexStatus,
}

impl VertexRecord {
    /// Every value undefined (NaN, area 0), with the flags `status`.
    pub(crate) fn undefined(status: VertexStatus) -> Self {
        Self {
            area: 0.0,
            mean_curvature_normal: nan_vec(),
            normal: nan_vec(),
            mean_curvature: f64::NAN,
            gaussian_curvature: f64::NAN,
            angle_defect: f64::NAN,
            k1: f64::NAN,
            k2: f64::NAN,
            e1: nan_vec(),
            e2: nan_vec(),
            status,
        }
    }
}

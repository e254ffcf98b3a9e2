//! The per-vertex quantities a client can ask for, with their wire names (docs/api.md).

use crate::engine::CurvatureAnalysis;
use crate::engine::vector::scale;

/// One per-vertex output array.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Quantity {
    MeanCurvature,
    GaussianCurvature,
    K1,
    K2,
    Normals,
    PrincipalDirection1,
    PrincipalDirection2,
    MeanCurvatureNormal,
    MixedArea,
    VertexStatus,
    /// Integrated Gaussian curvature `2 pi - sum theta` (boundary: `pi - sum theta`).
    AngleDefect,
    /// `H * A`, the mean curvature integrated over the vertex area.
    IntegratedMeanCurvature,
    /// `K * A = (L x)_i`, the mean curvature normal integrated over the vertex area.
    IntegratedMeanCurvatureNormal,
    /// Every status flag as a bit mask (bit values in `VertexStatus`).
    VertexFlags,
}

/// What one vertex's value looks like.
pub enum Value {
    Scalar(f64),
    Vector([f64; 3]),
    Name(&'static str),
    Bits(u16),
}

impl Quantity {
    /// Every quantity, in output order.
    pub const ALL: [Quantity; 14] = [
        Quantity::MeanCurvature,
        Quantity::GaussianCurvature,
        Quantity::K1,
        Quantity::K2,
        Quantity::Normals,
        Quantity::PrincipalDirection1,
        Quantity::PrincipalDirection2,
        Quantity::MeanCurvatureNormal,
        Quantity::MixedArea,
        Quantity::VertexStatus,
        Quantity::AngleDefect,
        Quantity::IntegratedMeanCurvature,
        Quantity::IntegratedMeanCurvatureNormal,
        Quantity::VertexFlags,
    ];

    /// The quantities returned when the client names none (the documented result fields):
    /// the first ten of [`Quantity::ALL`], `mean_curvature` to `vertex_status`.
    pub const DEFAULT: [Quantity; 10] = {
        let mut out = [Quantity::MeanCurvature; 10];
        let mut i = 0;
        while i < out.len() {
            out[i] = Quantity::ALL[i];
            i += 1;
        }
        out
    };

    /// The field name on the wire.
    pub fn name(self) -> &'static str {
        match self {
            Quantity::MeanCurvature => "mean_curvature",
            Quantity::GaussianCurvature => "gaussian_curvature",
            Quantity::K1 => "k1",
            Quantity::K2 => "k2",
            Quantity::Normals => "normals",
            Quantity::PrincipalDirection1 => "principal_direction_1",
            Quantity::PrincipalDirection2 => "principal_direction_2",
            Quantity::MeanCurvatureNormal => "mean_curvature_normal",
            Quantity::MixedArea => "mixed_area",
            Quantity::VertexStatus => "vertex_status",
            Quantity::AngleDefect => "angle_defect",
            Quantity::IntegratedMeanCurvature => "integrated_mean_curvature",
            Quantity::IntegratedMeanCurvatureNormal => "integrated_mean_curvature_normal",
            Quantity::VertexFlags => "vertex_flags",
        }
    }

    /// Parses a wire name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|q| q.name() == name)
    }

    /// Parses a comma-separated list (`"k1,k2,normals"`), `vertex_status` added when missing;
    /// the error names the unknown entry and lists the valid ones.
    pub fn parse_list(list: &str) -> Result<Vec<Self>, String> {
        let mut out = Vec::new();
        for name in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let q = Self::from_name(name).ok_or_else(|| {
                let valid: Vec<_> = Self::ALL.iter().map(|q| q.name()).collect();
                format!("unknown quantity '{name}'; valid: {}", valid.join(", "))
            })?;
            if !out.contains(&q) {
                out.push(q);
            }
        }
        if out.is_empty() {
            return Err("the quantity list is empty".into());
        }
        // Every narrowed result still says why a value is null (docs/api.md: the vertex's status
        // says why).
        if !out.contains(&Quantity::VertexStatus) {
            out.push(Quantity::VertexStatus);
        }
        Ok(out)
    }

    /// Whether the quantity needs the principal-direction fit.
    pub fn needs_directions(self) -> bool {
        matches!(
            self,
            Quantity::PrincipalDirection1 | Quantity::PrincipalDirection2
        )
    }

    /// Components per vertex (1 or 3).
    pub fn components(self) -> usize {
        match self {
            Quantity::Normals
            | Quantity::PrincipalDirection1
            | Quantity::PrincipalDirection2
            | Quantity::MeanCurvatureNormal
            | Quantity::IntegratedMeanCurvatureNormal => 3,
            _ => 1,
        }
    }

    /// Whether the quantity takes both signs (curvatures, angle defects): its plot's default
    /// range is symmetric about 0 with a diverging colormap; unsigned ones (areas, flags) get
    /// a sequential map over their own range.
    pub fn signed(self) -> bool {
        !matches!(
            self,
            Quantity::MixedArea | Quantity::VertexStatus | Quantity::VertexFlags
        )
    }

    /// The unit of the values, `length` standing for the mesh's coordinate unit: `1/length`
    /// (H, k1, k2, the mean curvature normal), `1/length^2` (K), `length^2` (areas), `length`
    /// (integrals of H), `rad` (angle defects), `1` (unit vectors), `bitmask` (flags) and
    /// `name` (the status).
    pub fn units(self) -> &'static str {
        match self {
            Quantity::MeanCurvature
            | Quantity::K1
            | Quantity::K2
            | Quantity::MeanCurvatureNormal => "1/length",
            Quantity::GaussianCurvature => "1/length^2",
            Quantity::MixedArea => "length^2",
            Quantity::IntegratedMeanCurvature | Quantity::IntegratedMeanCurvatureNormal => "length",
            Quantity::AngleDefect => "rad",
            Quantity::Normals | Quantity::PrincipalDirection1 | Quantity::PrincipalDirection2 => {
                "1"
            }
            Quantity::VertexFlags => "bitmask",
            Quantity::VertexStatus => "name",
        }
    }

    /// The value at *welded* vertex `w`. NaN components mean undefined.
    #[inline]
    pub fn value(self, analysis: &CurvatureAnalysis, w: usize) -> Value {
        let r = &analysis.vertices;
        match self {
            Quantity::MeanCurvature => Value::Scalar(r.mean_curvatures[w]),
            Quantity::GaussianCurvature => Value::Scalar(r.gaussian_curvatures[w]),
            Quantity::K1 => Value::Scalar(r.k1[w]),
            Quantity::K2 => Value::Scalar(r.k2[w]),
            Quantity::Normals => Value::Vector(r.normals[w]),
            Quantity::PrincipalDirection1 => Value::Vector(r.principal_directions_1[w]),
            Quantity::PrincipalDirection2 => Value::Vector(r.principal_directions_2[w]),
            Quantity::MeanCurvatureNormal => Value::Vector(r.mean_curvature_normals[w]),
            Quantity::MixedArea => Value::Scalar(r.areas[w]),
            Quantity::VertexStatus => Value::Name(r.status[w].primary_name()),
            Quantity::AngleDefect => Value::Scalar(r.angle_defects[w]),
            Quantity::IntegratedMeanCurvature => Value::Scalar(r.mean_curvatures[w] * r.areas[w]),
            Quantity::IntegratedMeanCurvatureNormal => {
                Value::Vector(scale(&r.mean_curvature_normals[w], r.areas[w]))
            }
            Quantity::VertexFlags => Value::Bits(r.status[w].bits()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_lists_parse() {
        for q in Quantity::ALL {
            assert_eq!(Quantity::from_name(q.name()), Some(q));
        }
        assert_eq!(
            Quantity::parse_list("k1, k2,k1").unwrap(),
            vec![Quantity::K1, Quantity::K2, Quantity::VertexStatus]
        );
        let err = Quantity::parse_list("k3").unwrap_err();
        assert!(err.contains("'k3'") && err.contains("mean_curvature"));
        assert!(Quantity::parse_list(" , ").is_err());
    }
}

//! The typed options of the mesh tasks, shared by the front ends: each has one [`Default`] (the
//! documented defaults) and one `validate` (the ranges), which the service's query parser and
//! the CLI's flags both fill and call. The field tasks' options are in [`super::field`].

use crate::engine::estimators::{EstimatorParams, JET_DEGREES, MAX_RADIUS};
use crate::engine::geometry::AreaKind;
use crate::engine::mesh::WeldMode;
use crate::engine::smoothing::SmoothParams;
use crate::formats::gltf::{Colormap, PlotMaterial};
use crate::formats::{MeshFormat, Quantity};
use crate::pipeline::Rejection;

/// Options of one curvature job; [`Default`] gives the documented defaults (the default
/// quantities; the plot by mean curvature, over the 2nd to 98th percentile made symmetric
/// about 0 for a signed quantity, in the quantity's map, on the unlit plot material with the
/// original materials as a variant; exact welding; mixed areas).
#[derive(Debug, Clone)]
pub struct CurvatureJobParams {
    pub quantities: Vec<Quantity>,
    /// The client named `quantities` (`?quantities=`): a complex in R^n must then have each of
    /// them, and only they come back; otherwise the defaults it has are returned.
    pub quantities_given: bool,
    pub color_by: Quantity,
    /// The values at the colormap's first and last colour, as given (`lo > hi` reverses the
    /// map); `None`: [`crate::formats::gltf::plot_range`] of the plotted values.
    pub color_range: Option<(f64, f64)>,
    /// `None`: by the quantity ([`Colormap::for_quantity`]).
    pub colormap: Option<Colormap>,
    pub plot_material: PlotMaterial,
    pub weld: WeldMode,
    pub area: AreaKind,
    /// `?estimator=`, `?radius=`, `?jet_degree=` (default: the paper's operator).
    pub estimator: EstimatorParams,
}

impl Default for CurvatureJobParams {
    fn default() -> Self {
        Self {
            quantities: Quantity::DEFAULT.to_vec(),
            quantities_given: false,
            color_by: Quantity::MeanCurvature,
            color_range: None,
            colormap: None,
            plot_material: PlotMaterial::default(),
            weld: WeldMode::default(),
            area: AreaKind::default(),
            estimator: EstimatorParams::default(),
        }
    }
}

impl CurvatureJobParams {
    /// Checks the estimator's options: `radius` finite, from 0 to [`MAX_RADIUS`] (units of the
    /// mean edge length), and only for an estimator that takes one (not `meyer`); `jet_degree`
    /// from 2 to 4 and only with `jet`. The rejection names the parameter and the range.
    pub fn validate(&self) -> Result<(), Rejection> {
        let e = &self.estimator;
        if let Some(radius) = e.radius {
            if !e.estimator.takes_radius() {
                return Err(Rejection::invalid_parameter(
                    "radius",
                    format!(
                        "radius applies to the estimators rusinkiewicz, jet and icc; \
                         {} is the one-ring operator",
                        e.estimator
                    ),
                ));
            }
            if !(radius.is_finite() && (0.0..=MAX_RADIUS).contains(&radius)) {
                return Err(radius_rejection(&radius.to_string()));
            }
        }
        if let Some(degree) = e.jet_degree {
            if e.estimator != crate::engine::estimators::Estimator::Jet {
                return Err(Rejection::invalid_parameter(
                    "jet_degree",
                    format!(
                        "jet_degree applies to the estimator jet, not {}",
                        e.estimator
                    ),
                ));
            }
            if !JET_DEGREES.contains(&degree) {
                return Err(jet_degree_rejection(&degree.to_string()));
            }
        }
        Ok(())
    }
}

/// The rejection of a `radius` outside 0 to [`MAX_RADIUS`].
pub fn radius_rejection(value: &str) -> Rejection {
    Rejection::invalid_parameter(
        "radius",
        format!(
            "expected a number from 0 to {MAX_RADIUS} (units of the mean edge length), got '{value}'"
        ),
    )
    .with("minimum", 0.0)
    .with("maximum", MAX_RADIUS)
}

/// The rejection of a `jet_degree` that is not an integer from 2 to 4.
pub fn jet_degree_rejection(value: &str) -> Rejection {
    Rejection::invalid_parameter(
        "jet_degree",
        format!(
            "expected an integer from {} to {}, got '{value}'",
            JET_DEGREES.start(),
            JET_DEGREES.end()
        ),
    )
    .with("minimum", JET_DEGREES.start())
    .with("maximum", JET_DEGREES.end())
}

/// Parses `jet_degree` (`?jet_degree=`, `--jet-degree`): an integer; its range is
/// [`CurvatureJobParams::validate`]'s.
pub fn parse_jet_degree(value: &str) -> Result<u8, Rejection> {
    value
        .trim()
        .parse::<u8>()
        .map_err(|_| jet_degree_rejection(value))
}

/// Parses a colour range, `lo,hi`: two finite numbers, in either order (`hi,lo` reverses the
/// map) or equal (every defined vertex the middle colour); the one parser of `?color_range=`
/// and `--color-range`.
pub fn parse_color_range(value: &str) -> Result<(f64, f64), String> {
    let parsed = value.split_once(',').and_then(|(lo, hi)| {
        Some((
            lo.trim().parse::<f64>().ok()?,
            hi.trim().parse::<f64>().ok()?,
        ))
    });
    match parsed {
        Some((lo, hi)) if lo.is_finite() && hi.is_finite() => Ok((lo, hi)),
        _ => Err(format!(
            "expected two finite numbers 'lo,hi', got '{value}'"
        )),
    }
}

/// The most steps one smoothing job may take (mesh or field).
pub const MAX_SMOOTH_STEPS: u32 = 1000;

/// Options of one smoothing job: the engine's [`SmoothParams`] (their defaults are the
/// documented ones) and the welding. Front ends fill them from a query or flags, then call
/// [`SmoothJobParams::validate`].
#[derive(Debug, Clone)]
pub struct SmoothJobParams {
    pub smooth: SmoothParams,
    pub weld: WeldMode,
    /// The upload's format (set once it is known), which decides the representations offered.
    pub input_format: MeshFormat,
}

impl Default for SmoothJobParams {
    fn default() -> Self {
        Self {
            smooth: SmoothParams::default(),
            weld: WeldMode::Exact,
            input_format: MeshFormat::Glb,
        }
    }
}

impl SmoothJobParams {
    /// Checks the ranges: `steps` from 1 to [`MAX_SMOOTH_STEPS`], the rest by the engine's
    /// [`SmoothParams::validate`]. The rejection names the parameter (`parameter` member).
    pub fn validate(&self) -> Result<(), Rejection> {
        check_steps(self.smooth.steps as usize)?;
        self.smooth
            .validate()
            .map_err(|e| Rejection::invalid_parameter(e.name, e.to_string()))
    }
}

/// `steps` of a smoothing flow, mesh or field: 1 to [`MAX_SMOOTH_STEPS`].
pub fn check_steps(steps: usize) -> Result<(), Rejection> {
    if (1..=MAX_SMOOTH_STEPS as usize).contains(&steps) {
        Ok(())
    } else {
        Err(steps_rejection(&steps.to_string()))
    }
}

/// The rejection of a `steps` value that is not an integer from 1 to [`MAX_SMOOTH_STEPS`].
pub fn steps_rejection(value: &str) -> Rejection {
    Rejection::invalid_parameter(
        "steps",
        format!("expected an integer from 1 to {MAX_SMOOTH_STEPS}, got '{value}'"),
    )
    .with("limit", MAX_SMOOTH_STEPS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::estimators::Estimator;

    #[test]
    fn estimator_options_are_checked() {
        let with = |estimator, radius, jet_degree| CurvatureJobParams {
            estimator: EstimatorParams {
                estimator,
                radius,
                jet_degree,
            },
            ..Default::default()
        };
        assert!(CurvatureJobParams::default().validate().is_ok());
        for ok in [
            with(Estimator::Icc, Some(0.0), None),
            with(Estimator::Jet, Some(16.0), Some(4)),
            with(Estimator::Rusinkiewicz, None, None),
        ] {
            assert!(ok.validate().is_ok(), "{:?}", ok.estimator);
        }
        for (bad, parameter, detail) in [
            (
                with(Estimator::Icc, Some(-1.0), None),
                "radius",
                "from 0 to 16",
            ),
            (
                with(Estimator::Icc, Some(16.5), None),
                "radius",
                "got '16.5'",
            ),
            (
                with(Estimator::Meyer, Some(1.0), None),
                "radius",
                "one-ring",
            ),
            (
                with(Estimator::Jet, None, Some(5)),
                "jet_degree",
                "from 2 to 4, got '5'",
            ),
            (with(Estimator::Icc, None, Some(2)), "jet_degree", "not icc"),
        ] {
            let r = bad.validate().unwrap_err();
            assert_eq!(r.members["parameter"], parameter, "{}", r.detail);
            assert!(r.detail.contains(detail), "{}", r.detail);
        }
        assert_eq!(parse_jet_degree("3").unwrap(), 3);
        assert!(
            parse_jet_degree("2.5")
                .unwrap_err()
                .detail
                .contains("got '2.5'")
        );
    }

    #[test]
    fn color_ranges_in_either_order_are_accepted() {
        for (text, range) in [
            ("-1,1", (-1.0, 1.0)),
            (" 2 , -0.5 ", (2.0, -0.5)),
            ("1e-3,1e-3", (1e-3, 1e-3)),
        ] {
            assert_eq!(parse_color_range(text), Ok(range), "{text}");
        }
        for text in ["1", "a,b", "inf,1", "1,NaN", "1,2,3", ""] {
            assert_eq!(
                parse_color_range(text),
                Err(format!("expected two finite numbers 'lo,hi', got '{text}'")),
                "{text}"
            );
        }
    }
}

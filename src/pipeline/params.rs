//! The typed options of the mesh tasks, shared by the front ends: each has one [`Default`] (the
//! documented defaults) and one `validate` (the ranges), which the service's query parser and
//! the CLI's flags both fill and call. The field tasks' options are in [`super::field`].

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
        }
    }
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

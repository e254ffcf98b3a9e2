//! The query of `POST /v1/curvature`.

use super::values::{parse_option, unknown_parameter};
use crate::formats::Quantity;
use crate::pipeline::CurvatureJobParams;
use crate::pipeline::params::{parse_color_range, parse_jet_degree, radius_rejection};
use crate::service::problem::Problem;

/// The parameters of the route, for the 400 of an unknown one.
const KEYS: &str = "format, quantities, color_by, color_range, colormap, plot_material, weld, area, \
                    estimator, radius, jet_degree";

/// Whether `?color_by=` may name `q`: a scalar quantity, not the status.
fn colourable(q: Quantity) -> bool {
    q.components() == 1 && q != Quantity::VertexStatus
}

/// Parses the curvature query parameters (everything but `format`) and checks their ranges
/// ([`CurvatureJobParams::validate`]).
pub fn job_params(query: &[(String, String)]) -> Result<CurvatureJobParams, Problem> {
    let mut params = CurvatureJobParams::default();
    for (key, value) in query {
        match key.as_str() {
            "format" => {}
            "quantities" => {
                params.quantities = Quantity::parse_list(value)
                    .map_err(|e| Problem::invalid_parameter("quantities", e))?;
                params.quantities_given = true;
            }
            "color_by" => {
                let q = Quantity::from_name(value.trim())
                    .filter(|&q| colourable(q))
                    .ok_or_else(|| {
                        let valid: Vec<&str> = Quantity::ALL
                            .iter()
                            .filter(|&&q| colourable(q))
                            .map(|q| q.name())
                            .collect();
                        Problem::invalid_parameter(
                            "color_by",
                            format!(
                                "'{value}' is not a scalar quantity; valid: {}",
                                valid.join(", ")
                            ),
                        )
                    })?;
                params.color_by = q;
            }
            "color_range" => {
                params.color_range =
                    Some(parse_color_range(value).map_err(|e| Problem::invalid_parameter(key, e))?)
            }
            "colormap" => params.colormap = Some(parse_option(key, value)?),
            "plot_material" => params.plot_material = parse_option(key, value)?,
            "weld" => params.weld = parse_option(key, value)?,
            "area" => params.area = parse_option(key, value)?,
            "estimator" => params.estimator.estimator = parse_option(key, value)?,
            "radius" => {
                params.estimator.radius = Some(
                    value
                        .trim()
                        .parse::<f64>()
                        .map_err(|_| radius_rejection(value))?,
                )
            }
            "jet_degree" => params.estimator.jet_degree = Some(parse_jet_degree(value)?),
            other => return Err(unknown_parameter(other, KEYS)),
        }
    }
    params.validate()?;
    Ok(params)
}

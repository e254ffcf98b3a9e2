//! The queries of `POST /v1/fields/curvature` and `POST /v1/fields/smooth`.

use super::values::{parse_bool, parse_f64, parse_option, parse_steps, unknown_parameter};
use crate::engine::nd::{EdgeThreshold, FlowMethod, FlowParams, OperatorUpdate, ValueScale};
use crate::pipeline::field::{FieldCurvatureJobParams, FieldInputParams, FieldSmoothJobParams};
use crate::service::problem::Problem;

/// Parameters shared by both field routes; `Ok(false)` if `key` is not one of them.
fn field_input_param(
    key: &str,
    value: &str,
    input: &mut FieldInputParams,
) -> Result<bool, Problem> {
    match key {
        "format" => {}
        "layout" => input.layout = parse_option(key, value)?,
        "spacing" => {
            input.grid.spacing = parse_f64(key, value)?;
        }
        "value_scale" => {
            input.grid.value_scale = if value == "auto" {
                ValueScale::default()
            } else {
                ValueScale::Fixed(parse_f64(key, value)?)
            }
        }
        "value_range" => {
            input.grid.value_scale = ValueScale::Range {
                spacings: parse_f64(key, value)?,
            }
        }
        _ => return Ok(false),
    }
    Ok(true)
}

/// The parameters of both routes ([`field_input_param`]), then of smoothing alone, for the 400
/// of an unknown one.
const INPUT_KEYS: &str = "format, layout, spacing, value_scale, value_range";
const SMOOTH_KEYS: &str = "method, steps, time_step, edge_threshold, edge_threshold_absolute, \
                           edge_stopping, edge_indicator, rebuild_operator";

/// The options of `POST /v1/fields/curvature`.
pub fn field_curvature_params(
    query: &[(String, String)],
) -> Result<FieldCurvatureJobParams, Problem> {
    let mut params = FieldCurvatureJobParams::default();
    for (key, value) in query {
        if field_input_param(key, value, &mut params.input)? {
            continue;
        }
        match key.as_str() {
            "area" => params.ring.area = parse_option(key, value)?,
            other => {
                return Err(unknown_parameter(other, &format!("{INPUT_KEYS}, area")));
            }
        }
    }
    params.validate()?;
    Ok(params)
}

/// The options of `POST /v1/fields/smooth` (defaults from [`FlowParams::for_method`]).
pub fn field_smooth_params(query: &[(String, String)]) -> Result<FieldSmoothJobParams, Problem> {
    let method = match query
        .iter()
        .find(|(k, _)| k == "method")
        .map(|(_, v)| v.as_str())
    {
        None => FlowMethod::default(),
        Some(name) => parse_option("method", name)?,
    };
    let mut params = FieldSmoothJobParams {
        input: FieldInputParams::default(),
        flow: FlowParams::for_method(method),
    };
    let flow = &mut params.flow;
    for (key, value) in query {
        if field_input_param(key, value, &mut params.input)? {
            continue;
        }
        match key.as_str() {
            "method" => {}
            "steps" => flow.steps = parse_steps(value)? as usize,
            "time_step" => flow.time_step = parse_f64(key, value)?,
            "edge_threshold" => {
                flow.edge_stopping.threshold = EdgeThreshold::Relative(parse_f64(key, value)?)
            }
            "edge_threshold_absolute" => {
                flow.edge_stopping.threshold = EdgeThreshold::Absolute(parse_f64(key, value)?)
            }
            "edge_stopping" => flow.edge_stopping.function = parse_option(key, value)?,
            "edge_indicator" => flow.edge_stopping.indicator = parse_option(key, value)?,
            "rebuild_operator" => {
                flow.operator = if parse_bool(key, value)? {
                    OperatorUpdate::EveryStep
                } else {
                    OperatorUpdate::Fixed
                }
            }
            other => {
                return Err(unknown_parameter(
                    other,
                    &format!("{INPUT_KEYS}, {SMOOTH_KEYS}"),
                ));
            }
        }
    }
    params.validate()?;
    Ok(params)
}

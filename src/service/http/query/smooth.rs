//! The query of `POST /v1/smooth`.

use super::values::{parse_bool, parse_f64, parse_option, parse_steps, unknown_parameter};
use crate::pipeline::smooth::SmoothJobParams;
use crate::service::problem::Problem;

/// The parameters of the route, for the 400 of an unknown one.
const KEYS: &str = "format, method, steps, time_step, threshold, min_weight, mollify, \
                    mollifier, estimator, rebuild_operator, preserve_volume, fix_boundary, \
                    straighten_features, solver, weld";

/// The options of a smoothing request (`/v1/smooth`): typed by the options' own `FromStr`,
/// defaults from [`SmoothJobParams::default`], ranges checked by [`SmoothJobParams::validate`].
pub fn smooth_params(query: &[(String, String)]) -> Result<SmoothJobParams, Problem> {
    let mut params = SmoothJobParams::default();
    let p = &mut params.smooth;
    for (key, value) in query {
        match key.as_str() {
            "format" => {}
            "method" => p.method = parse_option(key, value)?,
            "steps" => p.steps = parse_steps(value)?,
            "time_step" => p.time_step = parse_f64(key, value)?,
            "threshold" => p.weights.threshold = parse_f64(key, value)?,
            "min_weight" => p.weights.min_weight = parse_f64(key, value)?,
            "mollify" => p.weights.mollify = parse_f64(key, value)?,
            "mollifier" => p.weights.mollifier = parse_option(key, value)?,
            "estimator" => p.weights.estimator = parse_option(key, value)?,
            "rebuild_operator" => p.rebuild_operator = parse_bool(key, value)?,
            "preserve_volume" => p.preserve_volume = parse_bool(key, value)?,
            "fix_boundary" => p.fix_boundary = parse_bool(key, value)?,
            "straighten_features" => p.straighten_features = parse_bool(key, value)?,
            "solver" => p.solver = parse_option(key, value)?,
            "weld" => params.weld = parse_option(key, value)?,
            other => return Err(unknown_parameter(other, KEYS)),
        }
    }
    params.validate()?;
    Ok(params)
}

//! The query of `POST /v1/operators`.

use super::values::{parse_option, unknown_parameter};
use crate::pipeline::operators::OperatorsJobParams;
use crate::service::problem::Problem;

/// The parameters of the route, for the 400 of an unknown one.
const KEYS: &str = "format, matrix, area, weld";

/// Parses the operators query (everything but `format`); defaults from
/// [`OperatorsJobParams::default`].
pub fn operator_params(query: &[(String, String)]) -> Result<OperatorsJobParams, Problem> {
    let mut params = OperatorsJobParams::default();
    for (key, value) in query {
        match key.as_str() {
            "format" => {}
            "matrix" => params.matrix = parse_option(key, value)?,
            "area" => params.area = parse_option(key, value)?,
            "weld" => params.weld = parse_option(key, value)?,
            other => return Err(unknown_parameter(other, KEYS)),
        }
    }
    Ok(params)
}

//! What every query parser shares: the query string's pairs, and one parser per kind of value
//! (booleans, finite numbers, step counts, named options), each a 400 naming the parameter.

use std::collections::HashSet;
use std::str::FromStr;

use axum::extract::Query;
use axum::http::Uri;

use crate::pipeline::smooth::{MAX_SMOOTH_STEPS, steps_rejection};
use crate::service::problem::Problem;

/// The query string's parameters in order, each at most once. A repeated parameter is a 400
/// naming it: which of two values was meant cannot be known, and taking the last one hid the
/// other.
pub fn query_parameters(uri: &Uri) -> Result<Vec<(String, String)>, Problem> {
    let Query(query) = Query::<Vec<(String, String)>>::try_from_uri(uri)
        .map_err(|e| Problem::invalid_parameter("query", e.body_text()))?;
    let mut seen = HashSet::with_capacity(query.len());
    if let Some((key, _)) = query.iter().find(|(k, _)| !seen.insert(k.as_str())) {
        let count = query.iter().filter(|(k, _)| k == key).count();
        return Err(Problem::invalid_parameter(
            key,
            format!("query parameter '{key}' is given {count} times; give it once"),
        ));
    }
    Ok(query)
}

/// How every boolean query parameter is spelt (one parser for all of them).
pub const BOOLEAN_SPELLINGS: &str = "true or false (any case), 1 or 0";

/// A boolean query parameter: exactly `true` / `false` (any case) or `1` / `0`
/// ([`BOOLEAN_SPELLINGS`]); anything else is a 400 naming `key`.
pub(super) fn parse_bool(key: &str, value: &str) -> Result<bool, Problem> {
    if value.eq_ignore_ascii_case("true") || value == "1" {
        Ok(true)
    } else if value.eq_ignore_ascii_case("false") || value == "0" {
        Ok(false)
    } else {
        Err(Problem::invalid_parameter(
            key,
            format!("expected a boolean, {BOOLEAN_SPELLINGS}, got '{value}'"),
        ))
    }
}

/// The 400 of a parameter the route does not know, listing the ones it does (`valid`).
pub(super) fn unknown_parameter(key: &str, valid: &str) -> Problem {
    Problem::invalid_parameter(
        key,
        format!("unknown query parameter '{key}'; valid: {valid}"),
    )
}

/// An option by its type's own names (`FromStr`), a 400 naming `key` otherwise.
pub(super) fn parse_option<T: FromStr<Err = String>>(key: &str, value: &str) -> Result<T, Problem> {
    value
        .parse()
        .map_err(|e: String| Problem::invalid_parameter(key, e))
}

/// A finite number; its range is the options' `validate`'s to check.
pub(super) fn parse_f64(key: &str, value: &str) -> Result<f64, Problem> {
    match value.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(Problem::invalid_parameter(
            key,
            format!("expected a finite number, got '{value}'"),
        )),
    }
}

/// `steps` of a smoothing flow (mesh or field): an integer from 1 to [`MAX_SMOOTH_STEPS`].
pub(super) fn parse_steps(value: &str) -> Result<u32, Problem> {
    match value.trim().parse::<u32>() {
        Ok(n) if (1..=MAX_SMOOTH_STEPS).contains(&n) => Ok(n),
        _ => Err(steps_rejection(value).into()),
    }
}

#[cfg(test)]
mod tests {
    use axum::http::StatusCode;

    use super::*;

    #[test]
    fn booleans_have_one_spelling() {
        for (v, b) in [("true", true), ("TRUE", true), ("True", true), ("1", true)] {
            assert_eq!(parse_bool("p", v), Ok(b), "{v}");
        }
        for (v, b) in [("false", false), ("FALSE", false), ("0", false)] {
            assert_eq!(parse_bool("p", v), Ok(b), "{v}");
        }
        for v in ["yes", "no", "on", "", " true", "01", "t"] {
            let p = parse_bool("fix_boundary", v).unwrap_err();
            assert_eq!(p.body()["parameter"], "fix_boundary", "{v}");
            assert!(p.detail.contains(BOOLEAN_SPELLINGS), "{v}: {}", p.detail);
        }
    }

    #[test]
    fn repeated_query_parameters_are_named() {
        let uri = |s: &str| s.parse::<Uri>().unwrap();
        let p = query_parameters(&uri("/v1/smooth?steps=1&method=implicit&steps=7")).unwrap_err();
        assert_eq!(p.status, StatusCode::BAD_REQUEST);
        assert_eq!(p.body()["parameter"], "steps");
        assert!(p.detail.contains("2 times"), "{}", p.detail);
        assert_eq!(
            query_parameters(&uri("/v1/smooth?steps=1&method=implicit")).unwrap(),
            [
                ("steps".to_string(), "1".to_string()),
                ("method".to_string(), "implicit".to_string())
            ]
        );
        assert!(query_parameters(&uri("/v1/smooth")).unwrap().is_empty());
    }
}

//! The HTTP layer's side of a durable job store: the [`JobCodec`] that parses a recorded job's
//! parameters with its route's own parser and renders its result as the recorded `Accept`
//! asks (a stored result is served by [`super::answer`]).

use axum::http::{HeaderMap, header};

use super::answer::{header_value, is_complex, job_representation, render_result};
use crate::pipeline::field::FieldFormat;
use crate::pipeline::{Output, Task};
use crate::service::http::content_type::format_from_name;
use crate::service::http::query::{
    field_curvature_params, field_smooth_params, job_params, operator_params, smooth_params,
};
use crate::service::jobs::store::{StoredParams, StoredResult};
use crate::service::jobs::{JobCodec, JobKind, RenderedResult};
use crate::service::problem::Problem;

/// The codec `service::run` gives the job manager.
pub fn job_codec() -> JobCodec {
    JobCodec {
        parse: parse_recorded,
        render: render_recorded,
    }
}

/// The task a job of `kind` was parsed into from `params` (the same parser as its `POST`),
/// with the upload's format set as the route set it.
fn parse_recorded(kind: JobKind, params: &StoredParams) -> Result<Task, Problem> {
    let query = &params.query;
    let unknown = || Problem::internal(format!("unknown recorded format '{}'", params.format));
    let field_format = || {
        [FieldFormat::Png, FieldFormat::Npy, FieldFormat::Json]
            .into_iter()
            .find(|f| f.name() == params.format)
            .ok_or_else(unknown)
    };
    Ok(match kind {
        JobKind::Curvature => Task::Curvature(job_params(query)?),
        JobKind::Operators => Task::Operators(operator_params(query)?),
        JobKind::Smooth => {
            let mut p = smooth_params(query)?;
            p.input_format = format_from_name(&params.format).ok_or_else(unknown)?;
            Task::Smooth(p)
        }
        JobKind::FieldCurvature => {
            let mut p = field_curvature_params(query)?;
            p.input.format = field_format()?;
            Task::FieldCurvature(p)
        }
        JobKind::FieldSmooth => {
            let mut p = field_smooth_params(query)?;
            p.input.format = field_format()?;
            Task::FieldSmooth(p)
        }
    })
}

/// `output` rendered as a `POST` with `accept` would have had it, to store.
fn render_recorded(
    accept: Option<&str>,
    params: &Task,
    output: &Output,
) -> Result<RenderedResult, Problem> {
    let mut asked = HeaderMap::new();
    if let Some(accept) = accept {
        asked.insert(header::ACCEPT, header_value(accept));
    }
    let representation = job_representation(&asked, params, Some(output))?;
    let (bytes, headers) = render_result(output, params, representation)?;
    let headers = headers
        .iter()
        .map(|(name, value)| {
            let value = value.to_str().unwrap_or_default();
            (name.as_str().to_string(), value.to_string())
        })
        .collect();
    Ok(RenderedResult {
        description: StoredResult {
            representation: format!("{representation:?}"),
            complex: is_complex(params, output),
            headers,
            len: bytes.len() as u64,
        },
        bytes: bytes.into(),
    })
}

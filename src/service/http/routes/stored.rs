//! The HTTP layer's side of a durable job store: the [`JobCodec`] that parses a recorded job's
//! parameters with its route's own parser and renders its result as the recorded `Accept`
//! asks, and the streaming of a stored result.

use axum::body::{Body, Bytes};
use axum::http::{HeaderMap, HeaderName, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

use super::answer::{
    header_value, insert_result_location, is_complex, job_representation, job_representation_of,
    render_result,
};
use crate::pipeline::field::FieldFormat;
use crate::pipeline::{Output, Task};
use crate::service::http::content_type::format_from_name;
use crate::service::http::query::{
    field_curvature_params, field_smooth_params, job_params, smooth_params,
};
use crate::service::http::state::AppState;
use crate::service::jobs::store::{ResultBody, StoredParams, StoredResult};
use crate::service::jobs::{JobCodec, JobKind, JobSnapshot, RenderedResult};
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
        bytes,
    })
}

/// A stored result streamed from the store, when `Accept` asks for the representation it was
/// stored in (a `POST`'s `Accept`); another representation needs the engine result, which a
/// restart does not keep: 406 naming the stored one.
pub(super) async fn serve_stored(
    state: &AppState,
    snapshot: &JobSnapshot,
    stored: StoredResult,
    headers: &HeaderMap,
) -> Response {
    let asked = match job_representation_of(headers, &snapshot.params, Some(stored.complex)) {
        Ok(r) => r,
        Err(p) => return p.into_response(),
    };
    let media_type = stored
        .headers
        .iter()
        .find(|(name, _)| name == header::CONTENT_TYPE.as_str())
        .map_or("", |(_, value)| value.as_str());
    if format!("{asked:?}") != stored.representation {
        return Problem::new(
            StatusCode::NOT_ACCEPTABLE,
            "not-acceptable",
            "Not acceptable",
            format!(
                "job {} was recovered after a restart and its result is kept as {media_type} \
                 only; ask for it with Accept: {media_type}",
                snapshot.id
            ),
        )
        .with("supported", [media_type])
        .into_response();
    }
    let body = match state.jobs.stored_result(&snapshot.id).await {
        Ok(Some(ResultBody::Bytes(bytes))) => Body::from(bytes),
        Ok(Some(ResultBody::File(file))) => Body::from_stream(file_chunks(file)),
        Ok(None) => return Problem::internal("the job has no stored result").into_response(),
        Err(p) => return p.into_response(),
    };
    let mut response = (StatusCode::OK, body).into_response();
    let h = response.headers_mut();
    for (name, value) in &stored.headers {
        if let (Ok(name), Ok(value)) = (
            HeaderName::try_from(name.as_str()),
            HeaderValue::from_str(value),
        ) {
            h.insert(name, value);
        }
    }
    h.insert(header::CONTENT_LENGTH, HeaderValue::from(stored.len));
    insert_result_location(h, &snapshot.id);
    response
}

/// The bytes of `file` as a stream of 64 KiB chunks, read on a blocking thread (a few chunks
/// ahead of the client at most), so a result of any size streams in bounded memory.
fn file_chunks(mut file: std::fs::File) -> Chunks {
    let (tx, rx) = tokio::sync::mpsc::channel(4);
    tokio::task::spawn_blocking(move || {
        use std::io::Read as _;
        loop {
            let mut chunk = vec![0; 1 << 16];
            let read = match file.read(&mut chunk) {
                Ok(0) => return,
                Ok(n) => n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    let _ = tx.blocking_send(Err(e));
                    return;
                }
            };
            chunk.truncate(read);
            if tx.blocking_send(Ok(Bytes::from(chunk))).is_err() {
                return; // the client went away
            }
        }
    });
    Chunks(rx)
}

/// A receiver of file chunks as a `Stream` (what `Body::from_stream` takes).
struct Chunks(tokio::sync::mpsc::Receiver<std::io::Result<Bytes>>);

impl futures_core::Stream for Chunks {
    type Item = std::io::Result<Bytes>;

    fn poll_next(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Option<Self::Item>> {
        self.0.poll_recv(cx)
    }
}

//! Answering with a job: its 202 (`Location`, `Retry-After`), its result as `Accept` asks, or
//! the problem that says why there is none.

use std::sync::Arc;

use axum::Json;
use axum::body::{Body, Bytes};
use axum::http::{HeaderMap, HeaderName, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

use crate::formats::MeshFormat;
use crate::formats::gltf::PlotStyle;
use crate::formats::gltf::plot::range_text;
use crate::pipeline::{Output, Representation, Task, plot_style, render, render_into};
use crate::service::http::dto::JobView;
use crate::service::http::negotiate::{
    choose_complex_representation, choose_field_representation, choose_operator_representation,
    choose_representation, choose_smooth_representation,
};
use crate::service::http::result_stream::{ResultWriter, Start};
use crate::service::http::state::AppState;
use crate::service::jobs::store::{ResultBody, StoredResult};
use crate::service::jobs::{ExpiryReason, JobSnapshot, JobStatus, Lookup, SHUTDOWN_RETRY_AFTER_S};
use crate::service::problem::Problem;

pub(super) fn job_location(id: &str) -> String {
    format!("/v1/jobs/{id}")
}

/// The legend of a curvature plot (a GLB result), as response headers: the colormap's name,
/// the range `lo,hi` (absent when no vertex has a defined value), the quantity's wire name and
/// its units (`length` is the mesh's coordinate unit). The same as the GLB's
/// `asset.extras.beltrami_plot`.
pub(crate) const PLOT_HEADERS: [&str; 4] = [
    "beltrami-plot-colormap",
    "beltrami-plot-range",
    "beltrami-plot-quantity",
    "beltrami-plot-units",
];

/// The images of a glTF upload that were not uploaded, on a GLB result (each is a 1 x 1 white
/// PNG there; the GLB lists them in `asset.extras.beltrami_missing_images`).
pub(crate) const MISSING_IMAGES_HEADER: &str = "beltrami-missing-images";

/// `uris` as a structured-field list of strings (RFC 8941): each quoted, `"` and `\`
/// escaped, bytes outside printable ASCII percent-encoded (URIs are ASCII as glTF requires
/// them; this keeps any other header-safe).
fn missing_images_value(uris: &[String]) -> HeaderValue {
    let items: Vec<String> = uris
        .iter()
        .map(|uri| {
            let mut item = String::from("\"");
            for b in uri.bytes() {
                match b {
                    b'"' | b'\\' => {
                        item.push('\\');
                        item.push(b as char);
                    }
                    0x20..=0x7e => item.push(b as char),
                    _ => item.push_str(&format!("%{b:02X}")),
                }
            }
            item.push('"');
            item
        })
        .collect();
    header_value(&items.join(", "))
}

/// Adds the [`PLOT_HEADERS`] of `style`'s legend to `h`.
fn insert_plot_headers(h: &mut HeaderMap, style: &PlotStyle) {
    let Some(legend) = style.legend else {
        return;
    };
    let [colormap, range, quantity, units] = PLOT_HEADERS;
    h.insert(colormap, HeaderValue::from_static(style.colormap.name()));
    if let Some(r) = legend.range {
        h.insert(range, header_value(&range_text(r)));
    }
    h.insert(quantity, HeaderValue::from_static(legend.quantity.name()));
    h.insert(units, HeaderValue::from_static(legend.quantity.units()));
}

pub(super) fn header_value(s: &str) -> HeaderValue {
    HeaderValue::from_str(s).unwrap_or_else(|_| HeaderValue::from_static("invalid"))
}

/// A job by id, or the problem of one that expired (410) or never was (404).
pub(super) fn found<T>(lookup: Lookup<T>, id: &str) -> Result<T, Problem> {
    match lookup {
        Lookup::Found(t) => Ok(t),
        Lookup::Expired(reason) => Err(gone(id, reason)),
        Lookup::NotFound => Err(unknown(id)),
    }
}

/// The 410 of an expired job, with `reason` (`retention`, `sync-retention` or
/// `memory-budget`) and a detail that says which happened.
fn gone(id: &str, reason: ExpiryReason) -> Problem {
    let (slug, detail) = match reason {
        ExpiryReason::Retention => (
            "retention",
            format!("job {id} finished and its result was removed after the retention time"),
        ),
        ExpiryReason::MemoryBudget => (
            "memory-budget",
            format!(
                "job {id} finished and its result was removed before its retention time, \
                 oldest first, to keep the stored results under the result memory budget \
                 (--result-memory-bytes): fetch results sooner or raise the budget"
            ),
        ),
        ExpiryReason::SyncRetention => (
            "sync-retention",
            format!(
                "job {id} was answered with its result (200) and the result was kept for \
                 --sync-result-retention-s only; ask for a job (Prefer: respond-async) to keep \
                 a result for the retention time"
            ),
        ),
    };
    Problem::new(StatusCode::GONE, "job-expired", "Job expired", detail).with("reason", slug)
}

fn unknown(id: &str) -> Problem {
    Problem::not_found(format!("there is no job {id}"))
}

/// Renders a finished job's result as `Accept` asks (negotiated again with the result known:
/// a JSON body on a mesh route may turn out to be a complex in R^n), or the problem that
/// explains why there is none.
pub(super) async fn result_response(
    state: &AppState,
    snapshot: JobSnapshot,
    headers: &HeaderMap,
) -> Response {
    match snapshot.status {
        JobStatus::Queued | JobStatus::Running => Problem::new(
            StatusCode::CONFLICT,
            "result-not-ready",
            "Result not ready",
            format!(
                "job {} is {}; poll {} until it finishes",
                snapshot.id,
                status_name(snapshot.status),
                job_location(&snapshot.id)
            ),
        )
        .retry_after(1)
        .into_response(),
        JobStatus::Failed => snapshot
            .error
            .unwrap_or_else(|| Problem::internal("the job failed"))
            .into_response(),
        JobStatus::Cancelled => {
            if state.jobs.is_draining() {
                Problem::new(
                    StatusCode::SERVICE_UNAVAILABLE,
                    "shutting-down",
                    "Shutting down",
                    format!(
                        "job {} was cancelled because the server is shutting down",
                        snapshot.id
                    ),
                )
                .retry_after(SHUTDOWN_RETRY_AFTER_S)
                .into_response()
            } else {
                Problem::new(
                    StatusCode::CONFLICT,
                    "job-cancelled",
                    "Job cancelled",
                    format!("job {} was cancelled; it has no result", snapshot.id),
                )
                .into_response()
            }
        }
        JobStatus::Succeeded => match (snapshot.output.clone(), snapshot.stored_result.clone()) {
            // Rendered once already, for the store: the same bytes again.
            (Some(_), Some(stored)) if asks_stored_bytes(&snapshot, &stored, headers) => {
                serve_stored(state, &snapshot, stored, headers).await
            }
            (Some(output), _) => render_from_memory(state, snapshot, output, headers).await,
            (None, Some(stored)) => serve_stored(state, &snapshot, stored, headers).await,
            (None, None) => Problem::internal("the job has no stored result").into_response(),
        },
    }
}

/// A succeeded job's result rendered from its engine result in memory, as `Accept` asks.
async fn render_from_memory(
    state: &AppState,
    snapshot: JobSnapshot,
    output: Arc<Output>,
    headers: &HeaderMap,
) -> Response {
    let representation = match job_representation(headers, &snapshot.params, Some(&output)) {
        Ok(r) => r,
        Err(p) => return p.into_response(),
    };
    let params = snapshot.params;
    // The headers (a GLB's legend reads every vertex's value) and the render run on the pool,
    // the render to its end whatever this request does; a client that goes away stops it at
    // its next chunk.
    let (mut writer, started) = ResultWriter::new();
    let (headers_tx, headers_rx) = tokio::sync::oneshot::channel();
    let jobs = state.jobs.clone();
    tokio::spawn(async move {
        jobs.on_pool(move || {
            let _ = headers_tx.send(result_headers(&output, &params, representation));
            let outcome = render_into(&output, &params, representation, &mut writer);
            writer.finish(outcome);
        })
        .await
    });
    let Ok(result_headers) = headers_rx.await else {
        return Problem::internal("rendering the result failed unexpectedly").into_response();
    };
    let body = match started.await {
        Ok(Start::Whole(bytes)) => Body::from(bytes),
        Ok(Start::Streaming(body)) => body,
        Ok(Start::Failed(rejection)) => return Problem::from(rejection).into_response(),
        Err(_) => {
            return Problem::internal("rendering the result failed unexpectedly").into_response();
        }
    };
    let mut response = (StatusCode::OK, body).into_response();
    let h = response.headers_mut();
    h.extend(result_headers);
    insert_result_location(h, &snapshot.id);
    response
}

/// The headers that describe `output` rendered as `representation`: the media type and, for
/// a curvature GLB, the plot's legend ([`PLOT_HEADERS`]) and the images it lacks.
fn result_headers(output: &Output, params: &Task, representation: Representation) -> HeaderMap {
    let style = match (params, representation) {
        (Task::Curvature(p), Representation::Glb) => plot_style(output, p),
        _ => None,
    };
    let glb = matches!(
        representation,
        Representation::Glb | Representation::Mesh(MeshFormat::Glb)
    );
    let missing = if glb {
        output.missing_images()
    } else {
        Vec::new()
    };
    let mut h = HeaderMap::new();
    if let Some(style) = &style {
        insert_plot_headers(&mut h, style);
    }
    if !missing.is_empty() {
        h.insert(MISSING_IMAGES_HEADER, missing_images_value(&missing));
    }
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static(representation.media_type()),
    );
    h
}

/// `output` rendered as `representation`, whole, with the [`result_headers`] that describe it.
pub(super) fn render_result(
    output: &Output,
    params: &Task,
    representation: Representation,
) -> Result<(Vec<u8>, HeaderMap), Problem> {
    let bytes = render(output, params, representation)?;
    Ok((bytes, result_headers(output, params, representation)))
}

/// The headers every result response has besides its own: where it lives, and that it
/// depends on `Accept`.
pub(super) fn insert_result_location(h: &mut HeaderMap, id: &str) {
    h.insert(
        header::CONTENT_LOCATION,
        header_value(&format!("/v1/jobs/{id}/result")),
    );
    h.insert(header::VARY, HeaderValue::from_static("accept"));
}

fn status_name(s: JobStatus) -> &'static str {
    match s {
        JobStatus::Queued => "queued",
        JobStatus::Running => "running",
        JobStatus::Succeeded => "succeeded",
        JobStatus::Failed => "failed",
        JobStatus::Cancelled => "cancelled",
    }
}

pub(super) fn accepted(snapshot: &JobSnapshot, preference_applied: bool) -> Response {
    let mut response =
        (StatusCode::ACCEPTED, Json(JobView::from_snapshot(snapshot))).into_response();
    let h = response.headers_mut();
    h.insert(header::LOCATION, header_value(&job_location(&snapshot.id)));
    h.insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
    if preference_applied {
        h.insert(
            "preference-applied",
            HeaderValue::from_static("respond-async"),
        );
    }
    response
}

/// The representation a job's result is rendered as, from `Accept`, the job's kind and, once
/// it has one, its result (`None` before: the route's own offers).
pub(super) fn job_representation(
    headers: &HeaderMap,
    params: &Task,
    output: Option<&Output>,
) -> Result<Representation, Problem> {
    job_representation_of(headers, params, output.map(|o| is_complex(params, o)))
}

/// Whether `output` is a JSON complex's result on a mesh route (offered as a complex's).
pub(super) fn is_complex(params: &Task, output: &Output) -> bool {
    matches!(
        (params, output),
        (Task::Curvature(_), Output::ComplexCurvature(_)) | (Task::Smooth(_), Output::Field(_))
    )
}

/// [`job_representation`] knowing only whether the result is a complex's (`None`: not yet
/// known), as for a stored result.
pub(super) fn job_representation_of(
    headers: &HeaderMap,
    params: &Task,
    complex: Option<bool>,
) -> Result<Representation, Problem> {
    match (params, complex) {
        (Task::Curvature(_), Some(true)) => return choose_complex_representation(headers, false),
        (Task::Smooth(_), Some(true)) => return choose_complex_representation(headers, true),
        _ => {}
    }
    match params {
        Task::Curvature(_) => choose_representation(headers),
        Task::Smooth(p) => choose_smooth_representation(headers, p.input_format),
        Task::FieldCurvature(p) => choose_field_representation(headers, false, p.input.format),
        Task::FieldSmooth(p) => choose_field_representation(headers, true, p.input.format),
        Task::Operators(_) => choose_operator_representation(headers),
    }
}

/// Whether `headers` ask for the representation `stored` was rendered in.
fn asks_stored(
    snapshot: &JobSnapshot,
    stored: &StoredResult,
    headers: &HeaderMap,
) -> Result<bool, Problem> {
    let asked = job_representation_of(headers, &snapshot.params, Some(stored.complex))?;
    Ok(format!("{asked:?}") == stored.representation)
}

/// Whether the stored result's bytes are in memory and `headers` ask for their representation.
fn asks_stored_bytes(snapshot: &JobSnapshot, stored: &StoredResult, headers: &HeaderMap) -> bool {
    snapshot.stored_bytes.is_some() && asks_stored(snapshot, stored, headers).unwrap_or(false)
}

/// A stored result (its bytes from memory while the registry keeps them, else streamed from
/// the store), when `Accept` asks for the representation it was stored in (a `POST`'s
/// `Accept`); another representation needs the engine result, which a restart does not keep:
/// 406 naming the stored one.
async fn serve_stored(
    state: &AppState,
    snapshot: &JobSnapshot,
    stored: StoredResult,
    headers: &HeaderMap,
) -> Response {
    let asked = match asks_stored(snapshot, &stored, headers) {
        Ok(asked) => asked,
        Err(p) => return p.into_response(),
    };
    let media_type = stored
        .headers
        .iter()
        .find(|(name, _)| name == header::CONTENT_TYPE.as_str())
        .map_or("", |(_, value)| value.as_str());
    if !asked {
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
    let from_store = match snapshot.stored_bytes.clone() {
        Some(bytes) => Ok(Some(ResultBody::Bytes(bytes))),
        None => state.jobs.stored_result(&snapshot.id).await,
    };
    let body = match from_store {
        Ok(Some(ResultBody::Bytes(bytes))) => Body::from(bytes),
        Ok(Some(ResultBody::File(file))) => Body::from_stream(read_chunks(file)),
        Ok(Some(ResultBody::Stream(reader))) => Body::from_stream(read_chunks(reader)),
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

/// The bytes of `reader` (a result file, or a database's chunks) as a stream of 64 KiB chunks,
/// read on a blocking thread (a few chunks ahead of the client at most), so a result of any
/// size streams in bounded memory.
fn read_chunks(mut reader: impl std::io::Read + Send + 'static) -> Chunks {
    let (tx, rx) = tokio::sync::mpsc::channel(4);
    tokio::task::spawn_blocking(move || {
        loop {
            let mut chunk = vec![0; 1 << 16];
            let read = match reader.read(&mut chunk) {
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

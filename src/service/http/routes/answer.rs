//! Answering with a job: its 202 (`Location`, `Retry-After`), its result as `Accept` asks, or
//! the problem that says why there is none.

use axum::Json;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

use crate::formats::MeshFormat;
use crate::formats::gltf::PlotStyle;
use crate::formats::gltf::plot::range_text;
use crate::pipeline::{Output, Representation, Task, plot_style, render};
use crate::service::http::dto::JobView;
use crate::service::http::negotiate::{
    choose_complex_representation, choose_field_representation, choose_representation,
    choose_smooth_representation,
};
use crate::service::http::state::AppState;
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

fn header_value(s: &str) -> HeaderValue {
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

/// The 410 of an expired job, with `reason` (`retention` or `memory-budget`) and a detail
/// that says which happened.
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
        JobStatus::Succeeded => {
            let Some(output) = snapshot.output else {
                return Problem::internal("the job has no stored result").into_response();
            };
            let representation = match job_representation(headers, &snapshot.params, Some(&output))
            {
                Ok(r) => r,
                Err(p) => return p.into_response(),
            };
            let params = snapshot.params;
            let rendered = state
                .jobs
                .on_pool(move || {
                    let style = match (&params, representation) {
                        (Task::Curvature(p), Representation::Glb) => plot_style(&output, p),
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
                    render(&output, &params, representation).map(|bytes| (bytes, style, missing))
                })
                .await;
            match rendered.and_then(|r| r.map_err(Problem::from)) {
                Ok((bytes, style, missing)) => {
                    let mut response = (StatusCode::OK, bytes).into_response();
                    let h = response.headers_mut();
                    if let Some(style) = &style {
                        insert_plot_headers(h, style);
                    }
                    if !missing.is_empty() {
                        h.insert(MISSING_IMAGES_HEADER, missing_images_value(&missing));
                    }
                    h.insert(
                        header::CONTENT_TYPE,
                        HeaderValue::from_static(representation.media_type()),
                    );
                    h.insert(
                        header::CONTENT_LOCATION,
                        header_value(&format!("/v1/jobs/{}/result", snapshot.id)),
                    );
                    h.insert(header::VARY, HeaderValue::from_static("accept"));
                    response
                }
                Err(p) => p.into_response(),
            }
        }
    }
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
    match (params, output) {
        (Task::Curvature(_), Some(Output::ComplexCurvature(_))) => {
            return choose_complex_representation(headers, false);
        }
        (Task::Smooth(_), Some(Output::Field(_))) => {
            return choose_complex_representation(headers, true);
        }
        _ => {}
    }
    match params {
        Task::Curvature(_) => choose_representation(headers),
        Task::Smooth(p) => choose_smooth_representation(headers, p.input_format),
        Task::FieldCurvature(p) => choose_field_representation(headers, false, p.input.format),
        Task::FieldSmooth(p) => choose_field_representation(headers, true, p.input.format),
    }
}

//! `GET` and `DELETE /v1/jobs/{id}`, `GET /v1/jobs/{id}/result`.

use axum::Json;
use axum::extract::{Path, State};
use axum::http::HeaderMap;
use axum::response::{IntoResponse, Response};

use super::answer::{gone, job_representation, result_response, unknown};
use crate::service::http::dto::{CurvatureResult, JobView};
use crate::service::http::state::AppState;
use crate::service::jobs::Lookup;
use crate::service::problem::ProblemSchema;

/// A job's state.
#[utoipa::path(
    get,
    path = "/v1/jobs/{id}",
    tag = "jobs",
    params(("id" = String, Path, description = "Job id from the `Location` of a 202")),
    responses(
        (status = 200, description = "The job", body = JobView),
        (status = 404, description = "Unknown id (`not-found`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 410, description = "Expired (`job-expired`)", body = ProblemSchema, content_type = "application/problem+json"),
    )
)]
pub async fn get_job(State(state): State<AppState>, Path(id): Path<String>) -> Response {
    match state.jobs.get(&id) {
        Lookup::Found(s) => Json(JobView::from_snapshot(&s)).into_response(),
        Lookup::Expired => gone(&id).into_response(),
        Lookup::NotFound => unknown(&id).into_response(),
    }
}

/// A finished job's result: the same representation the synchronous call would have returned,
/// chosen with `Accept`.
#[utoipa::path(
    get,
    path = "/v1/jobs/{id}/result",
    tag = "jobs",
    params(
        ("id" = String, Path, description = "Job id"),
        ("Accept" = Option<String>, Header, description = "As for the POST that made the job: `application/json` (default), `application/x-npz` or `model/gltf-binary` for curvature (a JSON complex in R^n: JSON or `.npz`), the mesh formats for smoothing (a JSON complex: JSON), the field formats for field jobs"),
    ),
    responses(
        (status = 200, description = "The result", content(
            (CurvatureResult = "application/json"),
            ("application/x-npz"),
            ("model/gltf-binary"),
        )),
        (status = 404, description = "Unknown id (`not-found`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 406, description = "No acceptable representation (`not-acceptable`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 409, description = "Not finished (`result-not-ready`, with `Retry-After`) or cancelled (`job-cancelled`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 410, description = "Expired (`job-expired`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = "4XX", description = "The job failed: its problem, with the status it would have had synchronously", body = ProblemSchema, content_type = "application/problem+json"),
    )
)]
pub async fn get_result(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Response {
    match state.jobs.get(&id) {
        Lookup::Found(s) => match job_representation(&headers, &s.params, None) {
            Ok(_) => result_response(&state, s, &headers).await,
            Err(p) => p.into_response(),
        },
        Lookup::Expired => gone(&id).into_response(),
        Lookup::NotFound => unknown(&id).into_response(),
    }
}

/// Cancels a job: a queued job is cancelled at once; a running one stops at its next check and
/// then reads `cancelled`. Cancelling a finished job changes nothing.
#[utoipa::path(
    delete,
    path = "/v1/jobs/{id}",
    tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, description = "The job after the request", body = JobView),
        (status = 404, description = "Unknown id (`not-found`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 410, description = "Expired (`job-expired`)", body = ProblemSchema, content_type = "application/problem+json"),
    )
)]
pub async fn delete_job(State(state): State<AppState>, Path(id): Path<String>) -> Response {
    match state.jobs.cancel(&id) {
        Lookup::Found(()) => get_job(State(state), Path(id)).await,
        Lookup::Expired => gone(&id).into_response(),
        Lookup::NotFound => unknown(&id).into_response(),
    }
}

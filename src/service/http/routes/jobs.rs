//! `GET` and `DELETE /v1/jobs/{id}`, `GET /v1/jobs/{id}/result`.

use axum::Json;
use axum::extract::{Path, State};
use axum::http::HeaderMap;
use axum::response::Response;

use super::answer::{found, job_representation, result_response};
use crate::service::http::dto::{CurvatureResult, JobView};
use crate::service::http::state::AppState;
use crate::service::problem::{PROBLEM_JSON, Problem, ProblemSchema};

/// The answers of every route that looks a job up by id ([`found`]).
#[derive(utoipa::IntoResponses)]
#[allow(dead_code)] // documents the answers; `found` writes them
pub enum LookupResponses {
    #[response(status = 404, description = "Unknown id (`not-found`)", content_type = PROBLEM_JSON)]
    NotFound(ProblemSchema),
    #[response(status = 410, description = "Expired (`job-expired`)", content_type = PROBLEM_JSON)]
    Expired(ProblemSchema),
}

/// A job's state.
#[utoipa::path(
    get,
    path = "/v1/jobs/{id}",
    tag = "jobs",
    params(("id" = String, Path, description = "Job id from the `Location` of a 202")),
    responses(LookupResponses, (status = 200, description = "The job", body = JobView))
)]
pub async fn get_job(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<JobView>, Problem> {
    let snapshot = found(state.jobs.lookup(&id).await?, &id)?;
    Ok(Json(JobView::from_snapshot(&snapshot)))
}

/// A finished job's result: the same representation the synchronous call would have returned,
/// chosen with `Accept`.
#[utoipa::path(
    get,
    path = "/v1/jobs/{id}/result",
    tag = "jobs",
    params(
        ("id" = String, Path, description = "Job id"),
        (
            "Accept" = Option<String>,
            Header,
            description = "As for the POST that made the job: `application/json` (default), \
                           `application/x-npz` or `model/gltf-binary` for curvature (a JSON \
                           complex in R^n: JSON or `.npz`), the mesh formats for smoothing (a \
                           JSON complex: JSON), the field formats for field jobs"
        ),
    ),
    responses(
        LookupResponses,
        (
            status = 200,
            description = "The result (a curvature GLB with the `Beltrami-Plot-*` headers of \
                           `POST /v1/curvature`; a GLB of a glTF upload with \
                           `Beltrami-Missing-Images` where images were not uploaded)",
            content(
                (CurvatureResult = "application/json"), ("application/x-npz"),
                ("model/gltf-binary"),
            )
        ),
        (
            status = 406,
            description = "No acceptable representation (`not-acceptable`)",
            body = ProblemSchema,
            content_type = PROBLEM_JSON
        ),
        (
            status = 409,
            description = "Not finished (`result-not-ready`, with `Retry-After`) or cancelled \
                           (`job-cancelled`)",
            body = ProblemSchema,
            content_type = PROBLEM_JSON
        ),
        (
            status = "4XX",
            description = "The job failed: its problem, with the status it would have had \
                           synchronously",
            body = ProblemSchema,
            content_type = PROBLEM_JSON
        ),
    )
)]
pub async fn get_result(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Result<Response, Problem> {
    let snapshot = found(state.jobs.lookup(&id).await?, &id)?;
    job_representation(&headers, &snapshot.params, None)?;
    Ok(result_response(&state, snapshot, &headers).await)
}

/// Cancels a job: a queued job is cancelled at once; a running one stops at its next check and
/// then reads `cancelled`. Cancelling a finished job changes nothing.
#[utoipa::path(
    delete,
    path = "/v1/jobs/{id}",
    tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        LookupResponses,
        (status = 200, description = "The job after the request", body = JobView),
    )
)]
pub async fn delete_job(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<JobView>, Problem> {
    found(state.jobs.cancel_anywhere(&id).await?, &id)?;
    get_job(State(state), Path(id)).await
}

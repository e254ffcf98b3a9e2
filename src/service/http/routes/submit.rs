//! The one flow of the four job routes: parse the query, negotiate, read the upload, queue
//! the job, then wait for its result or answer 202.

use std::collections::HashMap;
use std::sync::Arc;

use axum::extract::Request;
use axum::http::{HeaderMap, header};
use axum::response::Response;

use super::admit::{admit, refine_field, refine_mesh, refused_or};
use super::answer::{accepted, found, result_response};
use super::upload::{read_field_body, read_upload, within_body_timeout};
use crate::formats::MeshFormat;
use crate::pipeline::{Hold, Input, Representation, Task};
use crate::service::admission::count_refusal;
use crate::service::http::content_type::{FormatChoice, choose_field_format, choose_format};
use crate::service::http::dto::JobView;
use crate::service::http::negotiate::{Preferences, choose_field_representation, preferences};
use crate::service::http::query::query_parameters;
use crate::service::http::state::AppState;
use crate::service::jobs::store::StoredParams;
use crate::service::jobs::{JobManager, Promised, shutting_down};
use crate::service::problem::{PROBLEM_JSON, Problem, ProblemSchema};

/// The `Prefer` header every job route honours, for their `params(..., PreferHeader, ...)`
/// ([`crate::service::http::negotiate::preferences`] reads it).
#[derive(utoipa::IntoParams)]
#[into_params(parameter_in = Header)]
#[allow(dead_code)] // documents the header
pub struct PreferHeader {
    /// RFC 7240: `respond-async` (answer 202 at once) and/or `wait=N` (seconds to wait for the
    /// result before answering 202, at most the server's maximum)
    #[param(rename = "Prefer", example = "wait=10")]
    pub prefer: Option<String>,
}

/// The answers every job route shares, for their `#[utoipa::path(responses(JobResponses, ...))]`
/// (each route lists its own 200 and 4xx beside them): the 202 of [`run_mesh_job`] and
/// [`run_field_job`], the 408 of a body too slow to arrive, the 415 of an upload in no format
/// the route reads, the 429 of a client over its bound and the 503 of a full queue, of memory
/// busy or of a server shutting down.
#[derive(utoipa::IntoResponses)]
#[allow(dead_code)] // documents the answers; `accepted` and the problems write them
pub enum JobResponses {
    #[response(
        status = 202,
        description = "Accepted: poll the job",
        headers(
            ("Location" = String, description = "`/v1/jobs/{id}`"),
            ("Retry-After" = u64, description = "Seconds until the next poll is useful"),
            ("Preference-Applied" = String, description = "`respond-async` when it was asked for"),
        )
    )]
    Accepted(JobView),
    #[response(
        status = 408,
        description = "The body did not arrive within `body_read_timeout_s` (`request-timeout`, \
                       with `limit_s`)",
        content_type = PROBLEM_JSON
    )]
    BodyTimeout(ProblemSchema),
    #[response(
        status = 415,
        description = "Unknown Content-Type or unrecognised bytes (`unsupported-media-type`, \
                       with `tried` or `supported`), or bytes whose signature names another \
                       format than the declared one (`format-mismatch`, with `declared` and \
                       `looks_like`: \"this looks like GLB\")",
        content_type = PROBLEM_JSON
    )]
    UnsupportedMediaType(ProblemSchema),
    #[response(
        status = 429,
        description = "This client already has `max_queued_per_client` jobs queued or running \
                       (`client-queue-full`, with `limit`); see `Retry-After`",
        content_type = PROBLEM_JSON,
        headers(("Retry-After" = u64, description = "Seconds"))
    )]
    TooManyJobs(ProblemSchema),
    #[response(
        status = 503,
        description = "Queue full (`queue-full`), not enough free memory for the job now \
                       (`memory-busy`, with `needed_bytes` and `limit`) or shutting down \
                       (`shutting-down`); see `Retry-After`",
        content_type = PROBLEM_JSON,
        headers(("Retry-After" = u64, description = "Seconds"))
    )]
    Unavailable(ProblemSchema),
}

/// The flow of the mesh routes (`/v1/curvature`, `/v1/smooth`): parse the parameters
/// (`params`), negotiate the representation (`represent`, which may depend on the upload's
/// format: before the body is read when the format is declared, again once it is known), read
/// the upload, queue the job, then wait for it or answer 202.
pub(super) async fn run_mesh_job(
    state: AppState,
    request: Request,
    params: impl FnOnce(&[(String, String)]) -> Result<Task, Problem>,
    represent: impl Fn(&HeaderMap, MeshFormat) -> Result<Representation, Problem>,
) -> Result<Response, Problem> {
    let Parsed(query, headers, mut params) = parse_request(&state, &request, params)?;
    let query_format = query
        .iter()
        .find(|(k, _)| k == "format")
        .map(|(_, v)| v.as_str());
    let choice = choose_format(query_format, &headers)?;
    // A declared format already decides the representations on offer: refuse an
    // unacceptable Accept before reading the body.
    if let FormatChoice::Known(f) = choice {
        represent(&headers, f)?;
    }
    let prefs = preferences(&headers);
    let declared = match choice {
        FormatChoice::Known(f) => Some(f),
        _ => None,
    };
    let (request, hold) = admit(&state, request, &params, declared)?;
    let mut input = within_body_timeout(
        &state,
        read_upload(request, choice, state.config.body_limit_bytes),
    )
    .await
    .map_err(|p| refused_or(&hold, p))?;
    refine_mesh(&hold, &params, input.format, input.body.len());
    input.hold = Hold::new(hold);
    if let Task::Smooth(p) = &mut params {
        p.input_format = input.format;
    }
    // Refuse an unacceptable Accept before computing; the result's own negotiation
    // (`result_response`) may still refuse more once the body is parsed (a complex in R^n).
    represent(&headers, input.format)?;
    let recorded = StoredParams {
        query,
        format: input.format.name().to_string(),
    };
    submit_and_answer(state, input, (params, recorded), prefs, &headers).await
}

/// The flow of the field routes (`/v1/fields/curvature`, `/v1/fields/smooth`): parse the
/// parameters, read the field, decide its format from the query, `Content-Type` or bytes,
/// check `Accept` against what that format offers, queue the job, then wait or answer 202.
pub(super) async fn run_field_job(
    state: AppState,
    request: Request,
    params: impl FnOnce(&[(String, String)]) -> Result<Task, Problem>,
) -> Result<Response, Problem> {
    let Parsed(query, headers, mut params) = parse_request(&state, &request, params)?;
    let prefs = preferences(&headers);
    let (request, hold) = admit(&state, request, &params, None)?;
    let body = within_body_timeout(
        &state,
        read_field_body(request, state.config.body_limit_bytes),
    )
    .await
    .map_err(|p| refused_or(&hold, p))?;
    let format = choose_field_format(&query, &headers, &body)?;
    refine_field(&state, &hold, format, &body)?;
    let smooth = match &mut params {
        Task::FieldSmooth(p) => {
            p.input.format = format;
            true
        }
        Task::FieldCurvature(p) => {
            p.input.format = format;
            false
        }
        _ => return Err(Problem::internal("a field route made a mesh job")),
    };
    choose_field_representation(&headers, smooth, format)?;
    let input = Input {
        body,
        format: MeshFormat::Json,
        resources: Arc::new(HashMap::new()),
        hold: Hold::new(hold),
    };
    let recorded = StoredParams {
        query,
        format: format.name().to_string(),
    };
    submit_and_answer(state, input, (params, recorded), prefs, &headers).await
}

/// A job request before its body: the query's pairs, the headers and the route's parameters.
struct Parsed(Vec<(String, String)>, HeaderMap, Task);

/// What every job route does first: refuse work while draining, then read the query (each
/// parameter once), the headers and the route's parameters.
fn parse_request(
    state: &AppState,
    request: &Request,
    params: impl FnOnce(&[(String, String)]) -> Result<Task, Problem>,
) -> Result<Parsed, Problem> {
    if state.jobs.is_draining() {
        return Err(shutting_down());
    }
    let query = query_parameters(request.uri())?;
    let headers = request.headers().clone();
    let params = params(&query)?;
    Ok(Parsed(query, headers, params))
}

/// Queues the job (`params`: its task and what the task was parsed from, for the store), then
/// waits for it or answers 202. A 202 is a promise: the job is recorded in the store before it
/// leaves (at once for `respond-async`, else when the wait expires).
async fn submit_and_answer(
    state: AppState,
    input: Input,
    (task, params): (Task, StoredParams),
    prefs: Preferences,
    headers: &HeaderMap,
) -> Result<Response, Problem> {
    let accept = headers
        .get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .map(str::to_string);
    let id = state
        .jobs
        .submit(input, task, params, accept, prefs.respond_async)
        .await
        .inspect_err(|p| {
            if matches!(p.slug, "queue-full" | "shutting-down") {
                count_refusal(p.slug);
            }
        })?;
    // Until the client has the job's id (a 202's Location, or the result), a client that goes
    // away leaves a job nobody can fetch: cancel it rather than let it take a worker.
    let abandoned = CancelOnDrop {
        jobs: &state.jobs,
        id: (!prefs.respond_async).then_some(id.as_str()),
    };
    if prefs.respond_async {
        return Ok(accepted(&found(state.jobs.get(&id), &id)?, true));
    }
    let wait = prefs
        .wait
        .unwrap_or(state.config.default_wait())
        .min(state.config.max_wait());
    let snapshot = state.jobs.wait(&id, wait).await;
    let mut snapshot = found(snapshot, &id)?;
    if !snapshot.status.is_finished() {
        let promised = state.jobs.promise(&id).await;
        abandoned.disarm();
        match promised? {
            Promised::Pending => return Ok(accepted(&snapshot, false)),
            Promised::Finished => snapshot = found(state.jobs.get(&id), &id)?,
            Promised::Gone(lookup) => {
                found(lookup, &id)?;
            }
        }
    } else {
        abandoned.disarm();
    }
    Ok(result_response(&state, snapshot, headers).await)
}

/// Cancels the job of a waiting `POST` whose handler is dropped before it answers (hyper drops
/// it when the client disconnects).
struct CancelOnDrop<'a> {
    jobs: &'a JobManager,
    id: Option<&'a str>,
}

impl CancelOnDrop<'_> {
    fn disarm(mut self) {
        self.id = None;
    }
}

impl Drop for CancelOnDrop<'_> {
    fn drop(&mut self) {
        if let Some(id) = self.id {
            tracing::info!(
                job = id,
                "client went away before the result; cancelling its job"
            );
            self.jobs.cancel(id);
        }
    }
}

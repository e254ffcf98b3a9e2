//! The one flow of the four job routes: parse the query, negotiate, read the upload, queue
//! the job, then wait for its result or answer 202.

use std::collections::HashMap;
use std::sync::Arc;

use axum::extract::Request;
use axum::http::{HeaderMap, header};
use axum::response::Response;

use super::admit::{admit, refine_field, refine_mesh, refused_or};
use super::answer::{accepted, found, result_response};
use super::idempotency::{fingerprint, idempotency_key};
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
use crate::service::jobs::{JobManager, KeyClaim, Promised, shutting_down};
use crate::service::problem::{PROBLEM_JSON, Problem, ProblemSchema};

/// The headers every job route honours, for their `params(..., JobHeaders, ...)`: `Prefer`
/// ([`crate::service::http::negotiate::preferences`] reads it) and `Idempotency-Key`
/// ([`super::idempotency`]).
#[derive(utoipa::IntoParams)]
#[into_params(parameter_in = Header)]
#[allow(dead_code)] // documents the headers
pub struct JobHeaders {
    /// RFC 7240: `respond-async` (answer 202 at once) and/or `wait=N` (seconds to wait for the
    /// result before answering 202, at most the server's maximum)
    #[param(rename = "Prefer", example = "wait=10")]
    pub prefer: Option<String>,
    /// IETF httpapi draft: 1 to 255 visible ASCII characters naming this request, so that a
    /// retry makes no second job. The same key with the same route, query and body gets the
    /// same job (its result, or a 202 with its `Location`); with another body or parameters a
    /// 422 `idempotency-key-reused`; while the first request is still being accepted a 409
    /// `idempotency-key-in-use`. A key is forgotten when its job expires.
    #[param(
        rename = "Idempotency-Key",
        example = "8e03978e-40d5-43e8-bc93-6894a57f9324"
    )]
    pub idempotency_key: Option<String>,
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
        status = 409,
        description = "A request with the same `Idempotency-Key` is still being accepted \
                       (`idempotency-key-in-use`, with `Retry-After`)",
        content_type = PROBLEM_JSON
    )]
    IdempotencyKeyInUse(ProblemSchema),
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
                       (`memory-busy`, with `needed_bytes` and `limit`), the results promised \
                       by 202s fill the result memory budget (`result-budget-full`, with \
                       `limit`; `respond-async` only, never with `--data-dir`) or shutting \
                       down (`shutting-down`); see `Retry-After`",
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
    let Parsed(query, headers, mut params, key) = parse_request(&state, &request, params)?;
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
    let request = Submission {
        input,
        task: params,
        params: recorded,
        key,
    };
    submit_and_answer(state, request, prefs, &headers).await
}

/// The flow of the field routes (`/v1/fields/curvature`, `/v1/fields/smooth`): parse the
/// parameters, read the field, decide its format from the query, `Content-Type` or bytes,
/// check `Accept` against what that format offers, queue the job, then wait or answer 202.
pub(super) async fn run_field_job(
    state: AppState,
    request: Request,
    params: impl FnOnce(&[(String, String)]) -> Result<Task, Problem>,
) -> Result<Response, Problem> {
    let Parsed(query, headers, mut params, key) = parse_request(&state, &request, params)?;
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
    let request = Submission {
        input,
        task: params,
        params: recorded,
        key,
    };
    submit_and_answer(state, request, prefs, &headers).await
}

/// A job request before its body: the query's pairs, the headers, the route's parameters and
/// its claimed `Idempotency-Key` (with the route's path, for the fingerprint).
struct Parsed(Vec<(String, String)>, HeaderMap, Task, Option<ClaimedKey>);

/// A request's `Idempotency-Key`, claimed when it arrived, and its route's path.
struct ClaimedKey {
    key: String,
    claim: KeyClaim,
    path: String,
}

/// A job request once its body is read.
struct Submission {
    input: Input,
    task: Task,
    /// What `task` was parsed from, for the store.
    params: StoredParams,
    key: Option<ClaimedKey>,
}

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
    // Claimed before the body is read: a retry arriving while this request's body still
    // uploads is a 409, not a second job.
    let key = match idempotency_key(&headers)? {
        Some(key) => Some(ClaimedKey {
            claim: state.jobs.claim_key(&key)?,
            key,
            path: request.uri().path().to_string(),
        }),
        None => None,
    };
    Ok(Parsed(query, headers, params, key))
}

/// Queues the job, then waits for it or answers 202. A 202 is a promise: the job is recorded
/// in the store before it leaves (at once for `respond-async`, else when the wait expires).
/// A request whose `Idempotency-Key` names a job made by the same request gets that job,
/// answered as this request's own `Prefer` asks.
async fn submit_and_answer(
    state: AppState,
    request: Submission,
    prefs: Preferences,
    headers: &HeaderMap,
) -> Result<Response, Problem> {
    let Submission {
        input,
        task,
        params,
        key,
    } = request;
    let (guard, existing) = match key {
        None => (None, None),
        Some(ClaimedKey { key, claim, path }) => {
            let fingerprint = fingerprint(&path, &params, &input);
            match claim {
                KeyClaim::New(mut guard) => {
                    guard.set_fingerprint(fingerprint);
                    (Some(guard), None)
                }
                KeyClaim::Existing {
                    id,
                    fingerprint: first,
                } => {
                    let id = JobManager::same_request(&key, (id, first), &fingerprint)?;
                    (None, Some(id))
                }
            }
        }
    };
    let (id, fresh) = match existing {
        Some(id) => (id, false),
        None => {
            let accept = headers
                .get(header::ACCEPT)
                .and_then(|v| v.to_str().ok())
                .map(str::to_string);
            let jobs = &state.jobs;
            let id = jobs
                .submit(input, task, params, accept, prefs.respond_async, guard)
                .await
                .inspect_err(|p| {
                    if matches!(
                        p.slug,
                        "queue-full" | "shutting-down" | "result-budget-full"
                    ) {
                        count_refusal(p.slug);
                    }
                })?;
            (id, true)
        }
    };
    // Until the client has the job's id (a 202's Location, or the result), a client that goes
    // away leaves a job nobody can fetch: cancel it rather than let it take a worker. (Not a
    // job an earlier request with the same key made.)
    let abandoned = CancelOnDrop {
        jobs: &state.jobs,
        id: (fresh && !prefs.respond_async).then_some(id.as_str()),
    };
    if prefs.respond_async {
        if fresh {
            return Ok(accepted(&found(state.jobs.get(&id), &id)?, true));
        }
        return promised(&state, &id, true, headers).await;
    }
    let wait = prefs
        .wait
        .unwrap_or(state.config.default_wait())
        .min(state.config.max_wait());
    let snapshot = found(state.jobs.wait(&id, wait).await, &id)?;
    if !snapshot.status.is_finished() {
        let answer = promised(&state, &id, false, headers).await;
        abandoned.disarm();
        return answer;
    }
    abandoned.disarm();
    Ok(result_response(&state, snapshot, headers).await)
}

/// Records job `id` and answers 202 (`Preference-Applied: respond-async` when
/// `preference_applied`); a job that finished meanwhile is answered with its result.
async fn promised(
    state: &AppState,
    id: &str,
    preference_applied: bool,
    headers: &HeaderMap,
) -> Result<Response, Problem> {
    match state.jobs.promise(id).await? {
        Promised::Pending => Ok(accepted(
            &found(state.jobs.get(id), id)?,
            preference_applied,
        )),
        Promised::Finished => {
            let snapshot = found(state.jobs.get(id), id)?;
            Ok(result_response(state, snapshot, headers).await)
        }
        Promised::Gone(lookup) => {
            found(lookup, id)?;
            Err(Problem::not_found(format!("there is no job {id}")))
        }
    }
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
            self.jobs.abandon(id);
        }
    }
}

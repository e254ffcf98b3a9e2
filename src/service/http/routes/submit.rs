//! The one flow of the five job routes: parse the query, negotiate, read the upload, queue
//! the job, then wait for its result or answer 202.

use std::collections::HashMap;
use std::sync::Arc;

use axum::extract::Request;
use axum::http::{HeaderMap, header};
use axum::response::Response;

use super::admit::{admit, refine_field, refine_mesh, refused_or};
use super::answer::{accepted, found, job_representation_of, result_response};
use super::idempotency::{fingerprint, idempotency_key};
use super::upload::{read_field_body, read_upload, within_body_timeout};
use crate::formats::MeshFormat;
use crate::pipeline::{Hold, Input, Task};
use crate::service::admission::count_refusal;
use crate::service::http::content_type::{FormatChoice, choose_field_format, choose_format};
use crate::service::http::dto::JobView;
use crate::service::http::negotiate::{Preferences, preferences};
use crate::service::http::query::query_parameters;
use crate::service::http::state::AppState;
use crate::service::jobs::store::StoredParams;
use crate::service::jobs::{JobManager, KeyClaim, Promised, Submitted, shutting_down};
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
/// (each route lists its own 200 and 4xx beside them): the 202 of [`run_job`], the 408 of a
/// body too slow to arrive, the 415 of an upload in no format the route reads, the 429 of a
/// client over its bound and the 503 of a full queue, of memory busy or of a server shutting
/// down.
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
                       `limit`; `respond-async` only, never with a durable store), the job \
                       could not be recorded in the durable store (`store-unavailable`: disk \
                       full, I/O error, PostgreSQL unreachable) or shutting down \
                       (`shutting-down`); see `Retry-After`",
        content_type = PROBLEM_JSON,
        headers(("Retry-After" = u64, description = "Seconds"))
    )]
    Unavailable(ProblemSchema),
}

/// A route's query parser (`crate::service::http::query`): the query's pairs to its
/// parameters, or the problem with them.
type QueryParser<P> = fn(&[(String, String)]) -> Result<P, Problem>;

/// The flow of every job route: parse the query into the route's parameters (`params`, made
/// the route's `task`), read the upload ([`Parsed::read_mesh`] or [`Parsed::read_field`] by
/// the task's kind), queue the job, then wait for it or answer 202.
pub(super) async fn run_job<P>(
    state: AppState,
    request: Request,
    params: QueryParser<P>,
    task: fn(P) -> Task,
) -> Result<Response, Problem> {
    let mut parsed = parse_request(&state, &request, |query| params(query).map(task))?;
    let input = match parsed.task {
        Task::FieldCurvature(_) | Task::FieldSmooth(_) => {
            parsed.read_field(&state, request).await?
        }
        _ => parsed.read_mesh(&state, request).await?,
    };
    let Parsed {
        query,
        headers,
        task,
        key,
    } = parsed;
    let prefs = preferences(&headers);
    let format = recorded_format(&task, &input);
    let request = Submission::new(input, task, query, format, key);
    submit_and_answer(state, request, prefs, &headers).await
}

/// The name of the upload's format as the store records it: a field's own format (its body
/// travels as the pipeline's JSON input), else the mesh format.
fn recorded_format(task: &Task, input: &Input) -> &'static str {
    match task {
        Task::FieldCurvature(p) => p.input.format.name(),
        Task::FieldSmooth(p) => p.input.format.name(),
        _ => input.format.name(),
    }
}

/// Sets the upload's format on a smoothing task, whose representations depend on it (a mesh
/// comes back in its own format); the other mesh tasks do not record it.
fn set_input_format(task: &mut Task, format: MeshFormat) {
    if let Task::Smooth(p) = task {
        p.input_format = format;
    }
}

/// A job request before its body.
struct Parsed {
    /// The query's pairs.
    query: Vec<(String, String)>,
    headers: HeaderMap,
    /// The route's parameters.
    task: Task,
    /// Its claimed `Idempotency-Key` (with the route's path, for the fingerprint).
    key: Option<ClaimedKey>,
}

impl Parsed {
    /// The upload of a mesh route (`/v1/curvature`, `/v1/smooth`, `/v1/operators`): negotiate
    /// the representation ([`job_representation_of`], which may depend on the upload's format:
    /// before the body is read when the format is declared, again once it is known), then read
    /// it.
    async fn read_mesh(&mut self, state: &AppState, request: Request) -> Result<Input, Problem> {
        let query_format = self
            .query
            .iter()
            .find(|(k, _)| k == "format")
            .map(|(_, v)| v.as_str());
        let choice = choose_format(query_format, &self.headers)?;
        // A declared format already decides the representations on offer: refuse an
        // unacceptable Accept before reading the body.
        if let FormatChoice::Known(f) = choice {
            set_input_format(&mut self.task, f);
            job_representation_of(&self.headers, &self.task, None)?;
        }
        let declared = match choice {
            FormatChoice::Known(f) => Some(f),
            _ => None,
        };
        let (request, hold) = admit(state, request, &self.task, declared)?;
        let mut input = within_body_timeout(
            state,
            read_upload(request, choice, state.config.body_limit_bytes),
        )
        .await
        .map_err(|p| refused_or(&hold, p))?;
        refine_mesh(&hold, &self.task, input.format, input.body.len());
        input.hold = Hold::new(hold);
        set_input_format(&mut self.task, input.format);
        // Refuse an unacceptable Accept before computing; the result's own negotiation
        // (`result_response`) may still refuse more once the body is parsed (a complex in R^n).
        job_representation_of(&self.headers, &self.task, None)?;
        Ok(input)
    }

    /// The upload of a field route (`/v1/fields/curvature`, `/v1/fields/smooth`): read the
    /// field, decide its format from the query, `Content-Type` or bytes, and check `Accept`
    /// against what that format offers.
    async fn read_field(&mut self, state: &AppState, request: Request) -> Result<Input, Problem> {
        let (request, hold) = admit(state, request, &self.task, None)?;
        let body = within_body_timeout(
            state,
            read_field_body(request, state.config.body_limit_bytes),
        )
        .await
        .map_err(|p| refused_or(&hold, p))?;
        let format = choose_field_format(&self.query, &self.headers, &body)?;
        refine_field(state, &hold, format, &body)?;
        match &mut self.task {
            Task::FieldSmooth(p) => p.input.format = format,
            Task::FieldCurvature(p) => p.input.format = format,
            _ => return Err(Problem::internal("a field route made a mesh job")),
        }
        job_representation_of(&self.headers, &self.task, None)?;
        Ok(Input {
            body,
            format: MeshFormat::Json,
            resources: Arc::new(HashMap::new()),
            hold: Hold::new(hold),
        })
    }
}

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

impl Submission {
    /// The submission of `task` on `input`, recording the query's pairs and the upload's
    /// `format` (its name) as what the task was parsed from.
    fn new(
        input: Input,
        task: Task,
        query: Vec<(String, String)>,
        format: &str,
        key: Option<ClaimedKey>,
    ) -> Self {
        let params = StoredParams {
            query,
            format: format.to_string(),
        };
        Self {
            input,
            task,
            params,
            key,
        }
    }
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
    Ok(Parsed {
        query,
        headers,
        task: params,
        key,
    })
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
            // On replicas sharing a store, the key may name another replica's job.
            match state.jobs.claim_across_replicas(&key, claim).await? {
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
            let submitted = jobs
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
            match submitted {
                Submitted::New(id) => (id, true),
                Submitted::Existing(id) => (id, false),
            }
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
            return Ok(accepted(&found(state.jobs.find(&id).await?, &id)?, true));
        }
        return promised(&state, &id, true, headers).await;
    }
    let wait = prefs
        .wait
        .unwrap_or(state.config.default_wait())
        .min(state.config.max_wait());
    let snapshot = found(state.jobs.wait_anywhere(&id, wait).await?, &id)?;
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
            &found(state.jobs.find(id).await?, id)?,
            preference_applied,
        )),
        Promised::Finished => {
            let snapshot = found(state.jobs.find(id).await?, id)?;
            Ok(result_response(state, snapshot, headers).await)
        }
        Promised::Elsewhere(first) => Ok(accepted(
            &found(state.jobs.find(&first).await?, &first)?,
            preference_applied,
        )),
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

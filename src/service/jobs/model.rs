//! What the job system reports: a job's [`JobStatus`] and [`JobKind`], the [`JobSnapshot`] a
//! client sees, why an expired job is gone ([`ExpiryReason`]), a [`Lookup`], and the problems
//! the job system itself answers with (a full queue, a shutdown, a time limit, a crash loop).

use std::sync::Arc;
use std::time::Duration;

use axum::http::StatusCode;
use bytes::Bytes;
use serde::Serialize;
use time::OffsetDateTime;
use time::format_description::well_known::Rfc3339;

use crate::pipeline::{Output, Rejection, RejectionKind, Task};
use crate::service::jobs::store::StoredResult;
use crate::service::problem::Problem;

/// The states of a job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum JobStatus {
    Queued,
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

impl JobStatus {
    /// Every status, in the order a job may go through them.
    pub const ALL: [JobStatus; 5] = [
        JobStatus::Queued,
        JobStatus::Running,
        JobStatus::Succeeded,
        JobStatus::Failed,
        JobStatus::Cancelled,
    ];

    pub fn is_finished(self) -> bool {
        matches!(
            self,
            JobStatus::Succeeded | JobStatus::Failed | JobStatus::Cancelled
        )
    }

    /// The status as the job document writes it (`succeeded`, ...).
    pub fn name(self) -> &'static str {
        match self {
            JobStatus::Queued => "queued",
            JobStatus::Running => "running",
            JobStatus::Succeeded => "succeeded",
            JobStatus::Failed => "failed",
            JobStatus::Cancelled => "cancelled",
        }
    }

    /// The status named `name` ([`JobStatus::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// What a job computes: the POST route that made it (`Job.kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "kebab-case")]
pub enum JobKind {
    /// `POST /v1/curvature`.
    Curvature,
    /// `POST /v1/smooth`.
    Smooth,
    /// `POST /v1/fields/curvature`.
    FieldCurvature,
    /// `POST /v1/fields/smooth`.
    FieldSmooth,
    /// `POST /v1/operators`.
    Operators,
}

impl JobKind {
    /// Every kind.
    pub const ALL: [JobKind; 5] = [
        JobKind::Curvature,
        JobKind::Smooth,
        JobKind::FieldCurvature,
        JobKind::FieldSmooth,
        JobKind::Operators,
    ];

    /// The kind of a job that runs `task`.
    pub fn of(task: &Task) -> Self {
        match task {
            Task::Curvature(_) => JobKind::Curvature,
            Task::Smooth(_) => JobKind::Smooth,
            Task::FieldCurvature(_) => JobKind::FieldCurvature,
            Task::FieldSmooth(_) => JobKind::FieldSmooth,
            Task::Operators(_) => JobKind::Operators,
        }
    }

    /// The name jobs report (`curvature`, `smooth`, `field-curvature`, `field-smooth`,
    /// `operators`).
    pub fn name(self) -> &'static str {
        match self {
            JobKind::Curvature => "curvature",
            JobKind::Smooth => "smooth",
            JobKind::FieldCurvature => "field-curvature",
            JobKind::FieldSmooth => "field-smooth",
            JobKind::Operators => "operators",
        }
    }

    /// The kind named `name` ([`JobKind::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }
}

/// Counts a job that reached its final `status` in `beltrami_jobs_finished_total{kind,status}`.
pub(super) fn count_finished(kind: JobKind, status: JobStatus) {
    metrics::counter!(
        "beltrami_jobs_finished_total",
        "kind" => kind.name(),
        "status" => status.name()
    )
    .increment(1);
}

/// Counts the start of a job's `attempt` in `beltrami_job_attempts_total{kind}`, and in
/// `beltrami_job_retries_total{kind}` when it is not the first.
pub(super) fn count_attempt(kind: JobKind, attempt: u32) {
    metrics::counter!("beltrami_job_attempts_total", "kind" => kind.name()).increment(1);
    if attempt > 1 {
        metrics::counter!("beltrami_job_retries_total", "kind" => kind.name()).increment(1);
    }
}

/// What a client sees of a job at one moment.
#[derive(Debug, Clone)]
pub struct JobSnapshot {
    pub id: String,
    pub kind: JobKind,
    pub status: JobStatus,
    pub progress: f64,
    pub created_at: OffsetDateTime,
    pub started_at: Option<OffsetDateTime>,
    pub finished_at: Option<OffsetDateTime>,
    pub error: Option<Problem>,
    /// The engine result while it is held in memory.
    pub output: Option<Arc<Output>>,
    /// The rendered result a durable store keeps (a promised job's, in the representation the
    /// `POST` asked for); served when `output` is gone (after a restart).
    pub stored_result: Option<StoredResult>,
    /// The stored result's bytes while `output` is held too (a durable store's promised job
    /// finished here): served to a fetch asking for the stored representation.
    pub stored_bytes: Option<Bytes>,
    pub params: Task,
    /// Attempts started (0 while queued; more than 1 after a crash interrupted one).
    pub attempt: u32,
    /// The name of the replica (process) that runs or ran the job; `None` while queued.
    pub replica: Option<String>,
}

/// RFC 3339 in UTC with millisecond precision.
pub fn rfc3339(t: OffsetDateTime) -> String {
    let t = t
        .replace_nanosecond(t.millisecond() as u32 * 1_000_000)
        .unwrap_or(t);
    t.format(&Rfc3339).unwrap_or_default()
}

/// Why a finished job's result is gone (the 410 says which).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExpiryReason {
    /// Its retention time (`--job-retention-s`) passed after it finished.
    Retention,
    /// Removed early, oldest first, to keep the stored results under `--result-memory-bytes`:
    /// only results nobody was promised (their requests were answered 200) are.
    MemoryBudget,
    /// Answered 200 (nobody was promised it), it was kept for `--sync-result-retention-s`
    /// only, for the answer's `Content-Location`.
    SyncRetention,
}

impl ExpiryReason {
    /// The name the 410's `reason` member and the durable store write.
    pub fn name(self) -> &'static str {
        match self {
            ExpiryReason::Retention => "retention",
            ExpiryReason::MemoryBudget => "memory-budget",
            ExpiryReason::SyncRetention => "sync-retention",
        }
    }

    /// The reason named `name` ([`ExpiryReason::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        [
            ExpiryReason::Retention,
            ExpiryReason::MemoryBudget,
            ExpiryReason::SyncRetention,
        ]
        .into_iter()
        .find(|r| r.name() == name)
    }
}

/// Looking a job up.
pub enum Lookup<T> {
    Found(T),
    Expired(ExpiryReason),
    NotFound,
}

/// Seconds a client is told to wait (`Retry-After`) while the server drains: on new jobs,
/// on results of jobs the shutdown cancelled, and on `/readyz`.
pub const SHUTDOWN_RETRY_AFTER_S: u64 = 5;

/// The 503 `shutting-down` answer to new work while draining.
pub fn shutting_down() -> Problem {
    Problem::new(
        StatusCode::SERVICE_UNAVAILABLE,
        "shutting-down",
        "Shutting down",
        "the server is shutting down and takes no new jobs",
    )
    .retry_after(SHUTDOWN_RETRY_AFTER_S)
}

/// The 503 of a full queue.
pub(super) fn queue_full() -> Problem {
    Problem::new(
        StatusCode::SERVICE_UNAVAILABLE,
        "queue-full",
        "Queue full",
        "the job queue is full; retry later",
    )
    .retry_after(2)
}

/// The 503 of new async work while the results promised to clients fill
/// `--result-memory-bytes` (without `--data-dir`: they cannot go to disk, and a promised result
/// is never evicted early): retry once some expire or are fetched and their retention ends.
pub(super) fn result_budget_full(budget: usize, retry_after_s: u64) -> Problem {
    Problem::new(
        StatusCode::SERVICE_UNAVAILABLE,
        "result-budget-full",
        "Result budget full",
        "the results promised to clients fill the result memory budget \
         (--result-memory-bytes); retry later, wait for the result (Prefer: wait=N) or ask the \
         operator for a larger budget or a --data-dir",
    )
    .with("limit", budget)
    .retry_after(retry_after_s)
}

/// Seconds a client is told to wait (`Retry-After`) while the job store is unavailable: on
/// the `store-unavailable` problems and on `/readyz`.
pub const STORE_RETRY_AFTER_S: u64 = 2;

/// The 503 of a job the durable store could not record (disk full, I/O error, its database
/// unreachable): the job was not accepted, so the client may retry.
pub(super) fn store_unavailable(error: &impl std::fmt::Display) -> Problem {
    tracing::error!(%error, "the job store failed");
    Problem::new(
        StatusCode::SERVICE_UNAVAILABLE,
        "store-unavailable",
        "Job store unavailable",
        "the job could not be recorded durably; retry later",
    )
    .retry_after(STORE_RETRY_AFTER_S)
}

/// The 422 of an `Idempotency-Key` sent before with another request.
pub(super) fn idempotency_key_reused(key: &str) -> Problem {
    Problem::new(
        StatusCode::UNPROCESSABLE_ENTITY,
        "idempotency-key-reused",
        "Idempotency key reused",
        format!(
            "the Idempotency-Key '{key}' was sent before with another body, route or \
             parameters; send a new key for a new request"
        ),
    )
    .with("parameter", "Idempotency-Key")
}

/// The 409 of an `Idempotency-Key` whose first request is still being accepted.
pub(super) fn idempotency_key_in_use(key: &str) -> Problem {
    Problem::new(
        StatusCode::CONFLICT,
        "idempotency-key-in-use",
        "Idempotency key in use",
        format!(
            "a request with the Idempotency-Key '{key}' is still being accepted; retry once \
             it is answered"
        ),
    )
    .retry_after(1)
}

/// The failure of a job stopped after computing for `limit` (`--max-job-seconds`): a 413-class
/// `job-timeout` with `limit_s`, like any other limit.
pub(super) fn job_timeout(limit: Duration) -> Rejection {
    let limit_s = limit.as_secs();
    Rejection::new(
        RejectionKind::TooLarge,
        "job-timeout",
        "Job timeout",
        format!(
            "the job computed for longer than the limit of {limit_s} s (--max-job-seconds) and \
             was stopped; send a smaller mesh or fewer steps, or ask the operator to raise it"
        ),
    )
    .with("limit_s", limit_s)
}

/// The failure of a job whose `attempts` each ended with the process dying (`--max-attempts`):
/// a 500-class `crashed-repeatedly`, so that one poisonous upload cannot crash-loop the service.
pub(super) fn crashed_repeatedly(attempts: u32) -> Problem {
    Problem::new(
        StatusCode::INTERNAL_SERVER_ERROR,
        "crashed-repeatedly",
        "Crashed repeatedly",
        format!(
            "the server stopped unexpectedly during each of this job's {attempts} attempts \
             (--max-attempts); it is not retried again"
        ),
    )
    .with("attempts", attempts)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The names jobs report are the values the OpenAPI schema lists (serde's).
    #[test]
    fn job_kinds_serialise_as_their_names() {
        for kind in JobKind::ALL {
            assert_eq!(
                serde_json::to_value(kind).unwrap(),
                serde_json::json!(kind.name())
            );
            assert_eq!(JobKind::from_name(kind.name()), Some(kind));
        }
        for status in JobStatus::ALL {
            assert_eq!(
                serde_json::to_value(status).unwrap(),
                serde_json::json!(status.name())
            );
            assert_eq!(JobStatus::from_name(status.name()), Some(status));
        }
    }
}

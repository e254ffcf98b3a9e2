//! A job row as both SQL stores keep it ([`super::SqliteStore`], [`super::PgStore`]): times
//! in Unix nanoseconds, parameters, problems and stored-result descriptions as JSON text, the
//! state as its name. [`RecordColumns::into_record`] decodes a row into a [`JobRecord`].

use std::sync::Arc;

use bytes::Bytes;
use time::OffsetDateTime;

use super::{
    Finished, IdempotencyKey, JobRecord, NewJob, RecordState, StoreError, StoredParams,
    StoredResult, problem_from_json,
};
use crate::pipeline::{Input, Resources};
use crate::service::http::content_type::format_from_name;
use crate::service::jobs::model::{ExpiryReason, JobKind, JobStatus};

/// The columns of the `jobs` table both stores select, in this order.
pub(super) const RECORD_COLUMNS: &str = "id, kind, params, accept, created_ns, started_ns, \
     attempt, replica, state, finished_ns, error, result, output_bytes, expiry_reason, \
     idempotency_key, fingerprint";

/// Job `id`'s input as a store reads it back: the upload's `body` in the format named
/// `format`, and its `resources`.
pub(super) fn recovered_input(
    id: &str,
    format: &str,
    body: Vec<u8>,
    resources: Resources,
) -> Result<Input, StoreError> {
    let format = format_from_name(format).ok_or_else(|| damaged(id, "input format"))?;
    Ok(Input {
        body: Bytes::from(body),
        format,
        resources: Arc::new(resources),
        // A recovered job was admitted by the process that accepted it, not this one.
        hold: Default::default(),
    })
}

/// The values of [`RECORD_COLUMNS`] of one row.
pub(super) struct RecordColumns {
    pub id: String,
    pub kind: String,
    pub params: String,
    pub accept: Option<String>,
    pub created_ns: i64,
    pub started_ns: Option<i64>,
    /// Attempts started (`bigint` in PostgreSQL, which has no unsigned types).
    pub attempt: i64,
    pub replica: Option<String>,
    pub state: String,
    pub finished_ns: Option<i64>,
    pub error: Option<String>,
    pub result: Option<String>,
    pub output_bytes: i64,
    pub expiry_reason: Option<String>,
    pub idempotency_key: Option<String>,
    pub fingerprint: Option<String>,
}

/// The [`RecordColumns`] of `$row`, a row of [`RECORD_COLUMNS`], each read with
/// `$row.$get(index)?` (the SQLite and PostgreSQL clients name that call differently; each
/// infers the column's type from the field).
macro_rules! record_columns {
    ($row:expr, $get:ident) => {
        $crate::service::jobs::store::columns::RecordColumns {
            id: $row.$get(0)?,
            kind: $row.$get(1)?,
            params: $row.$get(2)?,
            accept: $row.$get(3)?,
            created_ns: $row.$get(4)?,
            started_ns: $row.$get(5)?,
            attempt: $row.$get(6)?,
            replica: $row.$get(7)?,
            state: $row.$get(8)?,
            finished_ns: $row.$get(9)?,
            error: $row.$get(10)?,
            result: $row.$get(11)?,
            output_bytes: $row.$get(12)?,
            expiry_reason: $row.$get(13)?,
            idempotency_key: $row.$get(14)?,
            fingerprint: $row.$get(15)?,
        }
    };
}
pub(super) use record_columns;

/// The columns of a new job's row that are not its [`NewJob`] fields as they are: its
/// parameters as JSON, and its state, attempt, start and replica (`running` when the job was
/// recorded during an attempt, else `queued`).
pub(super) struct NewRow<'a> {
    pub params: String,
    pub state: &'static str,
    pub attempt: i64,
    pub started_ns: Option<i64>,
    pub replica: Option<&'a String>,
}

impl<'a> NewRow<'a> {
    pub(super) fn of(job: &'a NewJob) -> Result<Self, StoreError> {
        let params = serde_json::to_string(&job.params).map_err(|e| damaged(&job.id, e))?;
        let (state, attempt, started_ns, replica) = match &job.running {
            Some((attempt, at, replica)) => ("running", *attempt, Some(nanos(*at)), Some(replica)),
            None => ("queued", 0, None, None),
        };
        Ok(Self {
            params,
            state,
            attempt: i64::from(attempt),
            started_ns,
            replica,
        })
    }
}

/// `t` in Unix nanoseconds (as the stores keep times).
pub(super) fn nanos(t: OffsetDateTime) -> i64 {
    t.unix_timestamp_nanos() as i64
}

pub(super) fn from_nanos(id: &str, ns: i64) -> Result<OffsetDateTime, StoreError> {
    OffsetDateTime::from_unix_timestamp_nanos(ns as i128).map_err(|e| damaged(id, e))
}

/// The error of a row of job `id` whose `what` does not decode.
pub(super) fn damaged(id: &str, what: impl std::fmt::Display) -> StoreError {
    StoreError::Damaged {
        id: id.to_string(),
        what: what.to_string(),
    }
}

impl RecordColumns {
    pub(super) fn into_record(self) -> Result<JobRecord, StoreError> {
        let id = self.id;
        let kind = JobKind::from_name(&self.kind).ok_or_else(|| damaged(&id, "kind"))?;
        let params: StoredParams =
            serde_json::from_str(&self.params).map_err(|e| damaged(&id, e))?;
        let finished_ns = self.finished_ns;
        let state = match self.state.as_str() {
            "queued" => RecordState::Queued,
            "running" => RecordState::Running,
            "expired" => {
                let reason = self
                    .expiry_reason
                    .as_deref()
                    .and_then(ExpiryReason::from_name)
                    .ok_or_else(|| damaged(&id, "expiry reason"))?;
                let at = from_nanos(&id, finished_ns.unwrap_or_default())?;
                RecordState::Expired { reason, at }
            }
            finished => {
                let status = JobStatus::from_name(finished)
                    .filter(|s| s.is_finished())
                    .ok_or_else(|| damaged(&id, "state"))?;
                let error = match self.error {
                    Some(text) => {
                        Some(problem_from_json(&text).ok_or_else(|| damaged(&id, "error"))?)
                    }
                    None => None,
                };
                let result: Option<StoredResult> = match self.result {
                    Some(text) => Some(serde_json::from_str(&text).map_err(|e| damaged(&id, e))?),
                    None => None,
                };
                RecordState::Finished(Finished {
                    status,
                    at: from_nanos(&id, finished_ns.unwrap_or_default())?,
                    error,
                    result,
                    output_bytes: self.output_bytes as usize,
                })
            }
        };
        Ok(JobRecord {
            idempotency: self
                .idempotency_key
                .zip(self.fingerprint)
                .map(|(key, fingerprint)| IdempotencyKey { key, fingerprint }),
            kind,
            params,
            accept: self.accept,
            created_at: from_nanos(&id, self.created_ns)?,
            started_at: self.started_ns.map(|ns| from_nanos(&id, ns)).transpose()?,
            attempt: u32::try_from(self.attempt).map_err(|e| damaged(&id, e))?,
            replica: self.replica,
            state,
            id,
        })
    }
}

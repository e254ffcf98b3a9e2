//! A job row as both SQL stores keep it ([`super::SqliteStore`], [`super::PgStore`]): times
//! in Unix nanoseconds, parameters, problems and stored-result descriptions as JSON text, the
//! state as its name. [`RecordColumns::into_record`] decodes a row into a [`JobRecord`].

use time::OffsetDateTime;

use super::{
    Finished, IdempotencyKey, JobRecord, RecordState, StoreError, StoredParams, StoredResult,
    problem_from_json,
};
use crate::service::jobs::model::{ExpiryReason, JobKind, JobStatus};

/// The columns of the `jobs` table both stores select, in this order.
pub(super) const RECORD_COLUMNS: &str = "id, kind, params, accept, created_ns, started_ns, \
     attempt, replica, state, finished_ns, error, result, output_bytes, expiry_reason, \
     idempotency_key, fingerprint";

/// The values of [`RECORD_COLUMNS`] of one row.
pub(super) struct RecordColumns {
    pub id: String,
    pub kind: String,
    pub params: String,
    pub accept: Option<String>,
    pub created_ns: i64,
    pub started_ns: Option<i64>,
    pub attempt: u32,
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
            attempt: self.attempt,
            replica: self.replica,
            state,
            id,
        })
    }
}

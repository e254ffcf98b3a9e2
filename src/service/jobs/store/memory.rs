//! [`MemoryStore`]: job records in a map, gone with the process (the store of `beltrami
//! serve` without `--data-dir`).

use std::collections::HashMap;
use std::sync::Mutex;

use bytes::Bytes;
use time::OffsetDateTime;

use super::{Finished, JobRecord, JobStore, NewJob, RecordState, ResultBody, StoreError};
use crate::pipeline::Input;
use crate::service::jobs::model::ExpiryReason;

/// One job: its record, its input until it finishes, its result bytes once it has them.
struct Row {
    record: JobRecord,
    input: Option<Input>,
    result: Option<Bytes>,
}

/// Records in a `HashMap` behind a mutex (held for map operations only).
#[derive(Default)]
pub struct MemoryStore {
    rows: Mutex<HashMap<String, Row>>,
}

impl MemoryStore {
    pub fn new() -> Self {
        Self::default()
    }

    fn with_row<T>(&self, id: &str, f: impl FnOnce(&mut Row) -> T) -> Result<T, StoreError> {
        let mut rows = self.rows.lock().unwrap_or_else(|e| e.into_inner());
        rows.get_mut(id)
            .map(f)
            .ok_or_else(|| StoreError::Unknown(id.to_string()))
    }
}

impl JobStore for MemoryStore {
    fn durable(&self) -> bool {
        false
    }

    fn insert(&self, job: &NewJob) -> Result<(), StoreError> {
        let (attempt, started_at, replica, state) = match &job.running {
            Some((attempt, at, replica)) => (
                *attempt,
                Some(*at),
                Some(replica.clone()),
                RecordState::Running,
            ),
            None => (0, None, None, RecordState::Queued),
        };
        let record = JobRecord {
            id: job.id.clone(),
            kind: job.kind,
            params: job.params.clone(),
            accept: job.accept.clone(),
            created_at: job.created_at,
            started_at,
            attempt,
            replica,
            idempotency: job.idempotency.clone(),
            state,
        };
        let row = Row {
            record,
            input: Some(job.input.clone()),
            result: None,
        };
        let mut rows = self.rows.lock().unwrap_or_else(|e| e.into_inner());
        rows.insert(job.id.clone(), row);
        Ok(())
    }

    fn start_attempt(
        &self,
        id: &str,
        replica: &str,
        at: OffsetDateTime,
    ) -> Result<u32, StoreError> {
        self.with_row(id, |row| {
            let r = &mut row.record;
            r.attempt += 1;
            r.started_at = Some(at);
            r.replica = Some(replica.to_string());
            r.state = RecordState::Running;
            r.attempt
        })
    }

    fn requeue(&self, id: &str) -> Result<(), StoreError> {
        self.with_row(id, |row| row.record.state = RecordState::Queued)
    }

    fn finish(
        &self,
        id: &str,
        finished: &Finished,
        result: Option<&[u8]>,
    ) -> Result<(), StoreError> {
        self.with_row(id, |row| {
            row.record.state = RecordState::Finished(finished.clone());
            row.input = None;
            row.result = result.map(Bytes::copy_from_slice);
        })
    }

    fn expire(&self, id: &str, reason: ExpiryReason, at: OffsetDateTime) -> Result<(), StoreError> {
        self.with_row(id, |row| {
            row.record.state = RecordState::Expired { reason, at };
            row.input = None;
            row.result = None;
        })
    }

    fn remove(&self, id: &str) -> Result<(), StoreError> {
        let mut rows = self.rows.lock().unwrap_or_else(|e| e.into_inner());
        rows.remove(id);
        Ok(())
    }

    fn get(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        let rows = self.rows.lock().unwrap_or_else(|e| e.into_inner());
        Ok(rows.get(id).map(|row| row.record.clone()))
    }

    fn all(&self) -> Result<Vec<JobRecord>, StoreError> {
        let rows = self.rows.lock().unwrap_or_else(|e| e.into_inner());
        let mut all: Vec<JobRecord> = rows.values().map(|row| row.record.clone()).collect();
        all.sort_by(|a, b| (a.created_at, &a.id).cmp(&(b.created_at, &b.id)));
        Ok(all)
    }

    fn input(&self, id: &str) -> Result<Option<Input>, StoreError> {
        let rows = self.rows.lock().unwrap_or_else(|e| e.into_inner());
        Ok(rows.get(id).and_then(|row| row.input.clone()))
    }

    fn result(&self, id: &str) -> Result<Option<ResultBody>, StoreError> {
        let rows = self.rows.lock().unwrap_or_else(|e| e.into_inner());
        Ok(rows
            .get(id)
            .and_then(|row| row.result.clone())
            .map(ResultBody::Bytes))
    }
}

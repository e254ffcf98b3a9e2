//! [`PgStore`]: the job store of `--database-url postgres://…`, in a PostgreSQL database.
//!
//! - `jobs`: one row per job, the same columns as the SQLite store's
//!   ([`super::columns`]); `job_resources`: the parts of a multipart glTF upload;
//!   `job_chunks`: a job's input body and rendered result in 1 MiB rows ([`chunks`]), so
//!   that no value is larger than a chunk and a result streams back one chunk at a time.
//! - The schema is migrated at start ([`schema`]).
//! - The queue every replica on the database shares ([`super::SharedQueue`]: claims under a
//!   lease, fenced by the attempt, `LISTEN/NOTIFY`) is [`queue`]; the `Idempotency-Key`s
//!   they share (one job per key, a unique index) are [`keys`].
//! - Every call takes a pooled synchronous connection ([`pool`]) and commits before it
//!   returns; the manager runs the calls on tokio's blocking threads, as for SQLite. A
//!   finished job's result chunks are written in the transaction that marks it finished, so
//!   a row never points at a partial result.
//!
//! Why the synchronous `postgres` client: [`JobStore`] is synchronous and called on blocking
//! threads, so a blocking client keeps each call a plain function (the conformance suite
//! calls it without a runtime, like the other stores); it is `tokio-postgres` underneath.

mod chunks;
mod keys;
mod pool;
mod queue;
mod schema;
#[cfg(test)]
mod tests;

use std::sync::Arc;
use std::time::Duration;

use bytes::Bytes;
use postgres::Row;
use time::OffsetDateTime;

use self::chunks::{ChunkReader, Part};
use self::pool::{Pool, Prepared as _};
use super::columns::{NewRow, RECORD_COLUMNS, damaged, nanos, record_columns, recovered_input};
use super::packing;
use super::{
    Finished, JobRecord, JobStore, NewJob, RecordTicket, ResultBody, SharedQueue, StoreError,
    problem_to_json,
};
use crate::pipeline::{Input, Resources};
use crate::service::jobs::model::ExpiryReason;

/// The most connections one process opens (the blocking threads that use them at once are
/// the workers, the requests recording jobs and the results streaming).
const MAX_CONNECTIONS: usize = 16;

/// The lease of a claimed job unless [`PgStore::with_lease`] says otherwise (`--lease-s`'s
/// default).
const DEFAULT_LEASE: Duration = Duration::from_secs(30);

/// Job records, inputs and results in one PostgreSQL database.
pub struct PgStore {
    pool: Arc<Pool>,
    /// The lease a claimed job holds before another replica may take it over (queue.rs).
    lease: Duration,
    /// Whether this role may write [`FLUSH_WAL`]'s message: then a small job's record commits
    /// without waiting for the WAL's flush and [`JobStore::wait_recorded`] flushes it, so the
    /// job computes while the disk writes ([`JobStore::insert_committed`]).
    flush_by_message: bool,
}

impl PgStore {
    /// Connects to `url` and migrates its schema. Blocks: call it on a blocking thread.
    pub fn connect(url: &str) -> Result<Self, StoreError> {
        let pool = Pool::new(url, MAX_CONNECTIONS)?;
        schema::migrate(pool.get()?.client())?;
        let flush_by_message = may_flush_by_message(pool.get()?.client());
        Ok(Self {
            pool: Arc::new(pool),
            lease: DEFAULT_LEASE,
            flush_by_message,
        })
    }

    /// The store with claimed jobs leased for `lease` (`--lease-s`).
    pub fn with_lease(self, lease: Duration) -> Self {
        Self { lease, ..self }
    }

    /// [`JobStore::insert`]; with `relaxed`, a job recorded by the one statement commits
    /// without waiting for the WAL's flush ([`RecordTicket::WalFlush`]).
    fn insert_with(&self, job: &NewJob, relaxed: bool) -> Result<RecordTicket, StoreError> {
        let row = NewRow::of(job)?;
        let (first_chunk, more_chunks) = chunks::first_and_rest(&job.input.body);
        let (first_packed, first_zstd) = match first_chunk {
            Some(chunk) => {
                let (packed, zstd) = packing::pack(chunk)?;
                (Some(packed), zstd)
            }
            None => (None, false),
        };
        let one_statement = more_chunks.is_empty() && job.input.resources.is_empty();
        // A transaction of several statements commits as the session does (`$18` null).
        let relaxed = relaxed && one_statement;
        let values: &[&(dyn postgres::types::ToSql + Sync)] = &[
            &job.id,
            &job.kind.name(),
            &row.params,
            &job.accept,
            &nanos(job.created_at),
            &row.started_ns,
            &row.attempt,
            &row.replica,
            &row.state,
            &job.input.format.name(),
            &job.idempotency.as_ref().map(|k| &k.key),
            &job.idempotency.as_ref().map(|k| &k.fingerprint),
            &job.cost.map(|c| c.min(i64::MAX as u64) as i64),
            &self.lease.as_secs_f64(),
            &first_packed.as_deref(),
            &first_zstd,
            &queue::CHANNEL,
            &relaxed.then_some("off"),
        ];
        let mut client = self.pool.get()?;
        if one_statement {
            // A small upload: one statement, its own transaction, one round trip.
            client
                .execute(INSERT_JOB, values)
                .map_err(keys::insert_error)?;
            return Ok(if relaxed {
                RecordTicket::WalFlush
            } else {
                RecordTicket::OnDisk
            });
        }
        let mut transaction = client.transaction()?;
        // A key another job has (another replica's) is KeyTaken (keys.rs).
        transaction
            .execute(INSERT_JOB, values)
            .map_err(keys::insert_error)?;
        chunks::write_from(&mut transaction, &job.id, Part::Input, 1, more_chunks)?;
        for (name, bytes) in job.input.resources.iter() {
            transaction.execute(
                "INSERT INTO job_resources (job_id, name, bytes) VALUES ($1, $2, $3)",
                &[&job.id, name, bytes],
            )?;
        }
        transaction.commit()?;
        Ok(RecordTicket::OnDisk)
    }

    /// Runs `statement` on job `id`; an id without a row is [`StoreError::Unknown`].
    fn update(
        &self,
        id: &str,
        statement: &str,
        values: &[&(dyn postgres::types::ToSql + Sync)],
    ) -> Result<(), StoreError> {
        if self.pool.get()?.execute(statement, values)? == 0 {
            return Err(StoreError::Unknown(id.to_string()));
        }
        Ok(())
    }

    /// Records the end of job `id` ([`JobStore::finish`]); with `attempt`, only while the
    /// job is running in that attempt (the fencing of queue.rs). `false`: no row was changed.
    fn finish_in(
        &self,
        id: &str,
        finished: &Finished,
        result: Option<&[u8]>,
        attempt: Option<u32>,
    ) -> Result<bool, StoreError> {
        let (stored, bytes) = match (&finished.result, result) {
            (Some(r), Some(bytes)) => (
                Some(serde_json::to_string(r).map_err(|e| damaged(id, e))?),
                Some(bytes),
            ),
            _ => (None, None),
        };
        let error = finished.error.as_ref().map(problem_to_json);
        let mut client = self.pool.get()?;
        let mut transaction = client.transaction()?;
        // Fenced: only while the row is in `attempt` and running (queue.rs). One statement
        // ends the job and drops its input, any earlier result and its resources. A
        // reproducible end (`$8`) commits with `synchronous_commit` off: visible to every
        // replica at its commit, flushed by PostgreSQL's WAL writer right after (within
        // `3 * wal_writer_delay`); a database crash before that forgets the end, and the job,
        // running under an expired lease, runs again. Any other keeps the session's setting.
        let fence = attempt.map(i64::from);
        let updated: i64 = transaction
            .query_one(
                "WITH commit_mode AS (SELECT set_config('synchronous_commit', CASE WHEN $8 \
                 THEN 'off' ELSE current_setting('synchronous_commit') END, true) AS mode), \
                 finished AS (UPDATE jobs SET state = $2, finished_ns = $3, error = $4, \
                 result = $5, output_bytes = $6, input_format = NULL, lease_until = NULL \
                 FROM commit_mode WHERE id = $1 AND commit_mode.mode IS NOT NULL AND \
                 ($7::bigint IS NULL OR (attempt = $7 AND state = 'running')) \
                 RETURNING id), \
                 dropped_chunks AS (DELETE FROM job_chunks WHERE job_id IN \
                 (SELECT id FROM finished)), \
                 dropped_resources AS (DELETE FROM job_resources WHERE job_id IN \
                 (SELECT id FROM finished)) \
                 SELECT count(*) FROM finished",
                &[
                    &id,
                    &finished.status.name(),
                    &nanos(finished.at),
                    &error,
                    &stored,
                    &(finished.output_bytes as i64),
                    &fence,
                    &finished.reproducible(),
                ],
            )?
            .try_get(0)?;
        if updated == 0 {
            return Ok(false);
        }
        if let Some(bytes) = bytes {
            chunks::write(&mut transaction, id, Part::Result, bytes)?;
        }
        transaction.commit()?;
        Ok(true)
    }
}

/// A new job's row (`$1` to `$14`: id, kind, params, accept, created (ns), started (ns),
/// attempt, replica, state, input format, idempotency key and fingerprint, cost, lease in
/// seconds for a job recorded running) with its upload's first chunk (`$15` packed, `$16`
/// whether a zstd frame; none for an empty upload) and, for a queued job, the notification on
/// `$17` ([`queue::CHANNEL`]) that wakes the replicas' workers when it commits: one
/// statement, so a small job's record is one round trip to the database, not five (begin,
/// row, chunk, notify, commit). `$18`: the `synchronous_commit` of the statement's own
/// transaction (`'off'`: its commit does not wait for the WAL's flush, [`FLUSH_WAL`] does),
/// null for the session's.
const INSERT_JOB: &str = "WITH job AS (INSERT INTO jobs (id, kind, params, accept, created_ns, \
     started_ns, attempt, replica, state, input_format, idempotency_key, fingerprint, cost, \
     lease_until) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, \
     CASE WHEN $9 = 'running' THEN now() + $14::float8 * interval '1 second' END) \
     RETURNING id, state), \
     first_chunk AS (INSERT INTO job_chunks (job_id, part, seq, bytes, zstd) \
     SELECT id, 'input', 0, $15, $16 FROM job WHERE $15::bytea IS NOT NULL) \
     SELECT set_config('synchronous_commit', coalesce($18::text, \
     current_setting('synchronous_commit')), true), \
     (SELECT pg_notify($17, '') FROM job WHERE state = 'queued')";

/// Flushes the WAL through everything committed before it: a transactional logical
/// decoding message (`pg_logical_emit_message`, which PostgreSQL lets every role call by
/// default; checked at `wal_level = replica`; a logical decoding plugin that reads messages
/// sees it under the prefix `beltrami.flush`) gives the statement's transaction a WAL record, so
/// its commit waits for the flush up to itself (under the session's `synchronous_commit`),
/// which covers the earlier commits. One round trip with no row written.
const FLUSH_WAL: &str = "SELECT pg_logical_emit_message(true, 'beltrami.flush', '')";

/// Whether this connection's role may run [`FLUSH_WAL`] (a rolled-back probe: nothing is
/// written). A role without it records every job durably at its commit instead.
fn may_flush_by_message(client: &mut postgres::Client) -> bool {
    let probe = (|| {
        let mut transaction = client.transaction()?;
        transaction.execute(FLUSH_WAL, &[])?;
        transaction.rollback()
    })();
    if let Err(e) = &probe {
        tracing::warn!(error = %e, "pg_logical_emit_message is not allowed: every job's record \
            waits for its WAL flush before the job is queued");
    }
    probe.is_ok()
}

/// A [`JobRecord`] from a row of [`RECORD_COLUMNS`].
fn record_from_row(row: &Row) -> Result<JobRecord, StoreError> {
    record_columns!(row, try_get).into_record()
}

impl JobStore for PgStore {
    fn durable(&self) -> bool {
        true
    }

    fn shared(&self) -> Option<&dyn SharedQueue> {
        Some(self)
    }

    fn check(&self) -> Result<(), StoreError> {
        self.pool.get()?.client().simple_query("SELECT 1")?;
        Ok(())
    }

    fn insert(&self, job: &NewJob) -> Result<(), StoreError> {
        self.insert_with(job, false).map(|_| ())
    }

    /// A small job's record commits without waiting for the WAL's flush where the role may
    /// flush it by [`FLUSH_WAL`]; a larger one (its transaction) commits as `insert` does.
    fn insert_committed(&self, job: &NewJob) -> Result<RecordTicket, StoreError> {
        self.insert_with(job, self.flush_by_message)
    }

    fn wait_recorded(&self, ticket: RecordTicket) -> Result<(), StoreError> {
        match ticket {
            RecordTicket::WalFlush => {
                self.pool.get()?.execute(FLUSH_WAL, &[])?;
                Ok(())
            }
            RecordTicket::OnDisk | RecordTicket::Commit(_) => Ok(()),
        }
    }

    fn start_attempt(
        &self,
        id: &str,
        replica: &str,
        at: OffsetDateTime,
    ) -> Result<u32, StoreError> {
        let row = self.pool.get()?.query_opt(
            "UPDATE jobs SET state = 'running', attempt = attempt + 1, started_ns = $2, \
             replica = $3, lease_until = now() + $4::float8 * interval '1 second' WHERE id = $1 \
             RETURNING attempt",
            &[&id, &nanos(at), &replica, &self.lease.as_secs_f64()],
        )?;
        let row = row.ok_or_else(|| StoreError::Unknown(id.to_string()))?;
        let attempt: i64 = row.try_get(0)?;
        u32::try_from(attempt).map_err(|e| damaged(id, e))
    }

    fn requeue(&self, id: &str) -> Result<(), StoreError> {
        self.update(id, "UPDATE jobs SET state = 'queued' WHERE id = $1", &[&id])
    }

    fn finish(
        &self,
        id: &str,
        finished: &Finished,
        result: Option<&[u8]>,
    ) -> Result<(), StoreError> {
        if self.finish_in(id, finished, result, None)? {
            Ok(())
        } else {
            Err(StoreError::Unknown(id.to_string()))
        }
    }

    fn expire(&self, id: &str, reason: ExpiryReason, at: OffsetDateTime) -> Result<(), StoreError> {
        let mut client = self.pool.get()?;
        let mut transaction = client.transaction()?;
        transaction.execute(
            "UPDATE jobs SET state = 'expired', expiry_reason = $2, finished_ns = $3, \
             error = NULL, result = NULL, input_format = NULL WHERE id = $1",
            &[&id, &reason.name(), &nanos(at)],
        )?;
        transaction.execute("DELETE FROM job_chunks WHERE job_id = $1", &[&id])?;
        transaction.execute("DELETE FROM job_resources WHERE job_id = $1", &[&id])?;
        transaction.commit()?;
        Ok(())
    }

    fn remove(&self, id: &str) -> Result<(), StoreError> {
        // Its chunks and resources go with it (ON DELETE CASCADE).
        self.pool
            .get()?
            .execute("DELETE FROM jobs WHERE id = $1", &[&id])?;
        Ok(())
    }

    fn get(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        let row = self.pool.get()?.query_opt(
            &format!("SELECT {RECORD_COLUMNS} FROM jobs WHERE id = $1"),
            &[&id],
        )?;
        row.as_ref().map(record_from_row).transpose()
    }

    fn all(&self) -> Result<Vec<JobRecord>, StoreError> {
        let rows = self.pool.get()?.query(
            &format!("SELECT {RECORD_COLUMNS} FROM jobs ORDER BY created_ns, id"),
            &[],
        )?;
        rows.iter().map(record_from_row).collect()
    }

    fn input(&self, id: &str) -> Result<Option<Input>, StoreError> {
        let mut client = self.pool.get()?;
        let row = client.query_opt("SELECT input_format FROM jobs WHERE id = $1", &[&id])?;
        let Some(Some(format)) = row
            .map(|row| row.try_get::<_, Option<String>>(0))
            .transpose()?
        else {
            return Ok(None);
        };
        let body = chunks::read_all(&mut client, id, Part::Input)?;
        let resources: Resources = client
            .query(
                "SELECT name, bytes FROM job_resources WHERE job_id = $1",
                &[&id],
            )?
            .iter()
            .map(|row| Ok((row.try_get(0)?, row.try_get(1)?)))
            .collect::<Result<_, StoreError>>()?;
        recovered_input(id, &format, body, resources).map(Some)
    }

    fn result(&self, id: &str) -> Result<Option<ResultBody>, StoreError> {
        let row = self
            .pool
            .get()?
            .query_opt("SELECT result IS NOT NULL FROM jobs WHERE id = $1", &[&id])?;
        if row.map(|row| row.try_get::<_, bool>(0)).transpose()? != Some(true) {
            return Ok(None);
        }
        Ok(Some(ResultBody::Stream(Box::new(ChunkReader {
            pool: self.pool.clone(),
            id: id.to_string(),
            next_seq: 0,
            chunk: Bytes::new(),
        }))))
    }
}

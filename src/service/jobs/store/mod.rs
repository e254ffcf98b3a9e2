//! The job store: one interface ([`JobStore`]) over what a job's record holds (its parameters,
//! input, state, attempts and result), with three implementations chosen at start:
//!
//! - [`MemoryStore`] (no `--data-dir`): records in a map; nothing survives the process, and
//!   the job manager keeps the engine result in memory instead of a rendered one, as before;
//! - [`SqliteStore`] (`--data-dir DIR`): SQLite in WAL mode in `DIR`, each write on disk
//!   before it returns (fsyncs shared by writes committed together, `group_commit.rs`),
//!   results in files beside it, so accepted work survives a crash ([`super::durable`]);
//! - [`PgStore`] (`--database-url postgres://…`): the same records in PostgreSQL, inputs and
//!   results in 1 MiB chunk rows.
//!
//! The registry of live jobs (cancellation flags, progress, waiters, engine results) stays in
//! the manager; a store keeps what a restart needs. Its calls block (disk I/O): the manager runs
//! them on tokio's blocking threads when [`JobStore::durable`], never on a runtime thread.
//! Every implementation passes one conformance suite (`tests.rs`; PostgreSQL on a server the
//! tests start, `test_postgres.rs`). The two SQL stores decode rows alike (`columns.rs`).

mod checkpointer;
mod columns;
mod group_commit;
mod memory;
mod packing;
mod postgres;
mod shared;
mod sqlite;
#[cfg(test)]
pub(crate) mod test_postgres;
#[cfg(test)]
mod tests;

use std::collections::HashSet;
use std::sync::Mutex;

use serde::{Deserialize, Serialize};
use serde_json::Value;
use time::OffsetDateTime;

pub use self::memory::MemoryStore;
pub use self::postgres::PgStore;
pub use self::shared::{ClaimFilter, Claimed, Lease, SharedQueue};
pub use self::sqlite::SqliteStore;
use crate::pipeline::Input;
use crate::service::jobs::model::{ExpiryReason, JobKind, JobStatus};
use crate::service::problem::Problem;

/// What a job's parameters were parsed from: the route's query pairs and the upload's format
/// name (the mesh format, or a field route's `png`/`npy`/`json`), so that a restarted process
/// parses the same [`crate::pipeline::Task`] with the route's own parser.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct StoredParams {
    pub query: Vec<(String, String)>,
    pub format: String,
}

/// An `Idempotency-Key` and the fingerprint (SHA-256, hex) of the request that first sent
/// it: a later request with the key and the same fingerprint is answered with the same job.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IdempotencyKey {
    pub key: String,
    pub fingerprint: String,
}

/// A job as it is first recorded (a promise: a 202 leaves only after this is committed).
#[derive(Debug, Clone)]
pub struct NewJob {
    pub id: String,
    pub kind: JobKind,
    pub params: StoredParams,
    /// The `Accept` of the `POST`: the representation the stored result is rendered as.
    pub accept: Option<String>,
    pub created_at: OffsetDateTime,
    pub input: Input,
    /// `Some` when the job already runs (its wait expired while computing): the attempt it is
    /// in, when that attempt started, and on which replica.
    pub running: Option<(u32, OffsetDateTime, String)>,
    /// The request's `Idempotency-Key`, if it sent one.
    pub idempotency: Option<IdempotencyKey>,
    /// Its cost (estimated peak bytes x steps, [`crate::service::jobs`]'s lanes), for a
    /// shared queue's claims to take small jobs first; `None` where it is not known.
    pub cost: Option<u64>,
}

/// A finished job's record: its final status, its problem or its rendered result.
#[derive(Debug, Clone, PartialEq)]
pub struct Finished {
    pub status: JobStatus,
    pub at: OffsetDateTime,
    pub error: Option<Problem>,
    pub result: Option<StoredResult>,
    /// The engine result's estimated size, counted against `--result-memory-bytes` as before.
    pub output_bytes: usize,
}

impl Finished {
    /// Whether running the job again reproduces this end (it succeeded, with the same bytes, or
    /// failed on its input or its time limit), so that its record need not wait for the disk
    /// before the job reads as ended: a crash of the machine (not of the process: the kernel
    /// keeps the write) in the few milliseconds before the fsync or WAL flush that follows at
    /// once forgets the end, and the recovery runs the job again. A cancellation is a
    /// client's choice that no run reproduces: it waits for the disk.
    pub fn reproducible(&self) -> bool {
        matches!(self.status, JobStatus::Succeeded | JobStatus::Failed)
    }
}

/// A stored rendered result: its representation (as `Representation`'s debug name, compared
/// with what a later `Accept` asks for), the response headers that go with it and its length.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct StoredResult {
    pub representation: String,
    /// The result of a JSON complex on a mesh route (whose offers differ from a mesh's).
    pub complex: bool,
    /// Header name and value pairs (`content-type` first).
    pub headers: Vec<(String, String)>,
    pub len: u64,
}

/// Where a job's record stands.
#[derive(Debug, Clone, PartialEq)]
pub enum RecordState {
    Queued,
    /// An attempt started and has not finished (after a crash: it was interrupted).
    Running,
    Finished(Finished),
    /// Removed after it finished; the id answers 410 with the reason.
    Expired {
        reason: ExpiryReason,
        at: OffsetDateTime,
    },
}

/// A job's record, without its input and result bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct JobRecord {
    pub id: String,
    pub kind: JobKind,
    pub params: StoredParams,
    pub accept: Option<String>,
    pub created_at: OffsetDateTime,
    pub started_at: Option<OffsetDateTime>,
    /// Attempts started.
    pub attempt: u32,
    pub replica: Option<String>,
    pub idempotency: Option<IdempotencyKey>,
    pub state: RecordState,
}

/// A stored result's bytes, to stream.
pub enum ResultBody {
    Bytes(bytes::Bytes),
    File(std::fs::File),
    /// Read on a blocking thread (it fetches from a database as it goes).
    Stream(Box<dyn std::io::Read + Send>),
}

/// A store failure (disk full, I/O, a damaged database, an unreachable server).
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("SQLite: {0}")]
    Sqlite(#[from] rusqlite::Error),
    #[error("PostgreSQL: {}", with_causes(.0))]
    Postgres(#[from] ::postgres::Error),
    #[error("PostgreSQL: no connection free within {0:?}")]
    Busy(std::time::Duration),
    #[error("I/O: {0}")]
    Io(#[from] std::io::Error),
    #[error("damaged record of job {id}: {what}")]
    Damaged { id: String, what: String },
    #[error("no job {0}")]
    Unknown(String),
    /// A new job's `Idempotency-Key` already names another job not expired (a replica on
    /// the same database recorded it first).
    #[error("the Idempotency-Key already names another job")]
    KeyTaken,
    #[error("a store task failed: {0}")]
    Task(String),
}

/// `error` followed by the errors under it: a `postgres::Error` names only its kind ("error
/// connecting to server", "db error"), and what happened ("Connection refused", the server's
/// message) is its source.
fn with_causes(error: &dyn std::error::Error) -> String {
    let mut text = error.to_string();
    let mut cause = error.source();
    while let Some(e) = cause {
        text.push_str(": ");
        text.push_str(&e.to_string());
        cause = e.source();
    }
    text
}

/// What [`JobStore::wait_recorded`] waits on.
#[derive(Debug, Clone, Copy, Default)]
pub enum RecordTicket {
    /// Nothing (the default): the record was on disk at its commit, or nothing was recorded.
    #[default]
    OnDisk,
    /// The SQLite store's commit number, which its group commit's fsync covers.
    Commit(u64),
    /// A PostgreSQL commit that did not wait for its WAL flush: any later flush covers it
    /// (the WAL is written in order).
    WalFlush,
}

impl RecordTicket {
    /// Whether there is anything to wait for.
    pub(super) fn pending(self) -> bool {
        !matches!(self, Self::OnDisk)
    }
}

/// The operations on job records. Every method commits before it returns (for the durable
/// store: on disk, fsynced).
pub trait JobStore: Send + Sync {
    /// Whether records survive the process (and calls block on disk I/O).
    fn durable(&self) -> bool;
    /// Records a new job with its input.
    fn insert(&self, job: &NewJob) -> Result<(), StoreError>;
    /// [`Self::insert`] in two steps: commits the record (visible to this store's later
    /// writes, ordered before them) and returns what [`Self::wait_recorded`] takes to return
    /// once the record is on disk. Lets a job start computing while its record's fsync runs;
    /// the 202 still waits for it. By default the whole insert, and nothing to wait for.
    fn insert_committed(&self, job: &NewJob) -> Result<RecordTicket, StoreError> {
        self.insert(job).map(|()| RecordTicket::default())
    }
    /// Returns once the record that `ticket` names is on disk (see [`Self::insert_committed`]).
    fn wait_recorded(&self, ticket: RecordTicket) -> Result<(), StoreError> {
        let _ = ticket;
        Ok(())
    }
    /// Marks the start of an attempt (state running, `attempt` + 1) and returns its number.
    fn start_attempt(&self, id: &str, replica: &str, at: OffsetDateTime)
    -> Result<u32, StoreError>;
    /// Puts a running job back in the queue (a shutdown interrupted it).
    fn requeue(&self, id: &str) -> Result<(), StoreError>;
    /// Records the end of a job, with its rendered result's bytes when it has one (written
    /// completely before the record points at them); the input is dropped.
    fn finish(
        &self,
        id: &str,
        finished: &Finished,
        result: Option<&[u8]>,
    ) -> Result<(), StoreError>;
    /// Drops a finished job's result and keeps its id as expired, for the 410.
    fn expire(&self, id: &str, reason: ExpiryReason, at: OffsetDateTime) -> Result<(), StoreError>;
    /// Forgets a job entirely (a job the queue refused, a tombstone a day old).
    fn remove(&self, id: &str) -> Result<(), StoreError>;
    fn get(&self, id: &str) -> Result<Option<JobRecord>, StoreError>;
    /// Every record, oldest first (what a restart recovers).
    fn all(&self) -> Result<Vec<JobRecord>, StoreError>;
    /// The input of a job that has not finished.
    fn input(&self, id: &str) -> Result<Option<Input>, StoreError>;
    /// The stored result of a succeeded job.
    fn result(&self, id: &str) -> Result<Option<ResultBody>, StoreError>;
    /// The queue this store shares with other replicas, if it has one (PostgreSQL's): jobs
    /// are then claimed from it, not recovered at start ([`SharedQueue`]).
    fn shared(&self) -> Option<&dyn SharedQueue> {
        None
    }
    /// Whether the store answers now (for `/readyz`): a database server must be reachable.
    fn check(&self) -> Result<(), StoreError> {
        Ok(())
    }
}

/// A problem as a store keeps it: its JSON body (type, title, status, detail, members).
pub(crate) fn problem_to_json(problem: &Problem) -> String {
    problem.body().to_string()
}

/// The problem of [`problem_to_json`]'s text.
pub(crate) fn problem_from_json(text: &str) -> Option<Problem> {
    let Value::Object(mut body) = serde_json::from_str::<Value>(text).ok()? else {
        return None;
    };
    let status = axum::http::StatusCode::from_u16(body.remove("status")?.as_u64()? as u16).ok()?;
    let slug = body
        .remove("type")?
        .as_str()?
        .strip_prefix("/problems/")?
        .to_string();
    let title = body.remove("title")?.as_str()?.to_string();
    let detail = body.remove("detail")?.as_str()?.to_string();
    let retry_after = body.get("retry_after").and_then(Value::as_u64);
    let mut problem = Problem::new(status, intern(&slug), intern(&title), detail);
    problem.extensions = body;
    problem.retry_after = retry_after;
    Some(problem)
}

/// `text` as a `&'static str` ([`Problem`]'s slug and title are static). Slugs and titles are
/// the service's own constants, a few dozen in all, so each distinct one is leaked once.
fn intern(text: &str) -> &'static str {
    static INTERNED: Mutex<Option<HashSet<&'static str>>> = Mutex::new(None);
    let mut set = INTERNED.lock().unwrap_or_else(|e| e.into_inner());
    let set = set.get_or_insert_with(HashSet::new);
    match set.get(text) {
        Some(s) => s,
        None => {
            let s: &'static str = Box::leak(text.to_string().into_boxed_str());
            set.insert(s);
            s
        }
    }
}

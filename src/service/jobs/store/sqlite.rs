//! [`SqliteStore`]: the durable embedded store of `--data-dir DIR`.
//!
//! - `DIR/jobs.sqlite3`: one row per job (parameters, input, state, attempts, problem, the
//!   stored result's description) and the parts of a multipart glTF upload in
//!   `job_resources`; WAL mode, and every write but an attempt's start and a job's
//!   reproducible end returns only once its commit is on disk, as with `synchronous=FULL`: the
//!   WAL's fsync is shared by the writes that commit together ([`super::group_commit`]).
//! - an upload up to [`PACKED_BLOB_BYTES`] and a result in its row are stored packed
//!   ([`super::packing`]: zstd frames where smaller), so that the WAL, its fsyncs and the
//!   checkpoint's copy carry about a third of a small job's bytes;
//! - a succeeded job's rendered result: up to [`INLINE_RESULT_BYTES`] in its row (committed
//!   with the job's end, one fsync); a larger one in `DIR/results/{id}`, written to
//!   `{id}.tmp`, fsynced, renamed and the directory fsynced *before* the row that points at it
//!   is committed, so a row never points at a partial file, and streamed from the file, never
//!   held.
//! - An attempt's start does not wait for the fsync: it survives the process (a `kill -9`, a
//!   crash: the data is in the kernel), which is what `--max-attempts` counts; a power loss
//!   may forget the last start, so the job runs again with its attempt one lower. The next
//!   write's fsync covers it (the WAL is written in order).
//! - A job's end that a rerun reproduces ([`super::Finished::reproducible`]: succeeded or
//!   failed, not cancelled) returns once committed, and an fsync covers it within 20 ms (the
//!   next durable write's, else the store's flusher thread runs one): the job reads as ended
//!   one fsync (0.2 to 4 ms on this project's VM) sooner, and a job costs one device flush, not two. A
//!   `kill -9` keeps it (the kernel has it); a power loss in that window may forget it, and the
//!   restart then runs the job again to the same bytes.
//!
//! One connection behind a mutex: writes are short (the result file is written outside it, the
//! WAL's fsync after it, the checkpoint on a thread of its own: [`super::checkpointer`]) and
//! SQLite serialises writers anyway. Times are Unix nanoseconds.

use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use bytes::Bytes;
use rusqlite::{Connection, OptionalExtension, Row, params};
use time::OffsetDateTime;

use super::checkpointer::{BACKSTOP_WAL_BYTES, Checkpointer, RESTART_WAL_BYTES};
use super::columns::{NewRow, RECORD_COLUMNS, damaged, nanos, record_columns, recovered_input};
use super::group_commit::GroupCommit;
use super::packing::{pack, unpack};
use super::{
    Finished, JobRecord, JobStore, NewJob, RecordTicket, ResultBody, StoreError, problem_to_json,
};
use crate::pipeline::{Input, Resources};
use crate::service::jobs::model::ExpiryReason;

/// The schema; `user_version` counts its versions (migrations go below it as they come).
const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    params TEXT NOT NULL,
    accept TEXT,
    created_ns INTEGER NOT NULL,
    started_ns INTEGER,
    attempt INTEGER NOT NULL DEFAULT 0,
    replica TEXT,
    state TEXT NOT NULL,
    finished_ns INTEGER,
    error TEXT,
    result TEXT,
    output_bytes INTEGER NOT NULL DEFAULT 0,
    expiry_reason TEXT,
    input_format TEXT,
    input BLOB,
    idempotency_key TEXT,
    fingerprint TEXT,
    result_bytes BLOB,
    input_zstd INTEGER NOT NULL DEFAULT 0,
    result_zstd INTEGER NOT NULL DEFAULT 0
);
CREATE TABLE IF NOT EXISTS job_resources (
    job_id TEXT NOT NULL,
    name TEXT NOT NULL,
    bytes BLOB NOT NULL,
    PRIMARY KEY (job_id, name)
);
PRAGMA user_version = 3;
";

/// The schema's version ([`SCHEMA`] sets it).
const SCHEMA_VERSION: i64 = 3;

/// `(n, statements)`: what brings a database of version `n` to `n + 1`, for the versions
/// before [`SCHEMA_VERSION`]: version 1 kept every result in a file; version 2 stored every blob
/// as it came (its rows read as unpacked: the flags' default).
const MIGRATIONS: [(i64, &str); 2] = [
    (1, "ALTER TABLE jobs ADD COLUMN result_bytes BLOB;"),
    (
        2,
        "ALTER TABLE jobs ADD COLUMN input_zstd INTEGER NOT NULL DEFAULT 0; \
         ALTER TABLE jobs ADD COLUMN result_zstd INTEGER NOT NULL DEFAULT 0;",
    ),
];

/// Inputs and inline results up to this size are stored packed ([`super::packing`]: a zstd
/// frame when smaller, flags `input_zstd` and `result_zstd`): the WAL, its fsyncs and the
/// checkpoint's copy then carry about a third of the bytes of a small job. Larger inputs are
/// stored as they came (compressing them would delay their 202 by ~2.5 ms a MB), and
/// unpacking never allocates more.
const PACKED_BLOB_BYTES: usize = 16 << 20;

/// The page size of a new database. Its rows carry inputs and results of hundreds of kB: at
/// SQLite's default 4 KiB a 354 kB result is 89 WAL frames (two `pwrite`s and a checksum
/// each, then the checkpoint's copy); at 32 KiB, 12. Measured in a model of a 1k-vertex
/// job's writes (Python's `sqlite3`): 2.5-3.0 ms CPU a job at 4 KiB, 1.4-1.8 ms at 32 or
/// 64 KiB (benches/README.md, job stores).
const PAGE_BYTES: i64 = 32 * 1024;

/// Results up to this size are kept in their job's row rather than in a file: a promised
/// small job then costs three commits (accepted, started, finished) and no file fsyncs.
/// Larger ones go to files, streamed in chunks.
pub const INLINE_RESULT_BYTES: usize = 1 << 20;

/// Job records in SQLite, results in files, under one directory.
pub struct SqliteStore {
    /// The store's one connection (the checkpointer locks it for its short second pass).
    connection: Arc<Mutex<Connection>>,
    /// The fsyncs of the WAL that the durable writes wait for.
    pub(super) group_commit: GroupCommit,
    /// Copies the WAL into the database off the connection's lock.
    pub(super) checkpointer: Checkpointer,
    results: PathBuf,
}

impl SqliteStore {
    /// Opens (or creates) the store in `dir`, and removes result files a crash left half
    /// written.
    pub fn open(dir: &Path) -> Result<Self, StoreError> {
        let results = dir.join("results");
        fs::create_dir_all(&results)?;
        let database = dir.join("jobs.sqlite3");
        let mut connection = Connection::open(&database)?;
        // Set before the first table: a new database only (an existing one keeps its own).
        connection.pragma_update(None, "page_size", PAGE_BYTES)?;
        let mode: String =
            connection.pragma_update_and_check(None, "journal_mode", "WAL", |r| r.get(0))?;
        if !mode.eq_ignore_ascii_case("wal") {
            return Err(StoreError::Io(std::io::Error::other(format!(
                "SQLite refused WAL mode (got {mode})"
            ))));
        }
        // Commits write the WAL without an fsync; the writes that must be on disk wait for
        // one of the group commit's ([`SqliteStore::write_durably`]).
        connection.pragma_update(None, "synchronous", "NORMAL")?;
        let page_bytes: i64 = connection.pragma_query_value(None, "page_size", |r| r.get(0))?;
        let frames = |bytes: i64| (bytes / page_bytes.max(1)).max(1);
        // The checkpointer keeps the WAL near RESTART_WAL_BYTES; SQLite's own checkpoint in
        // this connection's commits is the backstop should it fail.
        connection.pragma_update(None, "wal_autocheckpoint", frames(BACKSTOP_WAL_BYTES))?;
        connection.busy_timeout(std::time::Duration::from_secs(10))?;
        let version: i64 = connection.pragma_query_value(None, "user_version", |r| r.get(0))?;
        if version > SCHEMA_VERSION {
            return Err(StoreError::Io(std::io::Error::other(format!(
                "the data directory's schema is version {version}, newer than this build's \
                 {SCHEMA_VERSION}: run a newer beltrami"
            ))));
        }
        let transaction = connection.transaction()?;
        // A new database (version 0) gets the whole schema; an older one its migrations.
        transaction.execute_batch(SCHEMA)?;
        for (from, migration) in MIGRATIONS {
            if version != 0 && version <= from {
                transaction.execute_batch(migration)?;
            }
        }
        transaction.commit()?;
        for entry in fs::read_dir(&results)? {
            let path = entry?.path();
            if path.extension().is_some_and(|e| e == "tmp") {
                fs::remove_file(path)?;
            }
        }
        let connection = Arc::new(Mutex::new(connection));
        let checkpointer =
            Checkpointer::start(&database, connection.clone(), frames(RESTART_WAL_BYTES))?;
        let mut wal = database.into_os_string();
        wal.push("-wal");
        Ok(Self {
            connection,
            group_commit: GroupCommit::new(wal.into())?,
            checkpointer,
            results,
        })
    }

    fn connection(&self) -> std::sync::MutexGuard<'_, Connection> {
        self.connection.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn result_path(&self, id: &str) -> PathBuf {
        self.results.join(id)
    }

    /// Writes `bytes` as job `id`'s result file: a temporary file, fsynced, renamed, and the
    /// directory fsynced, so that the file is complete once the name exists.
    fn write_result(&self, id: &str, bytes: &[u8]) -> Result<(), StoreError> {
        let path = self.result_path(id);
        let temporary = path.with_extension("tmp");
        let mut file = fs::File::create(&temporary)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        drop(file);
        fs::rename(&temporary, &path)?;
        fs::File::open(&self.results)?.sync_all()?;
        Ok(())
    }

    fn remove_result(&self, id: &str) -> Result<(), StoreError> {
        match fs::remove_file(self.result_path(id)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e.into()),
            _ => Ok(()),
        }
    }

    /// Runs `write` in a transaction and commits it: its value and the commit's ticket for
    /// the [`GroupCommit`] (the commit is in the WAL, not yet fsynced). An error from `write`
    /// rolls its transaction back.
    fn commit<T>(
        &self,
        write: impl FnOnce(&rusqlite::Transaction<'_>) -> Result<T, StoreError>,
    ) -> Result<(T, u64), StoreError> {
        let mut connection = self.connection();
        let transaction = connection.transaction()?;
        let value = write(&transaction)?;
        transaction.commit()?;
        let ticket = self.group_commit.count_commit();
        self.checkpointer.committed();
        Ok((value, ticket))
    }

    /// [`Self::commit`]s `write` and returns once the commit is on disk (an fsync of the WAL
    /// shared with the writes that committed meanwhile).
    fn write_durably<T>(
        &self,
        write: impl FnOnce(&rusqlite::Transaction<'_>) -> Result<T, StoreError>,
    ) -> Result<T, StoreError> {
        let (value, ticket) = self.commit(write)?;
        self.group_commit.wait_on_disk(ticket)?;
        Ok(value)
    }

    /// [`Self::commit`]s `write` and returns without waiting for the disk: an fsync covers it
    /// within 20 ms ([`GroupCommit::flush_soon`]). For a job's reproducible end only.
    fn write_flushed_soon<T>(
        &self,
        write: impl FnOnce(&rusqlite::Transaction<'_>) -> Result<T, StoreError>,
    ) -> Result<T, StoreError> {
        let (value, ticket) = self.commit(write)?;
        self.group_commit.flush_soon(ticket);
        Ok(value)
    }

    /// Runs `statement` on job `id`, durably; an id without a row is [`StoreError::Unknown`].
    fn update(
        &self,
        id: &str,
        statement: &str,
        values: &[&dyn rusqlite::ToSql],
    ) -> Result<(), StoreError> {
        self.write_durably(|transaction| {
            if transaction.execute(statement, values)? == 0 {
                return Err(StoreError::Unknown(id.to_string()));
            }
            Ok(())
        })
    }
}

/// `bytes` as [`pack`] stores them, if at most [`PACKED_BLOB_BYTES`], else as they are.
fn pack_small(bytes: &[u8]) -> std::io::Result<(std::borrow::Cow<'_, [u8]>, bool)> {
    if bytes.len() > PACKED_BLOB_BYTES {
        return Ok((std::borrow::Cow::Borrowed(bytes), false));
    }
    pack(bytes)
}

/// A [`JobRecord`] from a row of [`RECORD_COLUMNS`].
fn record_from_row(row: &Row<'_>) -> Result<JobRecord, StoreError> {
    record_columns!(row, get).into_record()
}

impl JobStore for SqliteStore {
    fn durable(&self) -> bool {
        true
    }

    fn insert(&self, job: &NewJob) -> Result<(), StoreError> {
        let ticket = self.insert_committed(job)?;
        self.wait_recorded(ticket)
    }

    fn wait_recorded(&self, ticket: RecordTicket) -> Result<(), StoreError> {
        match ticket {
            RecordTicket::Commit(commit) => Ok(self.group_commit.wait_on_disk(commit)?),
            RecordTicket::OnDisk | RecordTicket::WalFlush => Ok(()),
        }
    }

    fn insert_committed(&self, job: &NewJob) -> Result<RecordTicket, StoreError> {
        let row = NewRow::of(job)?;
        // Before the connection's lock: compressing is most of an insert's own time.
        let (input, input_zstd) = pack_small(&job.input.body)?;
        let ((), commit) = self.commit(|transaction| {
            transaction.execute(
                "INSERT INTO jobs (id, kind, params, accept, created_ns, started_ns, attempt, \
             replica, state, input_format, input, idempotency_key, fingerprint, input_zstd) \
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14)",
                params![
                    job.id,
                    job.kind.name(),
                    row.params,
                    job.accept,
                    nanos(job.created_at),
                    row.started_ns,
                    row.attempt,
                    row.replica,
                    row.state,
                    job.input.format.name(),
                    &input[..],
                    job.idempotency.as_ref().map(|k| &k.key),
                    job.idempotency.as_ref().map(|k| &k.fingerprint),
                    input_zstd,
                ],
            )?;
            for (name, bytes) in job.input.resources.iter() {
                transaction.execute(
                    "INSERT INTO job_resources (job_id, name, bytes) VALUES (?1, ?2, ?3)",
                    params![job.id, name, bytes],
                )?;
            }
            Ok(())
        })?;
        Ok(RecordTicket::Commit(commit))
    }

    fn start_attempt(
        &self,
        id: &str,
        replica: &str,
        at: OffsetDateTime,
    ) -> Result<u32, StoreError> {
        // Not waiting for the disk: it survives the process, not a power loss (the module's
        // doc says why that is enough).
        let attempt = self
            .connection()
            .query_row(
                "UPDATE jobs SET state = 'running', attempt = attempt + 1, started_ns = ?2, \
                 replica = ?3 WHERE id = ?1 RETURNING attempt",
                params![id, nanos(at), replica],
                |row| row.get(0),
            )
            .optional()?
            .ok_or_else(|| StoreError::Unknown(id.to_string()))?;
        self.checkpointer.committed();
        Ok(attempt)
    }

    fn requeue(&self, id: &str) -> Result<(), StoreError> {
        self.update(
            id,
            "UPDATE jobs SET state = 'queued' WHERE id = ?1",
            params![id],
        )
    }

    fn finish(
        &self,
        id: &str,
        finished: &Finished,
        result: Option<&[u8]>,
    ) -> Result<(), StoreError> {
        // A large result's file first, complete and fsynced: the row may point at it only
        // once it is. A small one goes in the row, in the same commit.
        let (stored, inline, result_zstd) = match (&finished.result, result) {
            (Some(r), Some(bytes)) => {
                let (inline, zstd) = if bytes.len() <= INLINE_RESULT_BYTES {
                    let (packed, zstd) = pack_small(bytes)?;
                    (Some(packed), zstd)
                } else {
                    self.write_result(id, bytes)?;
                    (None, false)
                };
                let description = serde_json::to_string(r).map_err(|e| damaged(id, e))?;
                (Some(description), inline, zstd)
            }
            _ => (None, None, false),
        };
        let error = finished.error.as_ref().map(problem_to_json);
        let write = |transaction: &rusqlite::Transaction<'_>| {
            let updated = transaction.execute(
                "UPDATE jobs SET state = ?2, finished_ns = ?3, error = ?4, result = ?5, \
             output_bytes = ?6, result_bytes = ?7, result_zstd = ?8, input = NULL WHERE id = ?1",
                params![
                    id,
                    finished.status.name(),
                    nanos(finished.at),
                    error,
                    stored,
                    finished.output_bytes as i64,
                    inline.as_deref(),
                    result_zstd,
                ],
            )?;
            if updated == 0 {
                return Err(StoreError::Unknown(id.to_string()));
            }
            transaction.execute("DELETE FROM job_resources WHERE job_id = ?1", params![id])?;
            Ok(())
        };
        if finished.reproducible() {
            self.write_flushed_soon(write)
        } else {
            self.write_durably(write)
        }
    }

    fn expire(&self, id: &str, reason: ExpiryReason, at: OffsetDateTime) -> Result<(), StoreError> {
        self.write_durably(|transaction| {
            transaction.execute(
                "UPDATE jobs SET state = 'expired', expiry_reason = ?2, finished_ns = ?3, \
                 error = NULL, result = NULL, result_bytes = NULL, input = NULL WHERE id = ?1",
                params![id, reason.name(), nanos(at)],
            )?;
            transaction.execute("DELETE FROM job_resources WHERE job_id = ?1", params![id])?;
            Ok(())
        })?;
        // After the commit: a crash in between leaves a file no row points at, removed at the
        // next expiry of that id or left (never served).
        self.remove_result(id)
    }

    fn remove(&self, id: &str) -> Result<(), StoreError> {
        self.write_durably(|transaction| {
            transaction.execute("DELETE FROM jobs WHERE id = ?1", params![id])?;
            transaction.execute("DELETE FROM job_resources WHERE job_id = ?1", params![id])?;
            Ok(())
        })?;
        self.remove_result(id)
    }

    fn get(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        let connection = self.connection();
        let mut statement = connection
            .prepare_cached(&format!("SELECT {RECORD_COLUMNS} FROM jobs WHERE id = ?1"))?;
        let mut rows = statement.query(params![id])?;
        match rows.next()? {
            Some(row) => Ok(Some(record_from_row(row)?)),
            None => Ok(None),
        }
    }

    fn all(&self) -> Result<Vec<JobRecord>, StoreError> {
        let connection = self.connection();
        let mut statement = connection.prepare(&format!(
            "SELECT {RECORD_COLUMNS} FROM jobs ORDER BY created_ns, id"
        ))?;
        let mut rows = statement.query([])?;
        let mut all = Vec::new();
        while let Some(row) = rows.next()? {
            all.push(record_from_row(row)?);
        }
        Ok(all)
    }

    fn input(&self, id: &str) -> Result<Option<Input>, StoreError> {
        let connection = self.connection();
        let found: Option<(Option<String>, Option<Vec<u8>>, bool)> = connection
            .query_row(
                "SELECT input_format, input, input_zstd FROM jobs WHERE id = ?1",
                params![id],
                |row| Ok((row.get(0)?, row.get(1)?, row.get(2)?)),
            )
            .optional()?;
        let Some((Some(format), Some(stored), zstd)) = found else {
            return Ok(None);
        };
        let mut statement =
            connection.prepare_cached("SELECT name, bytes FROM job_resources WHERE job_id = ?1")?;
        let resources: Resources = statement
            .query_map(params![id], |row| Ok((row.get(0)?, row.get(1)?)))?
            .collect::<Result<_, _>>()?;
        drop(statement);
        drop(connection);
        let body = match unpack(id, &stored, zstd, PACKED_BLOB_BYTES)? {
            std::borrow::Cow::Owned(unpacked) => unpacked,
            std::borrow::Cow::Borrowed(_) => stored,
        };
        recovered_input(id, &format, body, resources).map(Some)
    }

    fn result(&self, id: &str) -> Result<Option<ResultBody>, StoreError> {
        let found: Option<(bool, Option<Vec<u8>>, bool)> = self
            .connection()
            .query_row(
                "SELECT result IS NOT NULL, result_bytes, result_zstd FROM jobs WHERE id = ?1",
                params![id],
                |row| Ok((row.get(0)?, row.get(1)?, row.get(2)?)),
            )
            .optional()?;
        match found {
            Some((true, Some(inline), false)) => Ok(Some(ResultBody::Bytes(Bytes::from(inline)))),
            // Unpacked after the lock is released.
            Some((true, Some(packed), true)) => Ok(Some(ResultBody::Bytes(Bytes::from(
                unpack(id, &packed, true, INLINE_RESULT_BYTES)?.into_owned(),
            )))),
            Some((true, None, _)) => Ok(Some(ResultBody::File(fs::File::open(
                self.result_path(id),
            )?))),
            _ => Ok(None),
        }
    }
}

//! The PostgreSQL schema, as migrations embedded in the binary and applied at start.
//!
//! `schema_version` holds one row per migration applied. Replicas starting together take a
//! transaction-level advisory lock first, so one migrates and the others then find it done.
//! A database migrated by a newer binary (more versions than this one knows) is refused.

use postgres::Client;

use super::super::StoreError;

/// The advisory lock key of a migration (any constant: `beltrami` in ASCII).
const MIGRATION_LOCK: i64 = 0x6265_6c74_7261_6d69;

/// Migration `i` takes the schema from version `i` to `i + 1` (version 2: the shared
/// queue's columns; version 3: `Idempotency-Key`s unique across replicas; version 4: chunks
/// compressed). Times are Unix nanoseconds
/// (`bigint`), as in the SQLite store; inputs and results are split into `job_chunks` rows
/// (`part` `input` or `result`, `seq` from 0), so no single value is larger than a chunk.
const MIGRATIONS: &[&str] = &[
    "
CREATE TABLE jobs (
    id text PRIMARY KEY,
    kind text NOT NULL,
    params text NOT NULL,
    accept text,
    created_ns bigint NOT NULL,
    started_ns bigint,
    attempt bigint NOT NULL DEFAULT 0,
    replica text,
    state text NOT NULL,
    finished_ns bigint,
    error text,
    result text,
    output_bytes bigint NOT NULL DEFAULT 0,
    expiry_reason text,
    input_format text,
    idempotency_key text,
    fingerprint text
);
CREATE INDEX jobs_by_creation ON jobs (created_ns, id);
CREATE TABLE job_resources (
    job_id text NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    name text NOT NULL,
    bytes bytea NOT NULL,
    PRIMARY KEY (job_id, name)
);
CREATE TABLE job_chunks (
    job_id text NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    part text NOT NULL,
    seq integer NOT NULL,
    bytes bytea NOT NULL,
    PRIMARY KEY (job_id, part, seq)
);
-- Meshes and results are mostly incompressible binary: store them uncompressed.
ALTER TABLE job_chunks ALTER COLUMN bytes SET STORAGE EXTERNAL;
ALTER TABLE job_resources ALTER COLUMN bytes SET STORAGE EXTERNAL;
",
    "
-- The shared queue (../queue.rs): the running attempt's lease, a cancellation asked for on
-- any replica, the job's cost (small jobs are claimed first) and its progress.
ALTER TABLE jobs ADD COLUMN lease_until timestamptz;
ALTER TABLE jobs ADD COLUMN cancel_requested boolean NOT NULL DEFAULT false;
ALTER TABLE jobs ADD COLUMN cost bigint;
ALTER TABLE jobs ADD COLUMN progress double precision NOT NULL DEFAULT 0;
CREATE INDEX jobs_claimable ON jobs (created_ns, id) WHERE state IN ('queued', 'running');
",
    "
-- Idempotency-Keys shared by the replicas (../keys.rs): one job per key among the jobs not
-- expired, so a key goes with its job's expiry. Keys that two replicas gave to two jobs
-- before this index existed stay with the older job only.
UPDATE jobs SET idempotency_key = NULL, fingerprint = NULL
WHERE idempotency_key IS NOT NULL AND state <> 'expired' AND id NOT IN (
    SELECT DISTINCT ON (idempotency_key) id FROM jobs
    WHERE idempotency_key IS NOT NULL AND state <> 'expired'
    ORDER BY idempotency_key, created_ns, id
);
CREATE UNIQUE INDEX jobs_by_idempotency_key ON jobs (idempotency_key)
    WHERE idempotency_key IS NOT NULL AND state <> 'expired';
",
    "
-- Chunks stored as zstd frames (./chunks.rs); the rows written before stay as they are.
ALTER TABLE job_chunks ADD COLUMN zstd boolean NOT NULL DEFAULT false;
",
];

/// Applies the migrations `client`'s database lacks and returns the schema version.
pub(super) fn migrate(client: &mut Client) -> Result<usize, StoreError> {
    let mut transaction = client.transaction()?;
    transaction.execute("SELECT pg_advisory_xact_lock($1)", &[&MIGRATION_LOCK])?;
    transaction
        .batch_execute("CREATE TABLE IF NOT EXISTS schema_version (version integer PRIMARY KEY)")?;
    let current: i32 = transaction
        .query_one("SELECT coalesce(max(version), 0) FROM schema_version", &[])?
        .get(0);
    let current = current as usize;
    if current > MIGRATIONS.len() {
        return Err(StoreError::Io(std::io::Error::other(format!(
            "the database's job schema is version {current}, newer than this binary's {}: \
             run a newer beltrami",
            MIGRATIONS.len()
        ))));
    }
    for (version, migration) in MIGRATIONS.iter().enumerate().skip(current) {
        transaction.batch_execute(migration)?;
        transaction.execute(
            "INSERT INTO schema_version (version) VALUES ($1)",
            &[&(version as i32 + 1)],
        )?;
    }
    transaction.commit()?;
    Ok(MIGRATIONS.len())
}

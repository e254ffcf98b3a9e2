//! [`PgStore`]'s [`SharedQueue`]: the `jobs` rows are the queue every replica on the database
//! claims from (`FOR UPDATE SKIP LOCKED`, so two replicas never claim one row), each claim
//! leased (`lease_until`) and fenced by the attempt it counted; new work is announced on the
//! `beltrami_jobs` channel (`NOTIFY` in the inserting transaction, one `LISTEN`ing connection
//! per replica).

use std::sync::Weak;
use std::time::Duration;

use postgres::Row;
use postgres::fallible_iterator::FallibleIterator as _;
use time::OffsetDateTime;

use super::super::columns::{RECORD_COLUMNS, nanos};
use super::super::shared::{ClaimFilter, Claimed, Lease, SharedQueue};
use super::super::{Finished, JobRecord, StoreError};
use super::pool::Prepared as _;
use super::{PgStore, record_from_row};

/// The channel that announces new work (a notification is delivered when its transaction
/// commits).
pub(super) const CHANNEL: &str = "beltrami_jobs";

/// The statement that announces new work on [`CHANNEL`] (`$1`).
pub(super) const NOTIFY: &str = "SELECT pg_notify($1, '')";

/// Which rows a claim may take: queued, or running under a lease that expired (a lease
/// written before the lease column existed, NULL, counts as expired).
const CLAIMABLE: &str = "(state = 'queued' OR (state = 'running' AND (lease_until IS NULL OR \
     lease_until < now())))";

/// How long the listening connection waits for a notification before it checks whether its
/// replica still wants them.
const LISTEN_CHECK: Duration = Duration::from_secs(2);

/// How long the listener waits before connecting again after its connection failed.
const LISTEN_RETRY: Duration = Duration::from_secs(1);

/// A `WITH` term that turns `synchronous_commit` off for the statement's own transaction
/// (`set_config(…, true)`), joined as `relaxed` with the condition [`RELAXED_JOINED`]: its
/// commit returns without waiting for the WAL's flush. For the writes a lost commit cannot
/// hurt, the same rule as the SQLite store's attempt start: a claim or a lease renewal that a
/// crash of the database forgets leaves the job claimable again once its lease expires (the
/// attempt fencing rejects the forgotten attempt's result), and the next durable commit
/// flushes it anyway (the WAL is written in order). A visible commit is visible at once to
/// every replica whatever this setting. Saves one WAL flush (0.2 to 4 ms on this project's
/// VM) a job.
const RELAXED_COMMIT: &str =
    "relaxed AS (SELECT set_config('synchronous_commit', 'off', true) AS off)";

/// The condition that joins [`RELAXED_COMMIT`] into an `UPDATE … FROM relaxed`.
const RELAXED_JOINED: &str = "relaxed.off = 'off'";

/// The claim statement: `candidate` selects (and locks) the row, the update starts its attempt
/// on replica `$1` with a lease of `$2` seconds from now, started at `$3` (Unix ns). Its commit
/// does not wait for the disk ([`RELAXED_COMMIT`]).
pub(super) fn claim_statement(candidate_filter: &str, order: &str) -> String {
    format!(
        "WITH candidate AS (SELECT id AS claimed_id, state AS was FROM jobs WHERE {CLAIMABLE} \
         AND {candidate_filter} ORDER BY {order} LIMIT 1 FOR UPDATE SKIP LOCKED), \
         {RELAXED_COMMIT} \
         UPDATE jobs SET state = 'running', attempt = attempt + 1, replica = $1, \
         started_ns = $3, lease_until = now() + $2::float8 * interval '1 second' \
         FROM candidate, relaxed WHERE id = candidate.claimed_id AND {RELAXED_JOINED} \
         RETURNING {RECORD_COLUMNS}, candidate.was, cancel_requested"
    )
}

/// The lease renewal: job `$1`'s lease extended by `$3` seconds from now and its progress set
/// to `$4`, while it is running in attempt `$2`. Its commit does not wait for the disk
/// ([`RELAXED_COMMIT`]).
pub(super) fn renew_statement() -> String {
    format!(
        "WITH {RELAXED_COMMIT} \
         UPDATE jobs SET lease_until = now() + $3::float8 * interval '1 second', \
         progress = $4 FROM relaxed WHERE id = $1 AND attempt = $2 AND state = 'running' \
         AND {RELAXED_JOINED} RETURNING cancel_requested"
    )
}

/// A [`Claimed`] from a row of [`claim_statement`]'s `RETURNING`.
fn claimed_from_row(row: &Row) -> Result<Claimed, StoreError> {
    let columns = RECORD_COLUMNS.split(',').count();
    let was: String = row.try_get(columns)?;
    Ok(Claimed {
        record: record_from_row(row)?,
        takeover: was == "running",
        cancel_requested: row.try_get(columns + 1)?,
    })
}

impl SharedQueue for PgStore {
    fn lease(&self) -> Duration {
        self.lease
    }

    fn claim_next(
        &self,
        replica: &str,
        filter: ClaimFilter,
        at: OffsetDateTime,
    ) -> Result<Option<Claimed>, StoreError> {
        // Small jobs first (a job of unknown cost is a large one), then the oldest.
        let statement = claim_statement(
            "(NOT $4 OR cost <= $5)",
            "(cost IS NULL OR cost > $5), created_ns, id",
        );
        let small = i64::try_from(filter.small_cost).unwrap_or(i64::MAX);
        let row = self.pool.get()?.query_opt(
            &statement,
            &[
                &replica,
                &self.lease.as_secs_f64(),
                &nanos(at),
                &filter.small_only,
                &small,
            ],
        )?;
        row.as_ref().map(claimed_from_row).transpose()
    }

    fn claim(
        &self,
        id: &str,
        replica: &str,
        at: OffsetDateTime,
    ) -> Result<Option<Claimed>, StoreError> {
        let statement = claim_statement("id = $4", "created_ns");
        let row = self.pool.get()?.query_opt(
            &statement,
            &[&replica, &self.lease.as_secs_f64(), &nanos(at), &id],
        )?;
        row.as_ref().map(claimed_from_row).transpose()
    }

    fn renew(&self, id: &str, attempt: u32, progress: f64) -> Result<Lease, StoreError> {
        let row = self.pool.get()?.query_opt(
            &renew_statement(),
            &[
                &id,
                &i64::from(attempt),
                &self.lease.as_secs_f64(),
                &progress.clamp(0.0, 1.0),
            ],
        )?;
        Ok(match row {
            Some(row) => Lease::Held {
                cancel_requested: row.try_get(0)?,
            },
            None => Lease::Lost,
        })
    }

    fn finish_attempt(
        &self,
        id: &str,
        attempt: u32,
        finished: &Finished,
        result: Option<&[u8]>,
    ) -> Result<bool, StoreError> {
        self.finish_in(id, finished, result, Some(attempt))
    }

    fn requeue_attempt(&self, id: &str, attempt: u32) -> Result<(), StoreError> {
        let mut client = self.pool.get()?;
        let mut transaction = client.transaction()?;
        let requeued = transaction.execute(
            "UPDATE jobs SET state = 'queued', lease_until = NULL WHERE id = $1 \
             AND attempt = $2 AND state = 'running'",
            &[&id, &i64::from(attempt)],
        )?;
        if requeued > 0 {
            transaction.execute(NOTIFY, &[&CHANNEL])?;
        }
        transaction.commit()?;
        Ok(())
    }

    fn request_cancel(&self, id: &str, at: OffsetDateTime) -> Result<(), StoreError> {
        // Every SET expression reads the row as it was: a queued job ends cancelled here, a
        // running one keeps running until its replica's next renewal sees the flag.
        self.pool.get()?.execute(
            "UPDATE jobs SET cancel_requested = true, \
             state = CASE WHEN state = 'queued' THEN 'cancelled' ELSE state END, \
             finished_ns = CASE WHEN state = 'queued' THEN $2 ELSE finished_ns END, \
             input_format = CASE WHEN state = 'queued' THEN NULL ELSE input_format END \
             WHERE id = $1 AND state IN ('queued', 'running')",
            &[&id, &nanos(at)],
        )?;
        Ok(())
    }

    fn lookup(&self, id: &str) -> Result<Option<(JobRecord, f64)>, StoreError> {
        let row = self.pool.get()?.query_opt(
            &format!("SELECT {RECORD_COLUMNS}, progress FROM jobs WHERE id = $1"),
            &[&id],
        )?;
        let Some(row) = row else { return Ok(None) };
        let progress: f64 = row.try_get(RECORD_COLUMNS.split(',').count())?;
        Ok(Some((record_from_row(&row)?, progress)))
    }

    fn release_replica(&self, replica: &str) -> Result<(), StoreError> {
        self.pool.get()?.execute(
            "UPDATE jobs SET lease_until = NULL WHERE state = 'running' AND replica = $1",
            &[&replica],
        )?;
        Ok(())
    }

    fn sweep(
        &self,
        finished_before: OffsetDateTime,
        forget_before: OffsetDateTime,
        at: OffsetDateTime,
    ) -> Result<u64, StoreError> {
        let mut client = self.pool.get()?;
        let mut transaction = client.transaction()?;
        // As JobStore::expire does for one job (the reason of a recorded job's expiry is its
        // retention); a replica expiring one of these itself changes nothing more.
        let expired: Vec<String> = transaction
            .query(
                "UPDATE jobs SET state = 'expired', expiry_reason = 'retention', \
                 finished_ns = $2, error = NULL, result = NULL, input_format = NULL \
                 WHERE state IN ('succeeded', 'failed', 'cancelled') AND finished_ns < $1 \
                 RETURNING id",
                &[&nanos(finished_before), &nanos(at)],
            )?
            .iter()
            .map(|row| row.try_get(0))
            .collect::<Result<_, _>>()?;
        if !expired.is_empty() {
            transaction.execute("DELETE FROM job_chunks WHERE job_id = ANY($1)", &[&expired])?;
            transaction.execute(
                "DELETE FROM job_resources WHERE job_id = ANY($1)",
                &[&expired],
            )?;
        }
        transaction.execute(
            "DELETE FROM jobs WHERE state = 'expired' AND finished_ns < $1",
            &[&nanos(forget_before)],
        )?;
        transaction.commit()?;
        Ok(expired.len() as u64)
    }

    fn job_with_key(&self, key: &str) -> Result<Option<(String, String)>, StoreError> {
        super::keys::job_with_key(self, key)
    }

    fn queue_depth(&self) -> Result<u64, StoreError> {
        let row = self
            .pool
            .get()?
            .query_one("SELECT count(*) FROM jobs WHERE state = 'queued'", &[])?;
        let depth: i64 = row.try_get(0)?;
        Ok(depth.max(0) as u64)
    }

    fn listen(&self, wake: Weak<tokio::sync::Notify>) {
        let pool = self.pool.clone();
        let spawned = std::thread::Builder::new()
            .name("beltrami-listen".into())
            .spawn(move || listen_loop(&pool, &wake));
        if let Err(e) = spawned {
            tracing::error!(error = %e, "the job queue's listener did not start; polling only");
        }
    }
}

/// Listens on `beltrami_jobs` and wakes `wake` at each notification, until `wake` is dropped;
/// connects again after a failure (the workers poll meanwhile).
fn listen_loop(pool: &super::pool::Pool, wake: &Weak<tokio::sync::Notify>) {
    let mut failing = false;
    while wake.strong_count() > 0 {
        let listening = pool.connect_dedicated().and_then(|mut client| {
            client.batch_execute(&format!("LISTEN {CHANNEL}"))?;
            Ok(client)
        });
        let mut client = match listening {
            Ok(client) => {
                if failing {
                    tracing::info!("the job queue's listener is connected again");
                }
                failing = false;
                client
            }
            Err(e) => {
                if !failing {
                    tracing::warn!(error = %e, "the job queue's listener cannot connect; polling");
                }
                failing = true;
                std::thread::sleep(LISTEN_RETRY);
                continue;
            }
        };
        loop {
            let next = client.notifications().timeout_iter(LISTEN_CHECK).next();
            match next {
                Ok(Some(_)) => match wake.upgrade() {
                    Some(wake) => wake.notify_waiters(),
                    None => return,
                },
                Ok(None) if wake.strong_count() == 0 => return,
                Ok(None) => {}
                Err(e) => {
                    tracing::warn!(error = %e, "the job queue's listener lost its connection");
                    break;
                }
            }
        }
    }
}

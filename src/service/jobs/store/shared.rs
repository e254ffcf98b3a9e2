//! A queue several replicas share ([`SharedQueue`]): only PostgreSQL's store has one
//! ([`super::PgStore`]); the memory and SQLite stores belong to one process.
//!
//! - A replica **claims** a job (queued, or running under a lease that expired: its replica
//!   died or stalled) by moving it to `running` with `attempt` + 1, its own name and a lease
//!   of `--lease-s` from now. The attempt it got is the **fencing token**: renewals, progress
//!   and the job's end apply only while the row is still in that attempt, so a stalled
//!   replica that comes back cannot overwrite a newer attempt's result.
//! - The replica running a job renews its lease every third of the lease; a renewal reports a
//!   cancellation another replica requested (`DELETE` anywhere), or that the lease was lost.
//! - New work is announced to every replica (PostgreSQL's `LISTEN/NOTIFY`); replicas also
//!   poll, in case a notification is missed.
//! - An `Idempotency-Key` names at most one job not expired: recording a second job with it
//!   is [`StoreError::KeyTaken`], and any replica finds the first ([`SharedQueue::job_with_key`]).

use std::sync::Weak;
use std::time::Duration;

use time::OffsetDateTime;

use super::{Finished, JobRecord, StoreError};

/// A job a replica claimed: its record (state `running`, in the claimed attempt) and what the
/// row said before.
#[derive(Debug, Clone)]
pub struct Claimed {
    pub record: JobRecord,
    /// The job was running under an expired lease (another replica's attempt was
    /// interrupted), not queued.
    pub takeover: bool,
    /// A client asked for the job's cancellation (on any replica) before it was claimed.
    pub cancel_requested: bool,
}

/// What renewing a lease found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lease {
    /// Still this attempt's; `cancel_requested`: a client asked to cancel the job.
    Held { cancel_requested: bool },
    /// The job is no longer in this attempt (taken over after the lease expired, or
    /// finished): stop computing, its result would be dropped.
    Lost,
}

/// Which jobs a claim may take (the lanes of [`crate::service::jobs`]): small jobs first,
/// and with `small_only` (the worker reserved for them) nothing else.
#[derive(Debug, Clone, Copy)]
pub struct ClaimFilter {
    /// The largest cost ([`crate::service::jobs::store::NewJob::cost`]) of a small job.
    pub small_cost: u64,
    pub small_only: bool,
}

/// A queue shared by every replica on one database (module docs).
pub trait SharedQueue: Send + Sync {
    /// The lease a claim or a renewal grants (`--lease-s`).
    fn lease(&self) -> Duration;
    /// Claims the next claimable job for `replica`, small ones first, then the oldest;
    /// `None` when there is none.
    fn claim_next(
        &self,
        replica: &str,
        filter: ClaimFilter,
        at: OffsetDateTime,
    ) -> Result<Option<Claimed>, StoreError>;
    /// Claims job `id` for `replica` if it is claimable; `None` when another replica runs it
    /// or it has finished.
    fn claim(
        &self,
        id: &str,
        replica: &str,
        at: OffsetDateTime,
    ) -> Result<Option<Claimed>, StoreError>;
    /// Renews the lease of job `id`'s `attempt` and stores its `progress` (0 to 1).
    fn renew(&self, id: &str, attempt: u32, progress: f64) -> Result<Lease, StoreError>;
    /// Records the end of job `id`'s `attempt` as [`super::JobStore::finish`] does; `false`
    /// (nothing written) when the job is no longer in that attempt.
    fn finish_attempt(
        &self,
        id: &str,
        attempt: u32,
        finished: &Finished,
        result: Option<&[u8]>,
    ) -> Result<bool, StoreError>;
    /// Puts job `id` back in the queue if it is still in `attempt` (a shutdown stopped it).
    fn requeue_attempt(&self, id: &str, attempt: u32) -> Result<(), StoreError>;
    /// A client's cancellation of job `id`: a queued job is cancelled at once (at `at`), a
    /// running one is flagged for the replica running it (its next renewal sees it).
    fn request_cancel(&self, id: &str, at: OffsetDateTime) -> Result<(), StoreError>;
    /// Job `id`'s record and its progress (0 to 1) as the replica running it last stored.
    fn lookup(&self, id: &str) -> Result<Option<(JobRecord, f64)>, StoreError>;
    /// Makes the jobs `replica` was running claimable at once: a replica restarted under the
    /// same name runs none of them any more.
    fn release_replica(&self, replica: &str) -> Result<(), StoreError>;
    /// Expires, at `at`, the jobs that finished before `finished_before` (their retention
    /// passed: whichever replica ran them, alive or not), and forgets the expired ones whose
    /// tombstone dates from before `forget_before`; returns how many it expired.
    fn sweep(
        &self,
        finished_before: OffsetDateTime,
        forget_before: OffsetDateTime,
        at: OffsetDateTime,
    ) -> Result<u64, StoreError>;
    /// The job that `Idempotency-Key` `key` names (one not expired) and the fingerprint of
    /// the request that made it; `None` when no replica recorded one.
    fn job_with_key(&self, key: &str) -> Result<Option<(String, String)>, StoreError>;
    /// Jobs waiting in the shared queue (queued, not yet claimed).
    fn queue_depth(&self) -> Result<u64, StoreError>;
    /// Wakes `wake` (all its waiters) whenever a job is queued, from a thread of its own that
    /// ends once `wake` is dropped.
    fn listen(&self, wake: Weak<tokio::sync::Notify>);
}

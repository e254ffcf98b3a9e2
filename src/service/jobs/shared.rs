//! Replicas sharing one queue (`--database-url`: the store has a [`SharedQueue`]); without
//! one (memory, `--data-dir`) nothing here runs.
//!
//! - **Claims.** Each worker takes a job from its own lanes first (jobs this replica accepted;
//!   a recorded one starts only once its claim in the store succeeds,
//!   [`JobManager::start_claimed_attempt`]),
//!   else claims one from the store (small jobs first; the worker reserved for small jobs
//!   claims only those), else waits for a local job, a notification or the poll
//!   ([`POLL`]). A replica never claims more jobs than it has free workers.
//! - **Leases.** While a recorded job runs here, a tokio task renews its lease every third of
//!   it (never a compute thread), stores its progress, and cancels it locally when a client
//!   asked any replica to ([`Lease::Held`]) or when the lease was lost ([`Lease::Lost`]:
//!   another replica took the job over).
//! - **Fencing.** The job's end, its progress and a shutdown's requeue apply only while the
//!   store's row is in the attempt this replica claimed; a stale attempt's end is dropped (and
//!   logged), and the job is forgotten here so that lookups read the store.
//! - **Takeovers.** A job claimed from an expired lease counts as a crashed attempt:
//!   `--max-attempts` of them end it `crashed-repeatedly`.
//! - **Retention.** Every replica also expires the store's jobs past their retention, and
//!   forgets day-old tombstones, whichever replica ran them ([`DEPTH_PERIOD`]).
//! - **Any replica answers.** A job this replica does not run (or holds only queued, or
//!   cancelled while queued) is looked up in the store ([`JobManager::lookup`]); a `DELETE` of it flags the row
//!   ([`JobManager::cancel_anywhere`]).

use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use bytes::Bytes;
use time::OffsetDateTime;

use super::durable::{Promised, RecordGate};
use super::lanes::SMALL_JOB_COST;
use super::model::{count_attempt, count_finished, crashed_repeatedly, store_unavailable};
use super::store::{
    ClaimFilter, Claimed, Finished, JobRecord, Lease, RecordState, SharedQueue, StoreError,
};
use super::{Entry, Job, JobManager, JobSnapshot, JobStatus, Lookup, Queued};
use crate::pipeline::{Control, Task};
use crate::service::problem::Problem;

/// How often an idle worker claims from the store when no notification woke it.
pub(super) const POLL: Duration = Duration::from_secs(1);

/// How often a request waiting for a job another replica runs reads its record.
const WAIT_POLL: Duration = Duration::from_millis(250);

/// The longest `/readyz` waits for the store to answer.
const CHECK_TIMEOUT: Duration = Duration::from_secs(2);

/// How often the store's queue depth is read for `/metrics`, and its jobs past their retention
/// expired.
const DEPTH_PERIOD: Duration = Duration::from_secs(5);

impl JobManager {
    /// Whether jobs are shared with other replicas through the store.
    pub(super) fn is_shared(&self) -> bool {
        self.inner.store.shared().is_some()
    }

    /// Runs `f` on the store's shared queue (on a blocking thread).
    pub(super) async fn on_shared<T: Send + 'static>(
        &self,
        f: impl FnOnce(&dyn SharedQueue) -> Result<T, StoreError> + Send + 'static,
    ) -> Result<T, StoreError> {
        self.on_store(move |s| match s.shared() {
            Some(queue) => f(queue),
            None => Err(StoreError::Task("the store has no shared queue".into())),
        })
        .await
    }

    /// At start on a shared store: takes back the jobs this replica's name was running (it
    /// was restarted), starts listening for new work and reading the queue's depth.
    pub(super) async fn start_sharing(&self) -> Result<(), StoreError> {
        let replica = self.inner.replica.clone();
        self.on_shared(move |q| q.release_replica(&replica)).await?;
        if let Some(queue) = self.inner.store.shared() {
            queue.listen(Arc::downgrade(&self.inner.work_announced));
        }
        let weak = Arc::downgrade(&self.inner);
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(DEPTH_PERIOD);
            loop {
                tick.tick().await;
                let Some(inner) = weak.upgrade() else { break };
                let manager = JobManager { inner };
                if let Ok(depth) = manager.on_shared(|q| q.queue_depth()).await {
                    metrics::gauge!("beltrami_shared_queue_depth").set(depth as f64);
                }
                manager.sweep().await;
            }
        });
        Ok(())
    }

    /// Expires the store's jobs whose retention passed and forgets day-old tombstones, as
    /// the expiry task does for the registry's ([`super::retention`]), for every replica's
    /// jobs: one that ran them may be gone.
    async fn sweep(&self) {
        let now = OffsetDateTime::now_utc();
        let forget = Duration::from_secs(86_400).max(self.inner.retention);
        let (finished_before, forget_before) = (now - self.inner.retention, now - forget);
        let swept = self
            .on_shared(move |q| q.sweep(finished_before, forget_before, now))
            .await;
        if let Err(e) = swept {
            tracing::warn!(error = %e, "expiring the shared store's old jobs failed");
        }
    }

    /// A worker of a shared store (module docs); `small_only`: the one reserved for small
    /// jobs.
    pub(super) async fn shared_worker(self, small_only: bool) {
        let filter = ClaimFilter {
            small_cost: SMALL_JOB_COST,
            small_only,
        };
        loop {
            let announced = self.inner.work_announced.notified();
            tokio::pin!(announced);
            announced.as_mut().enable();
            if let Some(job) = self.inner.lanes.take(small_only) {
                self.run_queued(job).await;
                continue;
            }
            if !self.is_draining() {
                match self.claim_and_run(filter).await {
                    Ok(true) => continue,
                    Ok(false) => {}
                    Err(e) => tracing::warn!(error = %e, "claiming a job from the store failed"),
                }
            }
            tokio::select! {
                biased;
                job = self.inner.lanes.next(small_only) => self.run_queued(job).await,
                () = &mut announced => {}
                () = tokio::time::sleep(POLL) => {}
            }
        }
    }

    /// Claims the next job from the store and runs it here; `false` when there was none.
    async fn claim_and_run(&self, filter: ClaimFilter) -> Result<bool, StoreError> {
        let (replica, now) = (self.inner.replica.clone(), OffsetDateTime::now_utc());
        let claimed = self
            .on_shared(move |q| q.claim_next(&replica, filter, now))
            .await?;
        let Some(claimed) = claimed else {
            return Ok(false);
        };
        let Some(job) = self.adopt(claimed, now).await else {
            return Ok(true);
        };
        self.run_started(job, true).await;
        Ok(true)
    }

    /// Counts a claim's attempt, ends it at once when it must not run (a cancellation asked
    /// for while queued, `--max-attempts` takeovers) and returns whether it runs.
    async fn admit_claim(&self, claimed: &Claimed) -> bool {
        let record = &claimed.record;
        count_attempt(record.kind, record.attempt);
        if claimed.takeover {
            let kind = record.kind.name();
            metrics::counter!("beltrami_job_takeovers_total", "kind" => kind).increment(1);
            tracing::info!(job = record.id, attempt = record.attempt, "took a job over");
        }
        let interrupted = record.attempt.saturating_sub(1);
        let (status, error) = if claimed.cancel_requested {
            (JobStatus::Cancelled, None)
        } else if claimed.takeover && interrupted >= self.inner.max_attempts {
            (JobStatus::Failed, Some(crashed_repeatedly(interrupted)))
        } else {
            return true;
        };
        self.end_claim(&record.id, record.attempt, status, error)
            .await;
        count_finished(record.kind, status);
        false
    }

    /// Ends claimed attempt `attempt` of job `id` without running it, and forgets the job
    /// here (lookups read the store).
    async fn end_claim(&self, id: &str, attempt: u32, status: JobStatus, error: Option<Problem>) {
        let finished = Finished {
            status,
            at: OffsetDateTime::now_utc(),
            error,
            result: None,
            output_bytes: 0,
        };
        let job = id.to_string();
        let ended = self
            .on_shared(move |q| q.finish_attempt(&job, attempt, &finished, None))
            .await;
        if let Err(e) = ended {
            tracing::error!(job = id, error = %e, "ending a claimed job failed");
        }
        self.forget_local(id);
    }

    /// Puts claimed job `claimed` in the registry, running here in its claimed attempt;
    /// `None` when it must not run (ended at once, or already running here).
    async fn adopt(&self, claimed: Claimed, started: OffsetDateTime) -> Option<Queued> {
        if !self.admit_claim(&claimed).await {
            return None;
        }
        let record = claimed.record;
        let (id, attempt) = (record.id.clone(), record.attempt);
        let params = match (self.inner.codec.parse)(record.kind, &record.params) {
            Ok(params) => params,
            Err(problem) => {
                self.end_claim(&id, attempt, JobStatus::Failed, Some(problem))
                    .await;
                count_finished(record.kind, JobStatus::Failed);
                return None;
            }
        };
        let gate = match self.lock().get(&id) {
            Some(Entry::Live(j)) => Some(j.gate.clone()),
            _ => None,
        };
        // A job this replica accepted may be being recorded: its record's writes come first.
        let _held = match &gate {
            Some(gate) => Some(gate.lock.lock().await),
            None => None,
        };
        let control = {
            let mut registry = self.lock();
            self.adopt_entry(&mut registry, &record, &params, started)
        };
        let Some(control) = control else {
            // Running here already (its lease lapsed while it ran): give the claim back.
            tracing::warn!(job = id, "claimed a job this replica runs; giving it back");
            let job = id.clone();
            let _ = self
                .on_shared(move |q| q.requeue_attempt(&job, attempt))
                .await;
            return None;
        };
        Some(Queued {
            id,
            input: None,
            params,
            control,
        })
    }

    /// The registry's entry of claimed job `record`, running here from `started`: its
    /// control, or `None` when it already runs here.
    fn adopt_entry(
        &self,
        registry: &mut HashMap<String, Entry>,
        record: &JobRecord,
        params: &Task,
        started: OffsetDateTime,
    ) -> Option<Arc<Control>> {
        let (id, attempt) = (&record.id, record.attempt);
        match registry.get_mut(id) {
            // Accepted here and still in this replica's lanes: it runs now, and its entry in
            // the lanes is skipped (no longer queued).
            Some(Entry::Live(j)) if j.status == JobStatus::Queued => {
                j.run_here(started, attempt, &self.inner.replica);
                Some(j.control.clone())
            }
            Some(_) => None, // running here already: given back below
            None => {
                let mut job = Job {
                    accept: record.accept.clone(),
                    gate: Arc::new(RecordGate::recorded()),
                    idempotency: record.idempotency.clone(),
                    ..Job::queued(id.clone(), params.clone(), record.created_at)
                };
                job.run_here(started, attempt, &self.inner.replica);
                let control = job.control.clone();
                registry.insert(id.clone(), Entry::Live(Box::new(job)));
                Some(control)
            }
        }
    }

    /// The start of an attempt of recorded job `id`, queued here and taken from this
    /// replica's lanes (its gate held): claims it in the store, then marks it running in the
    /// claimed attempt. `false` when it does not run here now: it ended, another replica
    /// claimed it (it is then forgotten here, so that lookups read the store), or another
    /// worker of this replica did (which adopts this entry once the gate is free).
    pub(super) async fn start_claimed_attempt(&self, id: &str, started: OffsetDateTime) -> bool {
        match self.lock().get(id) {
            Some(Entry::Live(j)) if j.status == JobStatus::Queued => {}
            _ => return false, // cancelled while queued
        }
        let (job, replica) = (id.to_string(), self.inner.replica.clone());
        let claimed = self
            .on_shared(move |q| q.claim(&job, &replica, started))
            .await;
        let claimed = match claimed {
            Ok(Some(claimed)) => claimed,
            Ok(None) => {
                let job = id.to_string();
                let holder = self.on_shared(move |q| q.lookup(&job)).await;
                let here = matches!(&holder, Ok(Some((record, _)))
                    if record.state == RecordState::Running
                        && record.replica.as_deref() == Some(self.inner.replica.as_str()));
                if !here {
                    self.forget_local(id);
                }
                return false;
            }
            Err(e) => {
                // The store is unreachable: the job stays queued there for any replica.
                tracing::error!(job = id, error = %e, "claiming an accepted job failed");
                self.forget_local(id);
                return false;
            }
        };
        if !self.admit_claim(&claimed).await {
            return false;
        }
        let mut registry = self.lock();
        let Some(Entry::Live(j)) = registry.get_mut(id) else {
            return false;
        };
        j.run_here(started, claimed.record.attempt, &self.inner.replica);
        true
    }

    /// Forgets job `id` here (another replica has it, or the store's record is the truth):
    /// its waiters see it gone and look it up in the store.
    pub(super) fn forget_local(&self, id: &str) {
        // A copy still in this replica's lanes is skipped when it comes up (no entry).
        self.lock().remove(id);
    }

    /// Renews the lease of job `id` while it runs here (every third of the lease, from a
    /// tokio task); stopped by aborting the returned handle.
    pub(super) fn keep_lease(
        &self,
        id: &str,
        control: Arc<Control>,
    ) -> tokio::task::JoinHandle<()> {
        let (manager, id) = (self.clone(), id.to_string());
        let period = match self.inner.store.shared() {
            Some(queue) => queue.lease() / 3,
            None => POLL,
        };
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(period.max(Duration::from_millis(100)));
            tick.tick().await; // the claim itself granted the first lease
            loop {
                tick.tick().await;
                let attempt = match manager.lock().get(&id) {
                    Some(Entry::Live(j)) if j.gate.is_recorded() => j.attempt,
                    Some(Entry::Live(_)) => continue, // not recorded (yet): no lease
                    _ => break,
                };
                let (job, progress) = (id.clone(), control.progress());
                match manager
                    .on_shared(move |q| q.renew(&job, attempt, progress))
                    .await
                {
                    Ok(Lease::Held { cancel_requested }) => {
                        if cancel_requested {
                            manager.cancel(&id);
                        }
                    }
                    Ok(Lease::Lost) => {
                        tracing::warn!(job = id, attempt, "lost the job's lease; stopping it");
                        control.cancel.store(true, Ordering::Relaxed);
                        break;
                    }
                    Err(e) => tracing::warn!(job = id, error = %e, "renewing a lease failed"),
                }
            }
        })
    }

    /// The attempt job `id` runs in here (the fencing token of its store writes).
    fn attempt_of(&self, id: &str) -> u32 {
        match self.lock().get(id) {
            Some(Entry::Live(j)) => j.attempt,
            _ => 0,
        }
    }

    /// Records the end of job `id`: fenced by its attempt on a shared store (a stale
    /// attempt's end is dropped and the job forgotten here), else as [`super::JobStore::finish`].
    pub(super) async fn store_finish(
        &self,
        id: &str,
        finished: Finished,
        bytes: Option<Bytes>,
    ) -> Result<(), StoreError> {
        let job = id.to_string();
        if !self.is_shared() {
            return self
                .on_store(move |s| s.finish(&job, &finished, bytes.as_deref()))
                .await;
        }
        let attempt = self.attempt_of(id);
        let written = self
            .on_shared(move |q| q.finish_attempt(&job, attempt, &finished, bytes.as_deref()))
            .await?;
        if !written {
            tracing::warn!(
                job = id,
                attempt,
                "dropped the end of a stale attempt: the job is no longer in it"
            );
            self.forget_local(id);
        }
        Ok(())
    }

    /// Puts recorded job `id` back in the store's queue after a shutdown stopped it: fenced by
    /// its attempt on a shared store, whose other replicas may then take it at once (it is
    /// forgotten here).
    pub(super) async fn store_requeue(&self, id: &str) -> Result<(), StoreError> {
        let job = id.to_string();
        if !self.is_shared() {
            return self.on_store(move |s| s.requeue(&job)).await;
        }
        let attempt = self.attempt_of(id);
        self.on_shared(move |q| q.requeue_attempt(&job, attempt))
            .await?;
        self.forget_local(id);
        Ok(())
    }

    /// Records a client's cancellation of recorded job `id` while it was queued here: on a
    /// shared store as a request (another replica may run it already), else as its end.
    pub(super) async fn store_cancel_queued(
        &self,
        id: &str,
        finished: Finished,
    ) -> Result<(), StoreError> {
        let job = id.to_string();
        if !self.is_shared() {
            return self
                .on_store(move |s| s.finish(&job, &finished, None))
                .await;
        }
        self.on_shared(move |q| q.request_cancel(&job, finished.at))
            .await
    }

    /// Job `id` as any replica knows it: this replica's registry when it runs or finished the
    /// job here (or the store is not shared), else the store's record. A store failure is a
    /// 503 problem.
    pub async fn lookup(&self, id: &str) -> Result<Lookup<JobSnapshot>, Problem> {
        if !self.is_shared() {
            return Ok(self.get(id));
        }
        if self.answers_here(id) {
            return Ok(self.get(id));
        }
        self.lookup_in_store(id).await
    }

    /// Whether this replica's registry is the truth for job `id` on a shared store: for a job
    /// it runs or ran (an attempt started here or, at start, recovered finished) and for an
    /// unrecorded one; a recorded job it holds queued (or cancelled while queued) may run on
    /// another replica.
    fn answers_here(&self, id: &str) -> bool {
        match self.lock().get(id) {
            Some(Entry::Live(j)) => {
                !j.gate.is_recorded()
                    || j.status == JobStatus::Running
                    || (j.status.is_finished() && j.attempt > 0)
            }
            Some(Entry::Expired(..)) => true,
            None => false,
        }
    }

    /// Job `id` from this replica's registry, else (shared store) from the store: for the
    /// answer to the request that just submitted it, which another replica may have claimed
    /// (and this one then forgot) meanwhile.
    pub async fn find(&self, id: &str) -> Result<Lookup<JobSnapshot>, Problem> {
        match self.get(id) {
            Lookup::NotFound if self.is_shared() => self.lookup_in_store(id).await,
            here => Ok(here),
        }
    }

    /// Waits up to `wait` for job `id` to finish wherever it runs and returns its snapshot
    /// either way: [`Self::wait`] for a job this replica's registry answers for, else (shared
    /// store: another replica made it, or may run it) its store record, read every
    /// [`WAIT_POLL`]; also for the rest of the wait when this replica forgets the job
    /// meanwhile (another replica took it over).
    pub async fn wait_anywhere(
        &self,
        id: &str,
        wait: Duration,
    ) -> Result<Lookup<JobSnapshot>, Problem> {
        if !self.is_shared() {
            return Ok(self.wait(id, wait).await);
        }
        let deadline = tokio::time::Instant::now() + wait;
        if self.answers_here(id) {
            let here = self.wait(id, wait).await;
            if !matches!(here, Lookup::NotFound) {
                return Ok(here);
            }
        }
        loop {
            let found = self.lookup_in_store(id).await?;
            let finished = match &found {
                Lookup::Found(snapshot) => snapshot.status.is_finished(),
                Lookup::Expired(_) | Lookup::NotFound => true,
            };
            let now = tokio::time::Instant::now();
            if finished || now >= deadline {
                return Ok(found);
            }
            tokio::time::sleep_until(deadline.min(now + WAIT_POLL)).await;
        }
    }

    /// [`Self::promise`] of job `id`, which this replica does not hold (another replica made
    /// it, or claimed it and this one forgot it): recorded already, so pending whatever its
    /// state, as a recorded job held here is, unless it expired.
    pub(super) async fn promised_in_store(&self, id: &str) -> Result<Promised, Problem> {
        Ok(match self.lookup_in_store(id).await? {
            Lookup::Found(_) => Promised::Pending,
            Lookup::Expired(reason) => Promised::Gone(Lookup::Expired(reason)),
            Lookup::NotFound => Promised::Gone(Lookup::NotFound),
        })
    }

    /// Job `id` as the shared store's record says (the registry's when it has none).
    async fn lookup_in_store(&self, id: &str) -> Result<Lookup<JobSnapshot>, Problem> {
        let job = id.to_string();
        let found = self
            .on_shared(move |q| q.lookup(&job))
            .await
            .map_err(|e| store_unavailable(&e))?;
        let Some((record, progress)) = found else {
            return Ok(self.get(id)); // recorded here a moment ago, or unknown
        };
        let params = (self.inner.codec.parse)(record.kind, &record.params)?;
        let mut snapshot = JobSnapshot {
            id: record.id,
            kind: record.kind,
            status: JobStatus::Queued,
            progress,
            created_at: record.created_at,
            started_at: record.started_at,
            finished_at: None,
            error: None,
            output: None,
            stored_result: None,
            stored_bytes: None,
            params,
            attempt: record.attempt,
            replica: record.replica,
        };
        match record.state {
            RecordState::Queued => {}
            RecordState::Running => snapshot.status = JobStatus::Running,
            RecordState::Finished(f) => {
                snapshot.status = f.status;
                snapshot.finished_at = Some(f.at);
                snapshot.error = f.error;
                snapshot.stored_result = f.result;
                if f.status == JobStatus::Succeeded {
                    snapshot.progress = 1.0;
                }
            }
            RecordState::Expired { reason, .. } => return Ok(Lookup::Expired(reason)),
        }
        Ok(Lookup::Found(snapshot))
    }

    /// Whether the store answers within [`CHECK_TIMEOUT`] (always, but for a database
    /// server's), for `/readyz`.
    pub async fn store_reachable(&self) -> bool {
        if !self.is_durable() {
            return true;
        }
        let check = self.on_store(|s| s.check());
        match tokio::time::timeout(CHECK_TIMEOUT, check).await {
            Ok(Ok(())) => true,
            Ok(Err(e)) => {
                tracing::warn!(error = %e, "the job store is unreachable");
                false
            }
            Err(_) => false,
        }
    }

    /// Cancels job `id` for a client wherever it runs: here as [`Self::cancel`] does; on a
    /// shared store, a job this replica does not know is flagged in its row (the replica
    /// running it stops it at its next renewal; a queued one is cancelled at once).
    pub async fn cancel_anywhere(&self, id: &str) -> Result<Lookup<()>, Problem> {
        let here = self.cancel(id);
        if !self.is_shared() || matches!(here, Lookup::Expired(_)) {
            return Ok(here);
        }
        // Also for a job queued here (cancelled here already): another replica may run it,
        // and the answer then reads the store's cancelled record.
        let (job, now) = (id.to_string(), OffsetDateTime::now_utc());
        let requested = self.on_shared(move |q| q.request_cancel(&job, now)).await;
        if let Lookup::Found(()) = here {
            if let Err(e) = requested {
                tracing::warn!(job = id, error = %e, "recording a cancellation failed");
            }
            return Ok(here);
        }
        requested.map_err(|e| store_unavailable(&e))?;
        Ok(match self.lookup(id).await? {
            Lookup::Found(_) => Lookup::Found(()),
            Lookup::Expired(reason) => Lookup::Expired(reason),
            Lookup::NotFound => Lookup::NotFound,
        })
    }
}

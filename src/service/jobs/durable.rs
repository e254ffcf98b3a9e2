//! Jobs that survive a crash: when a job is recorded in the store, how its later states follow
//! it there, and how a restart recovers the store's jobs.
//!
//! - **A 202 is a promise.** A `respond-async` job's record is committed before it is
//!   queued and on disk before its 202 leaves: it computes while the record's fsync (or
//!   PostgreSQL's WAL flush) runs ([`JobManager::submit`], [`JobStore::insert_committed`]);
//!   a job whose wait expires is recorded before its 202 leaves ([`JobManager::promise`]).
//!   A request answered 200 within its wait never touches the store.
//! - Once recorded, each attempt's start is committed before it computes, and a job's end
//!   (with a succeeded job's result, rendered as its `POST`'s `Accept` asked, written and
//!   fsynced first) before the registry marks it finished. A job's store writes are ordered by
//!   its [`RecordGate`].
//! - At start on a durable store, [`JobManager::recover`] reads every record: finished jobs
//!   serve their stored results (their retention counts on; on disk, they are outside the
//!   result memory budget), expired ids answer 410,
//!   queued jobs run, interrupted ones run again (`attempt` + 1) unless `--max-attempts`
//!   attempts already crashed the process: those fail with `crashed-repeatedly`.
//! - A shutdown's cancellations are not recorded: the jobs run again after the restart.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use bytes::Bytes;
use time::OffsetDateTime;

use super::crash::{CrashPoint, crash_point};
use super::lanes::result_reservation;
use super::model::{count_finished, crashed_repeatedly};
use super::store::{
    Finished, JobRecord, JobStore, NewJob, RecordState, RecordTicket, ResultBody, StoreError,
    StoredParams, StoredResult,
};
use super::{Entry, Job, JobKind, JobManager, JobStatus, Lookup, Queued};
use crate::pipeline::{Error, Input, Output, Task};
use crate::service::problem::Problem;

/// Orders one job's store writes (record, attempt start, end) and says whether it is recorded.
#[derive(Debug, Default)]
pub(super) struct RecordGate {
    /// Held across a store write for this job.
    pub(super) lock: tokio::sync::Mutex<()>,
    recorded: AtomicBool,
}

impl RecordGate {
    pub(super) fn is_recorded(&self) -> bool {
        self.recorded.load(Ordering::Acquire)
    }

    pub(super) fn recorded() -> Self {
        Self {
            lock: tokio::sync::Mutex::new(()),
            recorded: AtomicBool::new(true),
        }
    }
}

/// A stored result as [`JobCodec::render`] gives it: the bytes and their description.
pub struct RenderedResult {
    pub bytes: Bytes,
    pub description: StoredResult,
}

/// What only the HTTP layer knows and a durable store needs (the job system does not import
/// it): parsing a recorded job's parameters with its route's parser, and rendering its result
/// as the recorded `Accept` asks.
#[derive(Clone, Copy)]
pub struct JobCodec {
    /// The task of a job of `kind` recorded with `params`.
    pub parse: fn(JobKind, &StoredParams) -> Result<Task, Problem>,
    /// The result of `task` rendered as `accept` asks.
    pub render: fn(Option<&str>, &Task, &Output) -> Result<RenderedResult, Problem>,
}

/// What [`JobManager::promise`] found.
pub enum Promised {
    /// The job is recorded and not finished: answer 202.
    Pending,
    /// It finished meanwhile: answer with its result (nothing was recorded).
    Finished,
    /// Another replica recorded job `id` first with this request's `Idempotency-Key` (made by
    /// the same request): answer with that one (202); this one is cancelled.
    Elsewhere(String),
    /// Expired or unknown.
    Gone(Lookup<()>),
}

/// Recovered jobs counted in `beltrami_jobs_recovered_total{state}`.
fn count_recovered(state: &'static str) {
    metrics::counter!("beltrami_jobs_recovered_total", "state" => state).increment(1);
}

impl JobManager {
    /// Runs `f` on the store: on a blocking thread when it is durable (disk I/O), inline
    /// otherwise.
    pub(super) async fn on_store<T: Send + 'static>(
        &self,
        f: impl FnOnce(&dyn JobStore) -> Result<T, StoreError> + Send + 'static,
    ) -> Result<T, StoreError> {
        let store = self.inner.store.clone();
        if !store.durable() {
            return f(&*store);
        }
        tokio::task::spawn_blocking(move || f(&*store))
            .await
            .unwrap_or_else(|e| Err(StoreError::Task(e.to_string())))
    }

    /// Runs `f` on the store without waiting for it (expiry), logging a failure.
    pub(super) fn in_background(
        &self,
        f: impl FnOnce(&dyn JobStore) -> Result<(), StoreError> + Send + 'static,
    ) {
        let store = self.inner.store.clone();
        let run = move || {
            if let Err(e) = f(&*store) {
                tracing::error!(error = %e, "a job store update failed");
            }
        };
        if self.inner.store.durable() {
            tokio::task::spawn_blocking(run);
        } else {
            run();
        }
    }

    /// Records job `id` in the store if it is not yet: what the registry knows of it (its
    /// upload and parameters, its attempt if it runs). Returns once the record is on disk.
    pub(super) async fn record(&self, id: &str) -> Result<Promised, StoreError> {
        let (promised, ticket) = self.record_committed(id).await?;
        self.wait_recorded(ticket).await?;
        Ok(promised)
    }

    /// Returns once the record that `ticket` names is on disk (nothing to wait for: at once).
    pub(super) async fn wait_recorded(&self, ticket: RecordTicket) -> Result<(), StoreError> {
        if !ticket.pending() {
            return Ok(());
        }
        self.on_store(move |s| s.wait_recorded(ticket)).await
    }

    /// [`Self::record`] up to the record's commit: the job's later writes (its attempt's
    /// start) may follow at once, ordered after it; the ticket (pending if this call recorded
    /// the job) is for [`Self::wait_recorded`], which a 202 waits for.
    pub(super) async fn record_committed(
        &self,
        id: &str,
    ) -> Result<(Promised, RecordTicket), StoreError> {
        let gate = match self.lock().get(id) {
            Some(Entry::Live(j)) => j.gate.clone(),
            Some(Entry::Expired(_, reason)) => {
                return Ok((
                    Promised::Gone(Lookup::Expired(*reason)),
                    RecordTicket::default(),
                ));
            }
            None => return Ok((Promised::Gone(Lookup::NotFound), RecordTicket::default())),
        };
        let _held = gate.lock.lock().await;
        if gate.is_recorded() {
            return Ok((Promised::Pending, RecordTicket::default()));
        }
        let reservation;
        let job = {
            let registry = self.lock();
            let Some(Entry::Live(j)) = registry.get(id) else {
                return Ok((Promised::Gone(Lookup::NotFound), RecordTicket::default()));
            };
            if j.status.is_finished() {
                return Ok((Promised::Finished, RecordTicket::default()));
            }
            let Some((input, params)) = j.unrecorded.clone() else {
                return Ok((Promised::Finished, RecordTicket::default()));
            };
            reservation = result_reservation(&j.params, &input);
            NewJob {
                id: id.to_string(),
                kind: j.kind,
                params,
                accept: j.accept.clone(),
                created_at: j.created_at,
                input,
                running: (j.status == JobStatus::Running).then(|| {
                    let started = j.started_at.unwrap_or(j.created_at);
                    (j.attempt, started, self.inner.replica.clone())
                }),
                idempotency: j.idempotency.clone(),
                cost: j.cost,
            }
        };
        let ticket = self.on_store(move |s| s.insert_committed(&job)).await?;
        if self.is_durable() {
            // Committed, not queued yet: a `kill -9` here keeps it (the kernel has the WAL).
            crash_point(CrashPoint::AfterCommit);
        }
        gate.recorded.store(true, Ordering::Release);
        if let Some(Entry::Live(j)) = self.lock().get_mut(id) {
            j.unrecorded = None;
            self.reserve_result(j, reservation);
        }
        Ok((Promised::Pending, ticket))
    }

    /// Records job `id` before its 202 leaves (a waiting request's wait expired): a 202 is a
    /// promise. A store failure is a 503 problem. On a shared store, a job this replica does
    /// not hold is another replica's record, and one whose key another replica recorded first
    /// gives way to that job ([`JobManager::yield_key`]).
    pub async fn promise(&self, id: &str) -> Result<Promised, Problem> {
        match self.record(id).await {
            Ok(Promised::Gone(Lookup::NotFound)) if self.is_shared() => {
                self.promised_in_store(id).await
            }
            Ok(promised) => Ok(promised),
            Err(StoreError::KeyTaken) => self.yield_key(id).await.map(Promised::Elsewhere),
            Err(e) => Err(super::model::store_unavailable(&e)),
        }
    }

    /// Removes the record of a job the queue refused.
    pub(super) async fn forget_record(&self, id: &str) {
        let id = id.to_string();
        if let Err(e) = self.on_store(move |s| s.remove(&id)).await {
            tracing::error!(error = %e, "removing a refused job's record failed");
        }
    }

    /// Records a client's cancellation of recorded job `j` while it was queued.
    pub(super) fn record_cancelled_in_queue(&self, j: &Job) {
        if !j.gate.is_recorded() {
            return;
        }
        let (gate, id) = (j.gate.clone(), j.id.clone());
        let finished = Finished {
            status: JobStatus::Cancelled,
            at: OffsetDateTime::now_utc(),
            error: None,
            result: None,
            output_bytes: 0,
        };
        let manager = self.clone();
        tokio::spawn(async move {
            let _held = gate.lock.lock().await;
            let done = manager.store_cancel_queued(&id, finished).await;
            if let Err(e) = done {
                tracing::error!(error = %e, "recording a cancellation failed");
            }
        });
    }

    /// A recovered job's input, read from the store when it starts.
    pub(super) async fn stored_input(&self, id: &str) -> Option<Input> {
        let job = id.to_string();
        match self.on_store(move |s| s.input(&job)).await {
            Ok(input) => input,
            Err(e) => {
                tracing::error!(job = id, error = %e, "reading a recorded input failed");
                None
            }
        }
    }

    /// Puts recorded job `id` back in the store's queue (a shutdown stopped it).
    pub(super) async fn record_requeued(&self, id: &str) {
        if let Err(e) = self.store_requeue(id).await {
            tracing::error!(job = id, error = %e, "requeueing a stopped job failed");
        }
    }

    /// Records the end of recorded job `id` at `at` (a succeeded one's result rendered first)
    /// and returns the stored result: its description and its bytes, which the registry
    /// keeps with the engine result so that a fetch asking for the stored representation is
    /// served them rather than a second render. The memory store is given no result: the
    /// registry holds the engine result for as long as the store's record lives, and a
    /// fetch renders it then.
    pub(super) async fn record_finished(
        &self,
        id: &str,
        output: &Result<Arc<Output>, Error>,
        at: OffsetDateTime,
    ) -> Option<RenderedResult> {
        let (params, accept) = match self.lock().get(id) {
            Some(Entry::Live(j)) => (j.params.clone(), j.accept.clone()),
            _ => return None,
        };
        let (status, error, rendered) = match output {
            Ok(_) if !self.is_durable() => (JobStatus::Succeeded, None, None),
            Ok(output) => {
                let (render, output) = (self.inner.codec.render, output.clone());
                let rendered = self
                    .on_pool(move || render(accept.as_deref(), &params, &output))
                    .await
                    .and_then(|r| r);
                // A result the recorded `Accept` cannot have (a complex asked for as GLB) is
                // not stored: the fetch then answers the same problem the POST would have.
                if let Err(problem) = &rendered {
                    tracing::warn!(job = id, detail = problem.detail, "no stored result");
                }
                (JobStatus::Succeeded, None, rendered.ok())
            }
            Err(Error::Cancelled) => (JobStatus::Cancelled, None, None),
            Err(Error::Rejected(r)) => (JobStatus::Failed, Some(Problem::from(r.clone())), None),
        };
        let output_bytes = output.as_ref().map_or(0, |o| o.estimated_bytes());
        let finished = Finished {
            status,
            at,
            error,
            result: rendered.as_ref().map(|r| r.description.clone()),
            output_bytes,
        };
        if self.is_durable() {
            crash_point(CrashPoint::BeforeResult);
        }
        let bytes = rendered.as_ref().map(|r| r.bytes.clone());
        match self.store_finish(id, finished, bytes).await {
            Ok(()) => rendered,
            Err(e) => {
                tracing::error!(job = id, error = %e, "recording a job's end failed");
                None
            }
        }
    }

    /// The stored result of job `id`, to stream.
    pub async fn stored_result(&self, id: &str) -> Result<Option<ResultBody>, Problem> {
        let job = id.to_string();
        self.on_store(move |s| s.result(&job))
            .await
            .map_err(|e| super::model::store_unavailable(&e))
    }

    /// Fills the registry from a durable store's records and returns the jobs to queue again,
    /// oldest first. A memory store starts empty.
    pub(super) async fn recover(&self) -> Result<Vec<Queued>, StoreError> {
        if !self.is_durable() {
            return Ok(Vec::new());
        }
        let records = self.on_store(|s| s.all()).await?;
        let mut queue = Vec::new();
        for record in records {
            let id = record.id.clone();
            match self.recover_one(record).await {
                Ok(Some(job)) => queue.push(*job),
                Ok(None) => {}
                Err(e) => tracing::error!(job = id, error = %e, "a job could not be recovered"),
            }
        }
        self.inner.queued.fetch_add(queue.len(), Ordering::Relaxed);
        metrics::gauge!("beltrami_queue_depth").set(self.queue_depth() as f64);
        tracing::info!(queued = queue.len(), "recovered the job store");
        Ok(queue)
    }

    /// Puts one record in the registry; `Some`: the job to queue again.
    async fn recover_one(&self, record: JobRecord) -> Result<Option<Box<Queued>>, StoreError> {
        let id = record.id.clone();
        if self.is_shared() && matches!(record.state, RecordState::Queued | RecordState::Running) {
            // Claimed from the shared queue, by whichever replica is free (shared.rs).
            let interrupted = record.state == RecordState::Running;
            count_recovered(if interrupted { "interrupted" } else { "queued" });
            if let Some(key) = &record.idempotency {
                self.restore_key(key, &id);
            }
            return Ok(None);
        }
        if let RecordState::Expired { reason, at } = record.state {
            count_recovered("expired");
            let entry = Entry::Expired(instant_of(at), reason);
            self.lock().insert(id, entry);
            return Ok(None);
        }
        let params = (self.inner.codec.parse)(record.kind, &record.params);
        let mut state = record.state.clone();
        if record.state == RecordState::Running && record.attempt >= self.inner.max_attempts {
            let problem = crashed_repeatedly(record.attempt);
            state = self.finish_recovered(&id, record.kind, problem).await?;
        } else if let (Err(problem), RecordState::Queued | RecordState::Running) = (&params, &state)
        {
            state = self
                .finish_recovered(&id, record.kind, problem.clone())
                .await?;
        }
        let Ok(params) = params else {
            return Ok(None); // a finished job whose parameters no longer parse
        };
        let mut job = Job {
            kind: record.kind,
            started_at: record.started_at,
            attempt: record.attempt,
            replica: record.replica.clone(),
            accept: record.accept.clone(),
            gate: Arc::new(RecordGate::recorded()),
            idempotency: record.idempotency.clone(),
            ..Job::queued(id.clone(), params.clone(), record.created_at)
        };
        let control = job.control.clone();
        if let Some(key) = &record.idempotency {
            self.restore_key(key, &id);
        }
        let recovered = match state {
            RecordState::Finished(f) => {
                count_recovered(f.status.name());
                job.status = f.status;
                job.finished_at = Some(f.at);
                job.finished_instant = Some(instant_of(f.at));
                job.error = f.error;
                job.control.set_progress(1.0);
                job.done.send_replace(true);
                // Served from its file: no engine result in memory, outside the budget.
                job.stored_result = f.result;
                None
            }
            RecordState::Queued | RecordState::Running => {
                count_recovered(if record.state == RecordState::Running {
                    "interrupted"
                } else {
                    "queued"
                });
                Some(Box::new(Queued {
                    id: id.clone(),
                    input: None,
                    params,
                    control,
                }))
            }
            RecordState::Expired { .. } => None,
        };
        self.lock().insert(id, Entry::Live(Box::new(job)));
        Ok(recovered)
    }

    /// Fails recovered job `id` with `problem` in the store; returns its new state.
    async fn finish_recovered(
        &self,
        id: &str,
        kind: JobKind,
        problem: Problem,
    ) -> Result<RecordState, StoreError> {
        let finished = Finished {
            status: JobStatus::Failed,
            at: OffsetDateTime::now_utc(),
            error: Some(problem),
            result: None,
            output_bytes: 0,
        };
        let (job, record) = (id.to_string(), finished.clone());
        self.on_store(move |s| s.finish(&job, &record, None))
            .await?;
        count_finished(kind, JobStatus::Failed);
        Ok(RecordState::Finished(finished))
    }
}

/// The `Instant` that was `at` (wall clock): now minus the time since; now if `at` is ahead.
fn instant_of(at: OffsetDateTime) -> Instant {
    let ago = OffsetDateTime::now_utc() - at;
    let now = Instant::now();
    ago.try_into()
        .ok()
        .and_then(|ago: std::time::Duration| now.checked_sub(ago))
        .unwrap_or(now)
}

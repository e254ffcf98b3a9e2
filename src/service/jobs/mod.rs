//! Jobs: a bounded queue in two lanes ([`lanes`]: small jobs first, one worker reserved for
//! them) feeding a fixed set of worker tasks, each handing its job to the dedicated rayon pool
//! (geometry never runs on a tokio thread) and awaiting it via a oneshot.
//!
//! - The registry of live jobs is a `HashMap<id, Entry>` behind a `std::sync::Mutex` (held only
//!   for short, non-async sections). A job is `queued` -> `running` -> `succeeded` | `failed` |
//!   `cancelled`; a queued job that is cancelled never starts.
//! - A full queue is refused at once, never waited on: the HTTP layer answers 503 with
//!   `Retry-After`.
//! - Cancellation sets a flag the computation checks between stages (before reading, after
//!   reading, between glTF meshes, before returning); the job then reads `cancelled`.
//! - A job that computes for longer than `--max-job-seconds` is stopped the way a cancellation
//!   stops it and fails with `job-timeout` ([`worker`]).
//! - A result promised to a client (its job was answered 202) is kept for its retention time,
//!   never evicted early; results of requests answered 200 are kept for the short
//!   `--sync-result-retention-s` and are the first the memory budget evicts. An expired id is
//!   remembered (a tombstone, with the [`ExpiryReason`]) and answers 410 saying which
//!   ([`retention`]: the eviction policy). While promised results fill the budget, new
//!   `respond-async` work is refused (`result-budget-full`) unless the store is durable.
//! - A job promised to a client (a 202) is recorded in the [`store`] first; with a durable
//!   store (`--data-dir`) it survives a crash and a restart recovers it ([`durable`]).

mod crash;
pub mod durable;
mod idempotency;
mod idle;
mod lanes;
mod model;
mod retention;
mod shared;
pub mod store;
mod worker;

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use bytes::Bytes;
use time::OffsetDateTime;
use tokio::sync::{oneshot, watch};

pub use self::durable::{JobCodec, Promised, RenderedResult};
use self::idempotency::KeyEntry;
pub use self::idempotency::{KeyClaim, KeyGuard};
use self::lanes::{Lane, Lanes, job_cost, reserves_small_worker, result_reservation};
pub use self::model::{
    ExpiryReason, JobKind, JobSnapshot, JobStatus, Lookup, SHUTDOWN_RETRY_AFTER_S,
    STORE_RETRY_AFTER_S, rfc3339, shutting_down,
};
use self::model::{count_finished, queue_full, store_unavailable};
use self::store::{IdempotencyKey, JobStore, StoredParams, StoredResult};
use crate::pipeline::{Control, Input, Limits, Output, Task};
use crate::service::config::ServiceConfig;
use crate::service::problem::Problem;

/// The job [`JobManager::submit`] answers a request with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Submitted {
    /// The request made job `id`.
    New(String),
    /// Job `id`, which the same request (its `Idempotency-Key` and fingerprint) made first on
    /// another replica sharing the store, recorded while this one was being accepted.
    Existing(String),
}

/// A job as the registry keeps it.
#[derive(Debug)]
pub struct Job {
    pub id: String,
    pub kind: JobKind,
    pub status: JobStatus,
    pub params: Task,
    pub control: Arc<Control>,
    pub created_at: OffsetDateTime,
    pub started_at: Option<OffsetDateTime>,
    pub finished_at: Option<OffsetDateTime>,
    finished_instant: Option<Instant>,
    pub error: Option<Problem>,
    pub output: Option<Arc<Output>>,
    /// `output`'s estimated size, counted in `Inner::result_bytes` while `output` is held.
    output_bytes: usize,
    /// Of `output_bytes`, what counts in `Inner::promised_bytes` (a promised result held in
    /// memory only: a memory store's); 0 otherwise.
    promised_bytes: usize,
    /// What this promised, unfinished job reserves of the result budget in
    /// `Inner::reserved_bytes` until its result is held or it ends otherwise (memory store
    /// only; [`JobManager::reserve_result_budget`]); 0 otherwise.
    reserved_bytes: usize,
    done: watch::Sender<bool>,
    /// Attempts started (see [`JobSnapshot::attempt`]).
    attempt: u32,
    replica: Option<String>,
    /// The `Accept` of the `POST`: a stored result is rendered as it asks.
    accept: Option<String>,
    /// What the store needs to record the job and only the registry has (the upload, the
    /// query it was parsed from), until the job is recorded or finishes.
    unrecorded: Option<(Input, StoredParams)>,
    /// Orders the store's writes for this job ([`durable::RecordGate`]).
    gate: Arc<durable::RecordGate>,
    stored_result: Option<StoredResult>,
    /// The stored result's bytes, kept in memory with `output` (and counted with it in
    /// `output_bytes`) and dropped with it: a fetch that asks for the stored representation
    /// is answered them, not a second render.
    stored_bytes: Option<Bytes>,
    /// Cancelled by a client (`DELETE`, or a waiting client gone), not by a shutdown: only
    /// such a cancellation is final in the store.
    cancelled_by_client: bool,
    /// The `Idempotency-Key` that names this job, released when the job expires.
    idempotency: Option<IdempotencyKey>,
    /// Its cost ([`lanes::job_cost`]) when it was submitted here, for the store.
    cost: Option<u64>,
}

impl Job {
    /// A job of `params` as it is first queued, created at `created_at`: nothing run, no
    /// result, not recorded, no key. Submission and recovery set what they know beyond it.
    fn queued(id: String, params: Task, created_at: OffsetDateTime) -> Self {
        let (done, _) = watch::channel(false);
        Job {
            id,
            kind: JobKind::of(&params),
            status: JobStatus::Queued,
            params,
            control: Arc::default(),
            created_at,
            started_at: None,
            finished_at: None,
            finished_instant: None,
            error: None,
            output: None,
            output_bytes: 0,
            promised_bytes: 0,
            reserved_bytes: 0,
            done,
            attempt: 0,
            replica: None,
            accept: None,
            unrecorded: None,
            gate: Arc::default(),
            stored_result: None,
            stored_bytes: None,
            cancelled_by_client: false,
            idempotency: None,
            cost: None,
        }
    }

    /// Marks the job running here, on `replica`, in `attempt` from `started`.
    fn run_here(&mut self, started: OffsetDateTime, attempt: u32, replica: &str) {
        self.status = JobStatus::Running;
        self.started_at = Some(started);
        self.attempt = attempt;
        self.replica = Some(replica.to_string());
    }
}

enum Entry {
    Live(Box<Job>),
    /// Expired at this instant, for this reason.
    Expired(Instant, ExpiryReason),
}

/// A job on its way to a worker; `input` is `None` for a recovered job (read from the store
/// when it starts, so that a restart does not hold every queued upload in memory).
#[derive(Debug)]
struct Queued {
    id: String,
    input: Option<Input>,
    params: Task,
    control: Arc<Control>,
}

struct Inner {
    registry: Mutex<HashMap<String, Entry>>,
    /// `Idempotency-Key`s and what they name ([`idempotency`]); locked after `registry`.
    keys: Mutex<HashMap<String, KeyEntry>>,
    store: Arc<dyn JobStore>,
    codec: JobCodec,
    /// The queued jobs, in their lanes.
    lanes: Lanes,
    queued: AtomicUsize,
    running: AtomicUsize,
    draining: AtomicBool,
    /// Estimated bytes of the engine results held in memory (`--result-memory-bytes`).
    result_bytes: AtomicUsize,
    /// Of `result_bytes`, the promised results that only memory holds, which the budget never
    /// evicts: when they reach it, new `respond-async` work is refused.
    promised_bytes: AtomicUsize,
    /// Sum of the live jobs' `reserved_bytes`: promised results not yet computed.
    reserved_bytes: AtomicUsize,
    /// The results the budget may evict, in finish order ([`retention::Evictable`]). Locked
    /// after `registry`.
    evictable: Mutex<retention::Evictable>,
    pool: Arc<rayon::ThreadPool>,
    limits: Limits,
    retention: Duration,
    /// How long a result answered 200 is kept (`--sync-result-retention-s`, at most
    /// `retention`).
    sync_retention: Duration,
    result_budget: usize,
    debug_delay: Duration,
    /// The longest a job may compute (`--max-job-seconds`); `None`: no limit.
    max_job_time: Option<Duration>,
    /// Attempts after which a job that keeps crashing the process fails (`--max-attempts`).
    max_attempts: u32,
    /// This process's name in job documents (`--replica-name`, else the host name).
    replica: String,
    /// Wakes the drain waiter when a job finishes.
    finished: tokio::sync::Notify,
    /// Wakes the idle workers when a shared store announces new work ([`shared`]).
    work_announced: Arc<tokio::sync::Notify>,
}

/// The job system: cheap to clone (an `Arc`).
#[derive(Clone)]
pub struct JobManager {
    inner: Arc<Inner>,
}

impl JobManager {
    /// Starts `config.workers` worker tasks and the expiry task on the current tokio runtime,
    /// over `store`; a durable store's jobs are recovered first ([`durable`]). `codec` parses
    /// a recorded job's parameters and renders its stored result (the HTTP layer's).
    pub async fn start(
        config: &ServiceConfig,
        pool: Arc<rayon::ThreadPool>,
        store: Arc<dyn JobStore>,
        codec: JobCodec,
    ) -> Result<Self, store::StoreError> {
        let inner = Arc::new(Inner {
            registry: Mutex::new(HashMap::new()),
            keys: Mutex::new(HashMap::new()),
            store,
            codec,
            lanes: Lanes::new(config.queue_capacity),
            queued: AtomicUsize::new(0),
            running: AtomicUsize::new(0),
            draining: AtomicBool::new(false),
            result_bytes: AtomicUsize::new(0),
            promised_bytes: AtomicUsize::new(0),
            reserved_bytes: AtomicUsize::new(0),
            evictable: Mutex::default(),
            pool,
            limits: config.job_limits(),
            retention: config.retention(),
            sync_retention: config.sync_retention(),
            result_budget: config.result_memory_bytes,
            debug_delay: Duration::from_millis(config.debug_job_delay_ms),
            max_job_time: (config.max_job_seconds > 0)
                .then(|| Duration::from_secs(config.max_job_seconds)),
            max_attempts: config.max_attempts.max(1),
            replica: config.replica(),
            finished: tokio::sync::Notify::new(),
            work_announced: Arc::default(),
        });
        let manager = JobManager { inner };
        let recovered = manager.recover().await?;
        if manager.is_shared() {
            manager.start_sharing().await?;
        }
        let workers = config.workers.max(1);
        for n in 0..workers {
            let small_only = n == 0 && reserves_small_worker(workers);
            let m = manager.clone();
            tokio::spawn(async move { m.worker(small_only).await });
        }
        if !recovered.is_empty() {
            // Recovered jobs may outnumber the queue's capacity: wait for room, in order. Their
            // inputs are read when they start, so their cost is not known: the large lane.
            let m = manager.clone();
            tokio::spawn(async move {
                for job in recovered {
                    m.inner.lanes.push_waiting(job, Lane::Large).await;
                }
            });
        }
        let weak = Arc::downgrade(&manager.inner);
        let period =
            (config.sync_retention() / 4).clamp(Duration::from_millis(20), Duration::from_secs(5));
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(period);
            let mut trim = idle::IdleTrim::default();
            loop {
                tick.tick().await;
                let Some(inner) = weak.upgrade() else { break };
                let manager = JobManager { inner };
                manager.expire();
                let idle = manager.running() == 0 && manager.queue_depth() == 0;
                trim.after_tick(idle, manager.result_bytes());
            }
        });
        Ok(manager)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<String, Entry>> {
        self.inner
            .registry
            .lock()
            .unwrap_or_else(|e| e.into_inner())
    }

    pub fn queue_depth(&self) -> usize {
        self.inner.queued.load(Ordering::Relaxed)
    }

    /// Jobs computing now.
    pub fn running(&self) -> usize {
        self.inner.running.load(Ordering::Relaxed)
    }

    /// Estimated bytes of the engine results held in memory (for `/metrics`).
    pub fn result_bytes(&self) -> usize {
        self.inner.result_bytes.load(Ordering::Relaxed)
    }

    /// Of [`Self::result_bytes`], the promised results the budget may not evict (for
    /// `/metrics`).
    pub fn promised_result_bytes(&self) -> usize {
        self.inner.promised_bytes.load(Ordering::Relaxed)
    }

    /// What promised jobs not yet finished reserve of the result budget (for `/metrics`).
    pub fn reserved_result_bytes(&self) -> usize {
        self.inner.reserved_bytes.load(Ordering::Relaxed)
    }

    pub fn is_draining(&self) -> bool {
        self.inner.draining.load(Ordering::Relaxed)
    }

    /// Whether jobs survive the process (`--data-dir`).
    pub fn is_durable(&self) -> bool {
        self.inner.store.durable()
    }

    /// Queues a job; a full queue or a draining server is a 503 problem. `params` are what
    /// `task` was parsed from and `accept` the request's `Accept`, for the store. With
    /// `promise`, the job's record is committed before it is queued and on disk before this
    /// returns (a `respond-async` request: its 202 is a promise); otherwise only when its wait
    /// expires ([`Self::promise`]).
    /// `key`: the request's claimed `Idempotency-Key`, which names the job once it is queued.
    pub async fn submit(
        &self,
        input: Input,
        task: Task,
        params: StoredParams,
        accept: Option<String>,
        promise: bool,
        key: Option<KeyGuard>,
    ) -> Result<Submitted, Problem> {
        if self.is_draining() {
            return Err(shutting_down());
        }
        let reserved_bytes = if promise {
            self.reserve_result_budget(result_reservation(&task, &input))?
        } else {
            0
        };
        let cost = job_cost(&task, &input);
        let lane = Lane::of_cost(cost);
        let id = uuid::Uuid::new_v4().simple().to_string();
        let job = Job {
            accept,
            cost: Some(cost),
            unrecorded: Some((input.clone(), params)),
            idempotency: key.as_ref().and_then(KeyGuard::key),
            reserved_bytes,
            ..Job::queued(id.clone(), task.clone(), OffsetDateTime::now_utc())
        };
        let (control, kind) = (job.control.clone(), job.kind);
        // Insert first so that a worker that picks the job up at once finds it.
        self.lock().insert(id.clone(), Entry::Live(Box::new(job)));
        // A promised job is queued once its record is committed, and runs while the record is
        // flushed (SQLite's fsync, PostgreSQL's WAL flush); the 202 waits for that below.
        let mut record_ticket = store::RecordTicket::default();
        if promise {
            match self.record_committed(&id).await {
                Ok((_, ticket)) => record_ticket = ticket,
                Err(e) => {
                    self.unregister(&id);
                    return match (e, key.as_ref().and_then(KeyGuard::key)) {
                        // Another replica recorded a job with this key first: that one answers.
                        (store::StoreError::KeyTaken, Some(key)) => {
                            self.taken_key(&key).await.map(Submitted::Existing)
                        }
                        (e, _) => Err(store_unavailable(&e)),
                    };
                }
            }
        }
        self.inner.queued.fetch_add(1, Ordering::Relaxed);
        let queued = Queued {
            id: id.clone(),
            input: Some(input),
            params: task,
            control,
        };
        match self.inner.lanes.try_push(queued, lane) {
            Ok(()) => {
                // A record that did not reach the disk is no promise: 503. The job stays
                // queued (committed, it may be on disk after all); its key is not bound here,
                // and a retry with it finds the job by the store's key (`KeyTaken`).
                self.wait_recorded(record_ticket)
                    .await
                    .map_err(|e| store_unavailable(&e))?;
                if let Some(key) = key {
                    key.bind(&id);
                }
                metrics::gauge!("beltrami_queue_depth").set(self.queue_depth() as f64);
                metrics::counter!("beltrami_jobs_submitted_total", "kind" => kind.name())
                    .increment(1);
                Ok(Submitted::New(id))
            }
            Err(_) => {
                self.inner.queued.fetch_sub(1, Ordering::Relaxed);
                self.unregister(&id);
                if promise {
                    self.forget_record(&id).await;
                }
                Err(queue_full())
            }
        }
    }

    /// Removes job `id`, refused before it was queued, from the registry, with what it reserved.
    fn unregister(&self, id: &str) {
        if let Some(Entry::Live(mut j)) = self.lock().remove(id) {
            self.release_reservation(&mut j);
        }
    }

    /// A snapshot of job `id`.
    pub fn get(&self, id: &str) -> Lookup<JobSnapshot> {
        match self.lock().get(id) {
            None => Lookup::NotFound,
            Some(Entry::Expired(_, reason)) => Lookup::Expired(*reason),
            Some(Entry::Live(j)) => Lookup::Found(JobSnapshot {
                id: j.id.clone(),
                kind: j.kind,
                status: j.status,
                progress: if j.status == JobStatus::Succeeded {
                    1.0
                } else {
                    j.control.progress()
                },
                created_at: j.created_at,
                started_at: j.started_at,
                finished_at: j.finished_at,
                error: j.error.clone(),
                output: j.output.clone(),
                stored_result: j.stored_result.clone(),
                stored_bytes: j.stored_bytes.clone(),
                params: j.params.clone(),
                attempt: j.attempt,
                replica: j.replica.clone(),
            }),
        }
    }

    /// Waits up to `wait` for job `id` to finish; returns its snapshot either way.
    pub async fn wait(&self, id: &str, wait: Duration) -> Lookup<JobSnapshot> {
        let rx = match self.lock().get(id) {
            Some(Entry::Live(j)) => j.done.subscribe(),
            Some(Entry::Expired(_, reason)) => return Lookup::Expired(*reason),
            None => return Lookup::NotFound,
        };
        let mut rx = rx;
        let _ = tokio::time::timeout(wait, rx.wait_for(|done| *done)).await;
        self.get(id)
    }

    /// Cancels job `id` for a client: a queued job is cancelled at once, a running one at its
    /// next check. A recorded job's cancellation is recorded too.
    pub fn cancel(&self, id: &str) -> Lookup<()> {
        self.cancel_for(id, true)
    }

    /// Cancels job `id`; `by_client` false: for a shutdown, which a durable store does not
    /// record (the job runs again after the restart).
    fn cancel_for(&self, id: &str, by_client: bool) -> Lookup<()> {
        let mut registry = self.lock();
        match registry.get_mut(id) {
            None => Lookup::NotFound,
            Some(Entry::Expired(_, reason)) => Lookup::Expired(*reason),
            Some(Entry::Live(j)) => {
                j.control.cancel.store(true, Ordering::Relaxed);
                j.cancelled_by_client |= by_client && !j.status.is_finished();
                if j.status == JobStatus::Queued {
                    self.release_reservation(j);
                    j.status = JobStatus::Cancelled;
                    j.finished_at = Some(OffsetDateTime::now_utc());
                    j.finished_instant = Some(Instant::now());
                    count_finished(j.kind, j.status);
                    j.done.send_replace(true);
                    if by_client {
                        self.record_cancelled_in_queue(j);
                    }
                }
                Lookup::Found(())
            }
        }
    }

    /// Stops taking jobs, cancels the queued ones, and waits up to `grace` for the running ones
    /// to finish; those still running then are cancelled (they stop at their next check).
    /// A durable store keeps the cancelled jobs queued: they run after the restart.
    pub async fn drain(&self, grace: Duration) {
        self.inner.draining.store(true, Ordering::SeqCst);
        self.cancel_all(JobStatus::Queued);
        let deadline = tokio::time::Instant::now() + grace;
        loop {
            let notified = self.inner.finished.notified();
            tokio::pin!(notified);
            notified.as_mut().enable();
            if self.inner.running.load(Ordering::SeqCst) == 0 {
                return;
            }
            if tokio::time::timeout_at(deadline, notified).await.is_err() {
                break;
            }
        }
        self.cancel_all(JobStatus::Running);
        if self.is_durable() {
            // Let the stopped jobs put their records back in the queue before the process
            // ends (they stop at their next check).
            let deadline = tokio::time::Instant::now() + Duration::from_secs(2);
            loop {
                let notified = self.inner.finished.notified();
                tokio::pin!(notified);
                notified.as_mut().enable();
                if self.inner.running.load(Ordering::SeqCst) == 0
                    || tokio::time::timeout_at(deadline, notified).await.is_err()
                {
                    break;
                }
            }
        }
    }

    /// Cancels every live job in `status`, for a shutdown.
    fn cancel_all(&self, status: JobStatus) {
        let ids: Vec<String> = self
            .lock()
            .iter()
            .filter_map(|(id, e)| match e {
                Entry::Live(j) if j.status == status => Some(id.clone()),
                _ => None,
            })
            .collect();
        for id in ids {
            self.cancel_for(&id, false);
        }
    }

    /// Runs `f` on the compute pool and awaits it (rendering results).
    pub async fn on_pool<T: Send + 'static>(
        &self,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, Problem> {
        let (tx, rx) = oneshot::channel();
        self.inner.pool.spawn(move || {
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
            let _ = tx.send(r);
        });
        match rx.await {
            Ok(Ok(v)) => Ok(v),
            _ => Err(Problem::internal(
                "rendering the result failed unexpectedly",
            )),
        }
    }
}

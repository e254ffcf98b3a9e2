//! Jobs: a bounded queue feeding a fixed set of worker tasks, each handing its job to the
//! dedicated rayon pool (geometry never runs on a tokio thread) and awaiting it via a oneshot.
//!
//! - The store is a `HashMap<id, Entry>` behind a `std::sync::Mutex` (held only for short,
//!   non-async sections). A job is `queued` -> `running` -> `succeeded` | `failed` |
//!   `cancelled`; a queued job that is cancelled never starts.
//! - A full queue is refused at once (`try_send`), never waited on: the HTTP layer answers 503
//!   with `Retry-After`.
//! - Cancellation sets a flag the computation checks between stages (before reading, after
//!   reading, between glTF meshes, before returning); the job then reads `cancelled`.
//! - A job that computes for longer than `--max-job-seconds` is stopped the way a cancellation
//!   stops it and fails with `job-timeout`.
//! - Finished jobs expire after the retention time, or earlier, oldest first, when finished
//!   results exceed the memory budget; an expired id is remembered (a tombstone, with the
//!   [`ExpiryReason`]) and answers 410 saying which.

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::http::StatusCode;
use serde::Serialize;
use time::OffsetDateTime;
use time::format_description::well_known::Rfc3339;
use tokio::sync::{mpsc, oneshot, watch};

use crate::pipeline::{Control, Error, Input, Limits, Output, Task, run};
use crate::service::config::ServiceConfig;
use crate::service::problem::Problem;

/// The states of a job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum JobStatus {
    Queued,
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

/// What a job computes: the POST route that made it (`Job.kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "kebab-case")]
pub enum JobKind {
    /// `POST /v1/curvature`.
    Curvature,
    /// `POST /v1/smooth`.
    Smooth,
    /// `POST /v1/fields/curvature`.
    FieldCurvature,
    /// `POST /v1/fields/smooth`.
    FieldSmooth,
}

impl JobKind {
    /// The kind of a job that runs `task`.
    pub fn of(task: &Task) -> Self {
        match task {
            Task::Curvature(_) => JobKind::Curvature,
            Task::Smooth(_) => JobKind::Smooth,
            Task::FieldCurvature(_) => JobKind::FieldCurvature,
            Task::FieldSmooth(_) => JobKind::FieldSmooth,
        }
    }

    /// The name jobs report (`curvature`, `smooth`, `field-curvature`, `field-smooth`).
    pub fn name(self) -> &'static str {
        match self {
            JobKind::Curvature => "curvature",
            JobKind::Smooth => "smooth",
            JobKind::FieldCurvature => "field-curvature",
            JobKind::FieldSmooth => "field-smooth",
        }
    }
}

impl JobStatus {
    pub fn is_finished(self) -> bool {
        matches!(
            self,
            JobStatus::Succeeded | JobStatus::Failed | JobStatus::Cancelled
        )
    }

    /// The status as the job document writes it (`succeeded`, ...).
    pub fn name(self) -> &'static str {
        match self {
            JobStatus::Queued => "queued",
            JobStatus::Running => "running",
            JobStatus::Succeeded => "succeeded",
            JobStatus::Failed => "failed",
            JobStatus::Cancelled => "cancelled",
        }
    }
}

/// Counts a job that reached its final `status` in `beltrami_jobs_finished_total{kind,status}`.
fn count_finished(kind: JobKind, status: JobStatus) {
    metrics::counter!(
        "beltrami_jobs_finished_total",
        "kind" => kind.name(),
        "status" => status.name()
    )
    .increment(1);
}

/// A job as the store keeps it.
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
    output_bytes: usize,
    done: watch::Sender<bool>,
}

/// What a client sees of a job at one moment.
#[derive(Debug, Clone)]
pub struct JobSnapshot {
    pub id: String,
    pub kind: JobKind,
    pub status: JobStatus,
    pub progress: f64,
    pub created_at: OffsetDateTime,
    pub started_at: Option<OffsetDateTime>,
    pub finished_at: Option<OffsetDateTime>,
    pub error: Option<Problem>,
    pub output: Option<Arc<Output>>,
    pub params: Task,
}

/// RFC 3339 in UTC with millisecond precision.
pub fn rfc3339(t: OffsetDateTime) -> String {
    let t = t
        .replace_nanosecond(t.millisecond() as u32 * 1_000_000)
        .unwrap_or(t);
    t.format(&Rfc3339).unwrap_or_default()
}

enum Entry {
    Live(Box<Job>),
    /// Expired at this instant, for this reason.
    Expired(Instant, ExpiryReason),
}

/// Why a finished job's result is gone (the 410 says which).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExpiryReason {
    /// Its retention time (`--job-retention-s`) passed after it finished.
    Retention,
    /// Removed early, oldest first, to keep the stored results under `--result-memory-bytes`.
    MemoryBudget,
}

/// Looking a job up.
pub enum Lookup<T> {
    Found(T),
    Expired(ExpiryReason),
    NotFound,
}

struct Queued {
    id: String,
    input: Input,
    params: Task,
    control: Arc<Control>,
}

struct Inner {
    store: Mutex<HashMap<String, Entry>>,
    queue: mpsc::Sender<Queued>,
    queued: AtomicUsize,
    running: AtomicUsize,
    draining: AtomicBool,
    result_bytes: AtomicUsize,
    /// Ids of the jobs that finished with an output, oldest first (finish order), for expiring
    /// the oldest results when over budget without scanning the store. Locked after `store`;
    /// ids whose result already expired are dropped from the front as they are met.
    with_output: Mutex<VecDeque<String>>,
    pool: Arc<rayon::ThreadPool>,
    limits: Limits,
    retention: Duration,
    result_budget: usize,
    debug_delay: Duration,
    /// The longest a job may compute (`--max-job-seconds`); `None`: no limit.
    max_job_time: Option<Duration>,
    /// Wakes the drain waiter when a job finishes.
    finished: tokio::sync::Notify,
}

/// The job system: cheap to clone (an `Arc`).
#[derive(Clone)]
pub struct JobManager {
    inner: Arc<Inner>,
}

impl JobManager {
    /// Starts `config.workers` worker tasks and the expiry task on the current tokio runtime.
    pub fn start(config: &ServiceConfig, pool: Arc<rayon::ThreadPool>) -> Self {
        let (tx, rx) = mpsc::channel(config.queue_capacity.max(1));
        let inner = Arc::new(Inner {
            store: Mutex::new(HashMap::new()),
            queue: tx,
            queued: AtomicUsize::new(0),
            running: AtomicUsize::new(0),
            draining: AtomicBool::new(false),
            result_bytes: AtomicUsize::new(0),
            with_output: Mutex::new(VecDeque::new()),
            pool,
            limits: config.job_limits(),
            retention: config.retention(),
            result_budget: config.result_memory_bytes,
            debug_delay: Duration::from_millis(config.debug_job_delay_ms),
            max_job_time: (config.max_job_seconds > 0)
                .then(|| Duration::from_secs(config.max_job_seconds)),
            finished: tokio::sync::Notify::new(),
        });
        let manager = JobManager { inner };
        let rx = Arc::new(tokio::sync::Mutex::new(rx));
        for _ in 0..config.workers.max(1) {
            let (m, rx) = (manager.clone(), rx.clone());
            tokio::spawn(async move { m.worker(rx).await });
        }
        let weak = Arc::downgrade(&manager.inner);
        let period =
            (config.retention() / 4).clamp(Duration::from_millis(20), Duration::from_secs(5));
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(period);
            loop {
                tick.tick().await;
                let Some(inner) = weak.upgrade() else { break };
                JobManager { inner }.expire();
            }
        });
        manager
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<String, Entry>> {
        self.inner.store.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub fn queue_depth(&self) -> usize {
        self.inner.queued.load(Ordering::Relaxed)
    }

    /// Estimated bytes of the stored results (for `/metrics`).
    pub fn result_bytes(&self) -> usize {
        self.inner.result_bytes.load(Ordering::Relaxed)
    }

    pub fn is_draining(&self) -> bool {
        self.inner.draining.load(Ordering::Relaxed)
    }

    /// Queues a job; a full queue or a draining server is a 503 problem.
    pub fn submit(&self, input: Input, params: Task) -> Result<String, Problem> {
        if self.is_draining() {
            return Err(shutting_down());
        }
        let id = uuid::Uuid::new_v4().simple().to_string();
        let control = Arc::new(Control::default());
        let (done, _) = watch::channel(false);
        let kind = JobKind::of(&params);
        let job = Job {
            id: id.clone(),
            kind,
            status: JobStatus::Queued,
            params: params.clone(),
            control: control.clone(),
            created_at: OffsetDateTime::now_utc(),
            started_at: None,
            finished_at: None,
            finished_instant: None,
            error: None,
            output: None,
            output_bytes: 0,
            done,
        };
        // Insert first so that a worker that picks the job up at once finds it.
        self.lock().insert(id.clone(), Entry::Live(Box::new(job)));
        self.inner.queued.fetch_add(1, Ordering::Relaxed);
        let queued = Queued {
            id: id.clone(),
            input,
            params,
            control,
        };
        match self.inner.queue.try_send(queued) {
            Ok(()) => {
                metrics::gauge!("beltrami_queue_depth").set(self.queue_depth() as f64);
                metrics::counter!("beltrami_jobs_submitted_total", "kind" => kind.name())
                    .increment(1);
                Ok(id)
            }
            Err(e) => {
                self.inner.queued.fetch_sub(1, Ordering::Relaxed);
                self.lock().remove(&id);
                Err(match e {
                    mpsc::error::TrySendError::Full(_) => Problem::new(
                        StatusCode::SERVICE_UNAVAILABLE,
                        "queue-full",
                        "Queue full",
                        "the job queue is full; retry later",
                    )
                    .retry_after(2),
                    mpsc::error::TrySendError::Closed(_) => shutting_down(),
                })
            }
        }
    }

    async fn worker(self, rx: Arc<tokio::sync::Mutex<mpsc::Receiver<Queued>>>) {
        loop {
            let next = rx.lock().await.recv().await;
            let Some(job) = next else { break };
            self.inner.queued.fetch_sub(1, Ordering::Relaxed);
            metrics::gauge!("beltrami_queue_depth").set(self.queue_depth() as f64);
            self.run_one(job).await;
        }
    }

    async fn run_one(&self, job: Queued) {
        {
            let mut store = self.lock();
            let Some(Entry::Live(j)) = store.get_mut(&job.id) else {
                return;
            };
            if j.status != JobStatus::Queued {
                return; // cancelled while queued
            }
            j.status = JobStatus::Running;
            j.started_at = Some(OffsetDateTime::now_utc());
        }
        self.inner.running.fetch_add(1, Ordering::SeqCst);
        let started = Instant::now();
        let (tx, rx) = oneshot::channel();
        let limits = self.inner.limits;
        let delay = self.inner.debug_delay;
        let control = job.control.clone();
        let kind = JobKind::of(&job.params).name();
        self.inner.pool.spawn(move || {
            let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                run(&job.input, &job.params, &limits, &control, delay)
            }));
            let _ = tx.send(result);
        });
        let (received, timed_out) = match self.inner.max_job_time {
            Some(limit) => {
                let mut rx = rx;
                match tokio::time::timeout(limit, &mut rx).await {
                    Ok(received) => (received, None),
                    Err(_) => {
                        // Over the time limit: the computation stops at its next check, as
                        // for a cancellation, and the job fails with `job-timeout`.
                        job.control.cancel.store(true, Ordering::Relaxed);
                        (rx.await, Some(limit))
                    }
                }
            }
            None => (rx.await, None),
        };
        let result = match (received, timed_out) {
            (Ok(Ok(Err(Error::Cancelled))), Some(limit)) => {
                Err(Error::Rejected(job_timeout(limit)))
            }
            (Ok(Ok(result)), _) => result,
            (Ok(Err(_)) | Err(_), _) => Err(Error::Rejected(crate::pipeline::Rejection::internal(
                "the computation failed unexpectedly",
            ))),
        };
        let outcome = match &result {
            Ok(_) => "succeeded",
            Err(Error::Cancelled) => "cancelled",
            Err(Error::Rejected(_)) => "failed",
        };
        metrics::histogram!("beltrami_job_duration_seconds", "kind" => kind, "outcome" => outcome)
            .record(started.elapsed().as_secs_f64());
        if let Ok(output) = &result {
            metrics::counter!("beltrami_vertices_processed_total")
                .increment(output.vertex_count() as u64);
        }
        self.finish(&job.id, result);
        self.inner.running.fetch_sub(1, Ordering::SeqCst);
        self.inner.finished.notify_waiters();
    }

    fn finish(&self, id: &str, result: Result<Output, Error>) {
        let mut store = self.lock();
        let Some(Entry::Live(j)) = store.get_mut(id) else {
            return;
        };
        j.finished_at = Some(OffsetDateTime::now_utc());
        j.finished_instant = Some(Instant::now());
        match result {
            Ok(output) => {
                j.status = JobStatus::Succeeded;
                j.control.set_progress(1.0);
                j.output_bytes = output.estimated_bytes();
                self.inner
                    .result_bytes
                    .fetch_add(j.output_bytes, Ordering::Relaxed);
                j.output = Some(Arc::new(output));
                self.finish_order().push_back(id.to_string());
            }
            Err(Error::Cancelled) => j.status = JobStatus::Cancelled,
            Err(Error::Rejected(r)) => {
                j.status = JobStatus::Failed;
                j.error = Some(Problem::from(r));
            }
        }
        count_finished(j.kind, j.status);
        j.done.send_replace(true);
        drop(store);
        self.enforce_budget();
    }

    fn finish_order(&self) -> std::sync::MutexGuard<'_, VecDeque<String>> {
        self.inner
            .with_output
            .lock()
            .unwrap_or_else(|e| e.into_inner())
    }

    /// Expires the oldest finished results while the total exceeds the budget (the newest one
    /// is kept even if it alone is over). O(1) per expired result: the results are kept in
    /// finish order (this used to sort every stored result on every finish once over budget).
    fn enforce_budget(&self) {
        if self.inner.result_bytes.load(Ordering::Relaxed) <= self.inner.result_budget {
            return;
        }
        let mut store = self.lock();
        let mut order = self.finish_order();
        while self.inner.result_bytes.load(Ordering::Relaxed) > self.inner.result_budget
            && order.len() > 1
        {
            let Some(id) = order.pop_front() else { break };
            if has_output(&store, &id) {
                self.expire_entry(&mut store, &id, ExpiryReason::MemoryBudget);
            }
        }
    }

    fn expire_entry(&self, store: &mut HashMap<String, Entry>, id: &str, reason: ExpiryReason) {
        let tombstone = Entry::Expired(Instant::now(), reason);
        if let Some(Entry::Live(j)) = store.insert(id.to_string(), tombstone) {
            self.inner
                .result_bytes
                .fetch_sub(j.output_bytes, Ordering::Relaxed);
        }
    }

    /// Expires finished jobs past retention; forgets tombstones after a day.
    fn expire(&self) {
        let now = Instant::now();
        let retention = self.inner.retention;
        let mut store = self.lock();
        let due: Vec<String> = store
            .iter()
            .filter_map(|(id, e)| match e {
                Entry::Live(j) => j
                    .finished_instant
                    .filter(|t| now.duration_since(*t) >= retention)
                    .map(|_| id.clone()),
                Entry::Expired(..) => None,
            })
            .collect();
        for id in due {
            self.expire_entry(&mut store, &id, ExpiryReason::Retention);
        }
        // Retention expires the oldest first: forget their ids at the front of the finish order.
        let mut order = self.finish_order();
        while order.front().is_some_and(|id| !has_output(&store, id)) {
            order.pop_front();
        }
        drop(order);
        let forget = Duration::from_secs(86_400).max(retention);
        store.retain(|_, e| !matches!(e, Entry::Expired(t, _) if now.duration_since(*t) > forget));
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
                params: j.params.clone(),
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

    /// Cancels job `id`: a queued job is cancelled at once, a running one at its next check.
    pub fn cancel(&self, id: &str) -> Lookup<()> {
        let mut store = self.lock();
        match store.get_mut(id) {
            None => Lookup::NotFound,
            Some(Entry::Expired(_, reason)) => Lookup::Expired(*reason),
            Some(Entry::Live(j)) => {
                j.control.cancel.store(true, Ordering::Relaxed);
                if j.status == JobStatus::Queued {
                    j.status = JobStatus::Cancelled;
                    j.finished_at = Some(OffsetDateTime::now_utc());
                    j.finished_instant = Some(Instant::now());
                    count_finished(j.kind, j.status);
                    j.done.send_replace(true);
                }
                Lookup::Found(())
            }
        }
    }

    /// Stops taking jobs, cancels the queued ones, and waits up to `grace` for the running ones
    /// to finish; those still running then are cancelled (they stop at their next check).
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
    }

    /// Cancels every live job in `status`.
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
            self.cancel(&id);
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

/// The failure of a job stopped after computing for `limit` (`--max-job-seconds`): a 413-class
/// `job-timeout` with `limit_s`, like any other limit.
fn job_timeout(limit: Duration) -> crate::pipeline::Rejection {
    let limit_s = limit.as_secs();
    crate::pipeline::Rejection::new(
        crate::pipeline::RejectionKind::TooLarge,
        "job-timeout",
        "Job timeout",
        format!(
            "the job computed for longer than the limit of {limit_s} s (--max-job-seconds) and \
             was stopped; send a smaller mesh or fewer steps, or ask the operator to raise it"
        ),
    )
    .with("limit_s", limit_s)
}

/// Whether `id` is a live job holding an output (not expired, not forgotten).
fn has_output(store: &HashMap<String, Entry>, id: &str) -> bool {
    matches!(store.get(id), Some(Entry::Live(j)) if j.output.is_some())
}

/// Seconds a client is told to wait (`Retry-After`) while the server drains: on new jobs,
/// on results of jobs the shutdown cancelled, and on `/readyz`.
pub const SHUTDOWN_RETRY_AFTER_S: u64 = 5;

/// The 503 `shutting-down` answer to new work while draining.
pub fn shutting_down() -> Problem {
    Problem::new(
        StatusCode::SERVICE_UNAVAILABLE,
        "shutting-down",
        "Shutting down",
        "the server is shutting down and takes no new jobs",
    )
    .retry_after(SHUTDOWN_RETRY_AFTER_S)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The names jobs report are the values the OpenAPI schema lists (serde's).
    #[test]
    fn job_kinds_serialise_as_their_names() {
        for kind in [
            JobKind::Curvature,
            JobKind::Smooth,
            JobKind::FieldCurvature,
            JobKind::FieldSmooth,
        ] {
            assert_eq!(
                serde_json::to_value(kind).unwrap(),
                serde_json::json!(kind.name())
            );
        }
    }
}

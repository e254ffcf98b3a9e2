//! The worker tasks: each takes the next queued job ([`super::lanes`]), marks its attempt started (in the store
//! too when the job is recorded), runs it on the rayon pool under the time limit, and records
//! how it ended.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Instant;

use time::OffsetDateTime;
use tokio::sync::oneshot;

use super::crash::{CrashPoint, crash_point};
use super::model::{count_attempt, count_finished, job_timeout};
use super::{Entry, JobKind, JobManager, JobStatus, Queued};
use crate::pipeline::{Error, Output, Rejection, run};
use crate::service::problem::Problem;

impl JobManager {
    /// Runs queued jobs one after another; `small_only`: the worker reserved for the small
    /// lane.
    pub(super) async fn worker(self, small_only: bool) {
        if self.is_shared() {
            return self.shared_worker(small_only).await; // replicas share the queue
        }
        loop {
            let job = self.inner.lanes.next(small_only).await;
            self.run_queued(job).await;
        }
    }

    /// Runs `job`, just taken from the lanes.
    pub(super) async fn run_queued(&self, job: Queued) {
        self.inner.queued.fetch_sub(1, Ordering::Relaxed);
        metrics::gauge!("beltrami_queue_depth").set(self.queue_depth() as f64);
        let Some(recorded) = self.start_attempt(&job.id).await else {
            return; // cancelled while queued (or, shared, claimed by another replica)
        };
        self.run_started(job, recorded).await;
    }

    /// Runs `job`, whose attempt has started (`recorded`: in the store too).
    pub(super) async fn run_started(&self, job: Queued, recorded: bool) {
        self.inner.running.fetch_add(1, Ordering::SeqCst);
        self.count_running();
        let lease = self
            .is_shared()
            .then(|| self.keep_lease(&job.id, job.control.clone()));
        let started = Instant::now();
        let input = match job.input {
            Some(input) => Some(input),
            None => self.stored_input(&job.id).await,
        };
        let (tx, rx) = oneshot::channel();
        let limits = self.inner.limits;
        let delay = self.inner.debug_delay;
        let control = job.control.clone();
        let params = job.params;
        let kind = JobKind::of(&params).name();
        self.inner.pool.spawn(move || {
            let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                if recorded {
                    crash_point(CrashPoint::MidSolve);
                }
                match &input {
                    Some(input) => run(input, &params, &limits, &control, delay),
                    None => Err(Error::Rejected(Rejection::internal(
                        "the job's recorded input could not be read",
                    ))),
                }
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
            (Ok(Err(_)) | Err(_), _) => Err(Error::Rejected(Rejection::internal(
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
        if let Some(lease) = lease {
            lease.abort();
        }
        self.finish(&job.id, result).await;
        self.inner.running.fetch_sub(1, Ordering::SeqCst);
        self.count_running();
        self.inner.finished.notify_waiters();
    }

    /// Sets `beltrami_jobs_running{replica}`.
    fn count_running(&self) {
        metrics::gauge!("beltrami_jobs_running", "replica" => self.inner.replica.clone())
            .set(self.running() as f64);
    }

    /// Marks job `id` running in its next attempt; `None` if it is no longer queued, else
    /// whether it is recorded (its start then committed in the store first).
    async fn start_attempt(&self, id: &str) -> Option<bool> {
        let gate = match self.lock().get(id) {
            Some(Entry::Live(j)) if j.status == JobStatus::Queued => j.gate.clone(),
            _ => return None,
        };
        let _held = gate.lock.lock().await;
        let now = OffsetDateTime::now_utc();
        if gate.is_recorded() && self.is_shared() {
            // Replicas share the queue: the attempt is the store's claim (shared.rs).
            return self.start_claimed_attempt(id, now).await.then_some(true);
        }
        let (kind, attempt) = {
            let mut registry = self.lock();
            let Some(Entry::Live(j)) = registry.get_mut(id) else {
                return None;
            };
            if j.status != JobStatus::Queued {
                return None; // cancelled while queued
            }
            j.run_here(now, j.attempt + 1, &self.inner.replica);
            (j.kind, j.attempt)
        };
        count_attempt(kind, attempt);
        let recorded = gate.is_recorded();
        if recorded {
            let (job, replica) = (id.to_string(), self.inner.replica.clone());
            let started = self
                .on_store(move |s| s.start_attempt(&job, &replica, now))
                .await;
            if let Err(e) = started {
                tracing::error!(job = id, error = %e, "recording the attempt's start failed");
            }
        }
        Some(recorded)
    }

    /// Records how job `id` ended: in the store first when it is recorded (a succeeded job's
    /// result rendered as its `POST` asked), then in the registry, which wakes its waiters.
    async fn finish(&self, id: &str, result: Result<Output, Error>) {
        let (gate, by_client) = match self.lock().get(id) {
            Some(Entry::Live(j)) => (j.gate.clone(), j.cancelled_by_client),
            _ => return,
        };
        let _held = gate.lock.lock().await;
        let output = result.map(Arc::new);
        let mut stored = None;
        // One end time for the registry and the store (replicas answer from either).
        let finished_at = OffsetDateTime::now_utc();
        if gate.is_recorded() {
            let shutdown_stop = matches!(output, Err(Error::Cancelled)) && !by_client;
            stored = if shutdown_stop {
                self.record_requeued(id).await;
                None
            } else {
                self.record_finished(id, &output, finished_at).await
            };
            crash_point(CrashPoint::AfterResult);
        }
        let mut registry = self.lock();
        let Some(Entry::Live(j)) = registry.get_mut(id) else {
            return;
        };
        j.finished_at = Some(finished_at);
        j.finished_instant = Some(Instant::now());
        j.unrecorded = None;
        if let Some(stored) = stored {
            j.stored_result = Some(stored.description);
            j.stored_bytes = Some(stored.bytes);
        }
        self.release_reservation(j);
        match output {
            Ok(output) => {
                j.status = JobStatus::Succeeded;
                j.control.set_progress(1.0);
                self.hold_result(j, output);
            }
            Err(Error::Cancelled) => j.status = JobStatus::Cancelled,
            Err(Error::Rejected(r)) => {
                j.status = JobStatus::Failed;
                j.error = Some(Problem::from(r));
            }
        }
        count_finished(j.kind, j.status);
        j.done.send_replace(true);
        drop(registry);
        self.enforce_budget();
    }
}

//! What every handler shares: the configuration, the job manager and the metrics recorder.

use std::sync::{Arc, OnceLock};

use metrics_exporter_prometheus::{Matcher, PrometheusBuilder, PrometheusHandle};

use crate::service::admission::Admission;
use crate::service::config::ServiceConfig;
use crate::service::jobs::JobManager;

/// Shared by every handler.
#[derive(Clone)]
pub struct AppState {
    /// The memory budget and the per-client counts of job requests.
    pub admission: Admission,
    pub config: Arc<ServiceConfig>,
    pub jobs: JobManager,
    pub metrics: PrometheusHandle,
}

/// The process-wide Prometheus recorder (metrics' recorder is global; servers started in one
/// process, as in the tests, share it).
pub fn metrics_handle() -> PrometheusHandle {
    static HANDLE: OnceLock<PrometheusHandle> = OnceLock::new();
    HANDLE
        .get_or_init(|| {
            let builder = PrometheusBuilder::new()
                .set_buckets_for_metric(
                    Matcher::Suffix("seconds".into()),
                    &[
                        0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0,
                        300.0,
                    ],
                )
                .expect("static buckets are valid");
            let recorder = builder.build_recorder();
            let handle = recorder.handle();
            // Fails only if another recorder was installed first; the handle then stays empty.
            let _ = metrics::set_global_recorder(recorder);
            describe_metrics();
            handle
        })
        .clone()
}

/// The `# HELP` text of every metric the service records (the exporter writes `# TYPE` itself).
fn describe_metrics() {
    metrics::describe_counter!(
        "beltrami_http_requests_total",
        "HTTP requests answered, by method, route (the matched path pattern, or `unmatched`) and \
         status code"
    );
    metrics::describe_histogram!(
        "beltrami_http_request_duration_seconds",
        "Seconds from a request's arrival to its response head, by method and route"
    );
    metrics::describe_counter!(
        "beltrami_jobs_submitted_total",
        "Jobs accepted into the queue, by kind (curvature, smooth, field-curvature, field-smooth)"
    );
    metrics::describe_counter!(
        "beltrami_jobs_finished_total",
        "Jobs that reached a final status, by kind and status (succeeded, failed, cancelled)"
    );
    metrics::describe_histogram!(
        "beltrami_job_duration_seconds",
        "Seconds a job computed, from a worker taking it to its end, by kind and outcome \
         (succeeded, failed, cancelled)"
    );
    metrics::describe_gauge!("beltrami_queue_depth", "Jobs waiting for a worker");
    metrics::describe_gauge!(
        "beltrami_jobs_running",
        "Jobs computing now on this replica, labelled with its name (--replica-name)"
    );
    metrics::describe_gauge!(
        "beltrami_shared_queue_depth",
        "Jobs queued in the shared PostgreSQL queue, waiting for any replica (--database-url)"
    );
    metrics::describe_counter!(
        "beltrami_job_takeovers_total",
        "Jobs this replica took over from a replica whose lease expired (--database-url), by \
         kind"
    );
    metrics::describe_counter!(
        "beltrami_job_attempts_total",
        "Attempts started, by kind (a job's first run and every run after a crash)"
    );
    metrics::describe_counter!(
        "beltrami_job_retries_total",
        "Attempts after the first, by kind: runs again of jobs a crash interrupted"
    );
    metrics::describe_counter!(
        "beltrami_jobs_recovered_total",
        "Jobs read back from the durable store at start, by state (queued, interrupted, \
         succeeded, failed, cancelled, expired)"
    );
    metrics::describe_gauge!(
        "beltrami_memory_admitted_bytes",
        "Bytes reserved now by admitted job requests (bodies and estimated job peaks) against \
         --max-memory-bytes"
    );
    metrics::describe_gauge!(
        "beltrami_memory_limit_bytes",
        "The memory admission limit (--max-memory-bytes, or its default)"
    );
    metrics::describe_gauge!(
        "beltrami_result_bytes",
        "Estimated bytes of the finished results held by the job store (against \
         --result-memory-bytes)"
    );
    metrics::describe_gauge!(
        "beltrami_lane_queue_depth",
        "Jobs waiting in each lane of the queue (small: estimated peak bytes x steps at most \
         64 MiB, served first, with a reserved worker; large: the others)"
    );
    metrics::describe_gauge!(
        "beltrami_promised_result_bytes",
        "Of beltrami_result_bytes, the results promised by a 202 that only memory holds (never \
         evicted early; at --result-memory-bytes new respond-async work is refused)"
    );
    metrics::describe_gauge!(
        "beltrami_reserved_result_bytes",
        "Result budget reserved by promised jobs not yet finished (each its estimated peak \
         bytes), counted with beltrami_promised_result_bytes before new respond-async work"
    );
    metrics::describe_counter!(
        "beltrami_refusals_total",
        "Job requests refused before queueing, by reason: client-queue-full (429), memory-busy \
         (503), memory-limit (413), queue-full (503), result-budget-full (503), shutting-down \
         (503)"
    );
    metrics::describe_counter!(
        "beltrami_vertices_processed_total",
        "Vertices (or field samples) of the inputs of succeeded jobs"
    );
}

//! The service's configuration: command-line flags of `beltrami serve`, each also settable by a
//! `BELTRAMI_*` environment variable (flags win). Units are in the names: `_s` seconds,
//! `_bytes` bytes, `_ms` milliseconds.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

/// Everything `service::run` needs to know. `Default` gives the documented defaults (the same as
/// `beltrami serve` with no flags).
#[derive(clap::Args, Debug, Clone)]
pub struct ServiceConfig {
    /// Address to listen on.
    #[arg(long, env = "BELTRAMI_BIND", default_value = "127.0.0.1:8080")]
    pub bind: SocketAddr,
    /// Jobs computed at the same time (each uses the whole compute pool in parallel).
    #[arg(long, env = "BELTRAMI_WORKERS", default_value_t = 2)]
    pub workers: usize,
    /// Threads of the rayon pool that runs all geometry; 0 = one per core.
    #[arg(long, env = "BELTRAMI_COMPUTE_THREADS", default_value_t = 0)]
    pub compute_threads: usize,
    /// Jobs that may wait for a worker; a request beyond that is answered 503 with Retry-After.
    #[arg(long, env = "BELTRAMI_QUEUE_CAPACITY", default_value_t = 64)]
    pub queue_capacity: usize,
    /// How long a job route (`POST /v1/curvature`, ...) waits for its result before answering
    /// 202 (seconds), when the client sends no `Prefer: wait=N`. As long as `max_wait_s` by
    /// default: a client that did not ask for a job (`curl ... -o out.glb`) should get its
    /// result, not a job document written where it expects the result. Behind a proxy, keep
    /// the proxy's read timeout above it.
    #[arg(long, env = "BELTRAMI_DEFAULT_WAIT_S", default_value_t = 300)]
    pub default_wait_s: u64,
    /// Upper bound of `Prefer: wait=N` (seconds).
    #[arg(long, env = "BELTRAMI_MAX_WAIT_S", default_value_t = 300)]
    pub max_wait_s: u64,
    /// Largest request body accepted (bytes); larger bodies get 413.
    #[arg(long, env = "BELTRAMI_BODY_LIMIT_BYTES", default_value_t = 256 * 1024 * 1024)]
    pub body_limit_bytes: usize,
    /// Most vertices one upload may declare or contain (summed over a glTF's meshes).
    #[arg(long, env = "BELTRAMI_MAX_VERTICES", default_value_t = 20_000_000)]
    pub max_vertices: usize,
    /// Most triangles one upload may declare or contain (polygons count once per triangle).
    #[arg(long, env = "BELTRAMI_MAX_FACES", default_value_t = 40_000_000)]
    pub max_faces: usize,
    /// Most samples (pixels or voxels) of one PNG or `.npy` field, read from its header.
    #[arg(long, env = "BELTRAMI_MAX_FIELD_SAMPLES")]
    #[arg(default_value_t = crate::formats::DEFAULT_MAX_FIELD_SAMPLES)]
    pub max_field_samples: usize,
    /// Most values (samples times channels) of one PNG or `.npy` field, read from its header.
    #[arg(long, env = "BELTRAMI_MAX_FIELD_VALUES")]
    #[arg(default_value_t = crate::formats::DEFAULT_MAX_FIELD_VALUES)]
    pub max_field_values: usize,
    /// How long a finished job and its result are kept (seconds); then its id answers 410.
    #[arg(long, env = "BELTRAMI_JOB_RETENTION_S", default_value_t = 3600)]
    pub job_retention_s: u64,
    /// Memory for finished results (bytes, estimated). Beyond it the oldest results of
    /// requests answered 200 expire early (410 `memory-budget`); a result promised by a 202 is
    /// never evicted: while those fill it, new `respond-async` work is refused (503
    /// `result-budget-full`), unless `--data-dir` keeps them on disk.
    #[arg(long, env = "BELTRAMI_RESULT_MEMORY_BYTES", default_value_t = 4 * 1024 * 1024 * 1024)]
    pub result_memory_bytes: usize,
    /// How long the result of a request answered 200 is kept for its `Content-Location`
    /// (seconds, at most `--job-retention-s`); then its id answers 410 (`sync-retention`).
    #[arg(long, env = "BELTRAMI_SYNC_RESULT_RETENTION_S", default_value_t = 60)]
    pub sync_result_retention_s: u64,
    /// The longest a job may compute (seconds); a longer one is stopped and fails with
    /// `job-timeout` (`limit_s`). 0: no limit.
    #[arg(long, env = "BELTRAMI_MAX_JOB_SECONDS", default_value_t = 900)]
    pub max_job_seconds: u64,
    /// Memory admitted to jobs at once (bytes): a job request is admitted only when its body
    /// and its job's estimated peak fit in what is left, else 503 `memory-busy` with
    /// Retry-After (413 when larger than the whole limit). Default: half the memory the process
    /// may use (its cgroup's limit, else the physical memory), logged at startup.
    #[arg(long, env = "BELTRAMI_MAX_MEMORY_BYTES")]
    pub max_memory_bytes: Option<u64>,
    /// Most jobs one client may have queued or running (their uploads included); the next is
    /// answered 429 `client-queue-full`. 0: no bound.
    #[arg(long, env = "BELTRAMI_MAX_QUEUED_PER_CLIENT")]
    #[arg(default_value_t = crate::service::admission::DEFAULT_MAX_QUEUED_PER_CLIENT)]
    pub max_queued_per_client: usize,
    /// A request header that names the client for `--max-queued-per-client` (set it only
    /// behind a proxy that writes it); by default a client is its source IP address.
    #[arg(long, env = "BELTRAMI_CLIENT_HEADER")]
    pub client_header: Option<String>,
    /// On SIGTERM or Ctrl-C, how long running jobs may take to finish before they are cancelled
    /// (seconds).
    #[arg(long, env = "BELTRAMI_SHUTDOWN_GRACE_S", default_value_t = 30)]
    pub shutdown_grace_s: u64,
    /// How long a client may take to send a request's head (seconds), and how long a kept-alive
    /// connection may sit idle before its next request; then the connection is closed.
    #[arg(long, env = "BELTRAMI_HEADER_READ_TIMEOUT_S", default_value_t = 30)]
    #[arg(value_parser = clap::value_parser!(u64).range(1..))]
    pub header_read_timeout_s: u64,
    /// How long a client may take to send a request's body (seconds), from the end of its
    /// head; a slower upload is answered 408 (`request-timeout`).
    #[arg(long, env = "BELTRAMI_BODY_READ_TIMEOUT_S", default_value_t = 300)]
    #[arg(value_parser = clap::value_parser!(u64).range(1..))]
    pub body_read_timeout_s: u64,
    /// Keep jobs in a durable store in this directory (SQLite plus result files): a job
    /// answered 202 survives a crash or a restart on the same directory. Without it, jobs live
    /// in memory and end with the process.
    #[arg(long, env = "BELTRAMI_DATA_DIR")]
    pub data_dir: Option<PathBuf>,
    /// Keep jobs in this PostgreSQL database instead (`postgres://user:password@host:port/db`,
    /// no TLS): a job answered 202 survives a crash or a restart, its schema is migrated at
    /// start. Any number of replicas may share one database: they share its queue, and any
    /// of them answers for any job. Not with `--data-dir`.
    #[arg(long, env = "BELTRAMI_DATABASE_URL", hide_env_values = true)]
    pub database_url: Option<String>,
    /// With a durable store (`--data-dir`, `--database-url`): attempts of a job that each
    /// ended with the process dying, after which the job fails (`crashed-repeatedly`) instead
    /// of running again.
    #[arg(long, env = "BELTRAMI_MAX_ATTEMPTS", default_value_t = 3)]
    #[arg(value_parser = clap::value_parser!(u32).range(1..))]
    pub max_attempts: u32,
    /// This process's name in job documents (`replica`) and in the shared queue's leases
    /// (`--database-url`); default: the host name and the process id (`host-1234`). Give each
    /// replica a name of its own: a replica restarted under the same name takes back at once
    /// the jobs it was running.
    #[arg(long, env = "BELTRAMI_REPLICA_NAME")]
    pub replica_name: Option<String>,
    /// With `--database-url`: seconds a replica's claim on a running job lasts without a
    /// renewal (renewed every third of it); a job whose replica died is taken over by another
    /// once its lease has expired.
    #[arg(long, env = "BELTRAMI_LEASE_S", default_value_t = 30)]
    #[arg(value_parser = clap::value_parser!(u64).range(1..=86_400))]
    pub lease_s: u64,
    /// Write logs as JSON lines instead of text (filter with `RUST_LOG`).
    #[arg(long, env = "BELTRAMI_LOG_JSON", default_value_t = false)]
    pub log_json: bool,
    /// Testing aid: every job sleeps this long (milliseconds, cancellable) before computing.
    #[arg(
        long,
        env = "BELTRAMI_DEBUG_JOB_DELAY_MS",
        default_value_t = 0,
        hide = true
    )]
    pub debug_job_delay_ms: u64,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        Self {
            bind: SocketAddr::from(([127, 0, 0, 1], 8080)),
            workers: 2,
            compute_threads: 0,
            queue_capacity: 64,
            default_wait_s: 300,
            max_wait_s: 300,
            body_limit_bytes: 256 * 1024 * 1024,
            max_vertices: 20_000_000,
            max_faces: 40_000_000,
            max_field_samples: crate::formats::DEFAULT_MAX_FIELD_SAMPLES,
            max_field_values: crate::formats::DEFAULT_MAX_FIELD_VALUES,
            job_retention_s: 3600,
            result_memory_bytes: 4 * 1024 * 1024 * 1024,
            sync_result_retention_s: 60,
            max_job_seconds: 900,
            max_memory_bytes: None,
            max_queued_per_client: crate::service::admission::DEFAULT_MAX_QUEUED_PER_CLIENT,
            client_header: None,
            shutdown_grace_s: 30,
            header_read_timeout_s: 30,
            body_read_timeout_s: 300,
            data_dir: None,
            database_url: None,
            max_attempts: 3,
            replica_name: None,
            lease_s: 30,
            log_json: false,
            debug_job_delay_ms: 0,
        }
    }
}

impl ServiceConfig {
    pub fn default_wait(&self) -> Duration {
        Duration::from_secs(self.default_wait_s.min(self.max_wait_s))
    }
    pub fn max_wait(&self) -> Duration {
        Duration::from_secs(self.max_wait_s)
    }
    pub fn retention(&self) -> Duration {
        Duration::from_secs(self.job_retention_s)
    }
    /// How long a result answered 200 is kept: `--sync-result-retention-s`, at most the
    /// retention.
    pub fn sync_retention(&self) -> Duration {
        Duration::from_secs(self.sync_result_retention_s.min(self.job_retention_s))
    }
    pub fn shutdown_grace(&self) -> Duration {
        Duration::from_secs(self.shutdown_grace_s)
    }
    pub fn header_read_timeout(&self) -> Duration {
        Duration::from_secs(self.header_read_timeout_s.max(1))
    }
    pub fn body_read_timeout(&self) -> Duration {
        Duration::from_secs(self.body_read_timeout_s.max(1))
    }
    /// The memory admission limit in bytes and where it came from: the flag, else the
    /// default share of the process's memory bound (`u64::MAX` where none can be read).
    pub fn memory_limit(&self) -> (u64, &'static str) {
        match self.max_memory_bytes {
            Some(bytes) => (bytes, "--max-memory-bytes"),
            None => crate::service::admission::limit::default_max_memory_bytes()
                .unwrap_or((u64::MAX, "no memory bound found")),
        }
    }
    pub fn read_limits(&self) -> crate::formats::ReadLimits {
        crate::formats::ReadLimits {
            max_vertices: self.max_vertices,
            max_triangles: self.max_faces,
        }
    }
    /// This process's name in job documents: `--replica-name`, else the host name and the
    /// process id (`host-1234`: two processes on one host are two replicas).
    pub fn replica(&self) -> String {
        self.replica_name.clone().unwrap_or_else(|| {
            let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
                .ok()
                .or_else(|| std::env::var("HOSTNAME").ok())
                .map(|name| name.trim().to_string())
                .filter(|name| !name.is_empty())
                .unwrap_or_else(|| "beltrami".to_string());
            format!("{host}-{}", std::process::id())
        })
    }
    /// The shared queue's lease (`--lease-s`).
    pub fn lease(&self) -> Duration {
        Duration::from_secs(self.lease_s.max(1))
    }
    /// The mesh and field limits of a job.
    pub fn job_limits(&self) -> crate::pipeline::Limits {
        crate::pipeline::Limits {
            read: self.read_limits(),
            field: crate::formats::FieldLimits {
                max_samples: self.max_field_samples,
                max_values: self.max_field_values,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    #[derive(Parser)]
    struct Wrapper {
        #[command(flatten)]
        config: ServiceConfig,
    }

    #[test]
    fn clap_defaults_match_default() {
        let parsed = Wrapper::try_parse_from(["x"]).unwrap().config;
        let default = ServiceConfig::default();
        assert_eq!(format!("{parsed:?}"), format!("{default:?}"));
    }
}

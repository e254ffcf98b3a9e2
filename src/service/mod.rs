//! The HTTP service: the async edge over the engine and formats (they never import it).
//!
//! - [`config`]: `ServiceConfig`, flags and `BELTRAMI_*` variables of `beltrami serve`;
//! - [`problem`]: RFC 9457 problem details and the mapping from engine errors;
//! - [`jobs`]: bounded queue, worker tasks, the rayon compute pool, job registry and store
//!   (in memory, or durable with `--data-dir` or `--database-url`), expiry;
//! - [`http`]: the axum router, middleware, handlers, DTOs, OpenAPI document;
//! - [`accept`]: the HTTP/1.1 accept loop (hyper connections with a header-read timeout).
//!
//! [`run`] is a library function (mini-redis style): `beltrami serve` and the integration tests
//! call it with their own listener and shutdown signal.

mod accept;
pub mod admission;
pub mod config;
pub mod health;
pub mod http;
pub mod jobs;
pub mod problem;

use std::future::Future;
use std::io;
use std::sync::Arc;
use std::time::Duration;

use tokio::net::TcpListener;

use self::admission::Admission;
pub use self::config::ServiceConfig;
use self::http::{AppState, job_codec, metrics_handle, router};
use self::jobs::JobManager;
use self::jobs::store::{JobStore, MemoryStore, PgStore, SqliteStore};

/// Serves on `listener` until `shutdown` completes, then shuts down gracefully in two steps:
///
/// 1. Draining: the listener stays open so that load balancers and probes can see the state:
///    `/readyz` and new jobs answer 503 (`shutting-down`, with `Retry-After`), queued jobs are
///    cancelled, and running jobs may finish for up to `config.shutdown_grace_s` (then they are
///    cancelled and stop at their next check).
/// 2. Closing: the listener stops accepting, idle connections are closed, and `run` returns
///    once the open requests are answered (at most a second or two after the grace period).
pub async fn run(
    listener: TcpListener,
    config: ServiceConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> io::Result<()> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(config.compute_threads)
        .thread_name(|i| format!("beltrami-compute-{i}"))
        .build()
        .map_err(io::Error::other)?;
    // The recorder first: recovering a durable store counts its jobs.
    let metrics = metrics_handle();
    let store_kind = match (&config.data_dir, &config.database_url) {
        (Some(_), _) => "sqlite",
        (None, Some(_)) => "postgres",
        (None, None) => "memory",
    };
    let store: Arc<dyn JobStore> = match (&config.data_dir, &config.database_url) {
        (Some(_), Some(_)) => {
            return Err(io::Error::other(
                "--data-dir and --database-url both name a job store: use one",
            ));
        }
        (Some(dir), None) => Arc::new(SqliteStore::open(dir).map_err(io::Error::other)?),
        (None, Some(url)) => {
            // Connecting blocks (and the client must not block a runtime thread).
            let (url, lease) = (url.clone(), config.lease());
            let store = tokio::task::spawn_blocking(move || {
                PgStore::connect(&url).map(|store| store.with_lease(lease))
            })
            .await
            .map_err(io::Error::other)?;
            Arc::new(store.map_err(io::Error::other)?)
        }
        (None, None) => Arc::new(MemoryStore::new()),
    };
    let jobs = JobManager::start(&config, Arc::new(pool), store, job_codec())
        .await
        .map_err(io::Error::other)?;
    let grace = config.shutdown_grace();
    let header_read_timeout = config.header_read_timeout();
    let (memory_limit, from) = config.memory_limit();
    tracing::info!(
        max_memory_bytes = memory_limit,
        from,
        max_queued_per_client = config.max_queued_per_client,
        "admission"
    );
    let admission = Admission::new(memory_limit, config.max_queued_per_client);
    let state = AppState {
        admission,
        config: Arc::new(config),
        jobs: jobs.clone(),
        metrics,
    };
    let app = router(state);
    tracing::info!(address = %listener.local_addr()?, store = store_kind, "listening");
    let (stop_tx, mut stop_rx) = tokio::sync::watch::channel(false);
    let serve = accept::serve(listener, app, header_read_timeout, async move {
        let _ = stop_rx.wait_for(|s| *s).await;
    });
    let mut serve = std::pin::pin!(serve);
    tokio::select! {
        result = &mut serve => return result,
        () = shutdown => {}
    }
    tracing::info!("shutting down: draining jobs");
    let bounded = async {
        // Still serving while the jobs drain (drain marks the server draining on its first poll).
        tokio::select! {
            result = &mut serve => return result,
            () = jobs.drain(grace) => {}
        }
        tracing::info!("shutting down: jobs drained; closing connections");
        let _ = stop_tx.send(true);
        (&mut serve).await
    };
    match tokio::time::timeout(grace + Duration::from_secs(2), bounded).await {
        Ok(result) => result,
        Err(_) => {
            tracing::warn!("shutdown: open requests did not finish in time; closing them");
            Ok(())
        }
    }
}

/// Logging to stderr: text or JSON lines, filtered by `RUST_LOG` (default `info`, which
/// includes the access log, target `beltrami::access`); text has ANSI colours only when stderr
/// is a terminal.
pub fn init_tracing(json: bool) {
    use std::io::IsTerminal as _;
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr);
    let _ = if json {
        builder.json().try_init()
    } else {
        builder.try_init()
    };
}

/// Resolves on Ctrl-C or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {},
        () = terminate => {},
    }
}

/// `beltrami serve`: binds `config.bind` and runs until Ctrl-C or SIGTERM.
pub fn serve_main(config: ServiceConfig) -> io::Result<()> {
    init_tracing(config.log_json);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("beltrami-io")
        .build()?;
    runtime.block_on(async move {
        // Bound first (connections wait in the backlog while a durable store is read back);
        // `run` says "listening" once it serves.
        let listener = TcpListener::bind(config.bind).await?;
        run(listener, config, shutdown_signal()).await
    })
}

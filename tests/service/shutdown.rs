//! Readiness and graceful shutdown through the real server: running jobs finish before the
//! listener closes, and `/readyz` (like new work) is a 503 while they drain.

use std::time::{Duration, Instant};

use beltrami::service::ServiceConfig;
use reqwest::StatusCode;

use super::support::*;

/// A server whose jobs sleep `debug_job_delay_ms` (cancellable) before computing and whose
/// shutdown waits up to `shutdown_grace_s` for them.
async fn draining_server(debug_job_delay_ms: u64, shutdown_grace_s: u64) -> Server {
    Server::start(ServiceConfig {
        debug_job_delay_ms,
        shutdown_grace_s,
        ..config()
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_lets_running_jobs_finish() {
    let s = draining_server(700, 10).await;
    assert_eq!(s.get("/readyz").await.status(), StatusCode::OK);
    let api = s.api();
    let waiting = tokio::spawn(async move { api.post("/v1/curvature", None, obj()).await });
    tokio::time::sleep(Duration::from_millis(250)).await;
    let started = Instant::now();
    let base = s.base.clone();
    let stopped = tokio::spawn(s.shutdown());
    let r = waiting.await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert_octahedron(&r.json().await.unwrap(), 6);
    stopped.await.unwrap().unwrap();
    assert!(started.elapsed() < Duration::from_secs(8));
    // The listener is closed.
    assert!(reqwest::get(format!("{base}/healthz")).await.is_err());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn readyz_is_503_while_draining() {
    let s = draining_server(3000, 30).await;
    let ready = s.get("/readyz").await;
    assert_eq!(ready.status(), StatusCode::OK);
    assert_eq!(json_of(ready).await["status"], "ok");
    // A job that is running (it sleeps in the debug delay) when shutdown starts.
    let location = s.submit_async("/v1/curvature", None, obj()).await;
    s.wait_running(&location, 500).await;
    let api = s.api();
    let stopped = tokio::spawn(s.shutdown());
    // While the job drains the server still accepts connections, but is not ready.
    let mut draining = None;
    for _ in 0..500 {
        let r = api.get("/readyz").await;
        if r.status() == StatusCode::SERVICE_UNAVAILABLE {
            let retry_after = r.headers().get("retry-after").cloned();
            draining = Some((json_of(r).await, retry_after));
            break;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let (body, ready_retry) = draining.expect("/readyz never answered 503 while the job ran");
    assert_eq!(body["status"], "draining");
    // New work is refused; the running job is still there to poll. Both 503s say when to
    // come back, with the same value.
    let r = api.post("/v1/curvature", None, obj()).await;
    let post_retry = r.headers().get("retry-after").cloned();
    assert!(post_retry.is_some());
    assert_eq!(ready_retry, post_retry, "/readyz's Retry-After");
    expect_problem(r, 503, "shutting-down").await;
    let job = api.job(&location).await;
    assert!(
        job["status"] == "running" || job["status"] == "succeeded",
        "{job}"
    );
    // Once the job is done the server stops and the listener is closed.
    stopped.await.unwrap().unwrap();
    assert!(reqwest::get(format!("{}/readyz", api.base)).await.is_err());
}

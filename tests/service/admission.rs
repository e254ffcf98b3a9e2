//! Admission: concurrent uploads over `--max-memory-bytes` are refused with 503 `memory-busy`
//! and `Retry-After` while the release server's peak RSS stays under its baseline plus the
//! limit and a stated margin; an upload that could never fit is a 413; a client over
//! `--max-queued-per-client` gets 429 `client-queue-full`, counted by source address or by
//! the `--client-header`. Every server here has tight limits (megabytes), so no test risks the
//! machine.

use std::time::Duration;

use beltrami::service::ServiceConfig;
use reqwest::StatusCode;

use super::operating::ServeProcess;
use super::support::*;

/// The peak resident set of process `pid` (`VmHWM` of `/proc/PID/status`), in bytes.
fn peak_rss(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .expect("VmHWM in /proc/PID/status (Linux)");
    let kib: u64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
    kib * 1024
}

/// The memory limit of the RSS test: two jobs on the level-5 sphere fit (its OBJ is 377 kB, a
/// curvature job on it is estimated at 11.25 bytes per body byte, 4.2 MB), a third does not.
const LIMIT_BYTES: u64 = 10_000_000;
/// What the process may hold beyond its baseline and the admitted memory: the rendered JSON
/// results of the admitted jobs (about 4 MB each), allocator slack and the result store.
const MARGIN_BYTES: u64 = 48 << 20;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_uploads_over_the_memory_limit_are_refused_and_rss_stays_under_it() {
    let mut serve = ServeProcess::start_with(&[
        "--max-memory-bytes",
        &LIMIT_BYTES.to_string(),
        "--workers",
        "2",
        // Each job holds its reservation for a while, so that the uploads overlap.
        "--debug-job-delay-ms",
        "400",
    ]);
    let api = serve.api();
    let mesh = sphere_obj(5);
    // The baseline: a warm server that has answered one job.
    let warm = api
        .post("/v1/curvature", Some("model/obj"), mesh.clone())
        .await;
    assert_eq!(warm.status(), StatusCode::OK);
    let baseline = peak_rss(serve.pid());
    let uploads: Vec<_> = (0..24)
        .map(|_| {
            let api = api.clone();
            let mesh = mesh.clone();
            tokio::spawn(async move {
                let r = api.post("/v1/curvature", Some("model/obj"), mesh).await;
                let status = r.status();
                let retry_after = r.headers().get("retry-after").cloned();
                let body: serde_json::Value = r.json().await.unwrap();
                (status, retry_after, body)
            })
        })
        .collect();
    let (mut succeeded, mut refused) = (0, 0);
    for upload in uploads {
        let (status, retry_after, body) = upload.await.unwrap();
        match status {
            StatusCode::OK => succeeded += 1,
            StatusCode::SERVICE_UNAVAILABLE => {
                assert_eq!(body["type"], "/problems/memory-busy", "{body}");
                assert_eq!(body["limit"], LIMIT_BYTES, "{body}");
                assert!(retry_after.is_some(), "{body}");
                refused += 1;
            }
            other => panic!("unexpected {other}: {body}"),
        }
    }
    let peak = peak_rss(serve.pid());
    eprintln!(
        "{succeeded} answered, {refused} refused; VmHWM {peak} bytes, baseline {baseline}, \
         limit {LIMIT_BYTES}"
    );
    assert!(succeeded >= 2, "two fit at once: {succeeded}");
    assert!(refused >= 1, "24 uploads at once cannot all fit: {refused}");
    assert!(
        peak <= baseline + LIMIT_BYTES + MARGIN_BYTES,
        "VmHWM {peak} above baseline {baseline} + limit {LIMIT_BYTES} + margin {MARGIN_BYTES}"
    );
    // Once the jobs are done their memory is given back: the next upload is admitted.
    let again = api.post("/v1/curvature", Some("model/obj"), mesh).await;
    assert_eq!(again.status(), StatusCode::OK);
    serve.logged(|l| l.contains("max_memory_bytes"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_upload_that_could_never_fit_is_a_413_and_an_async_job_holds_its_memory() {
    let s = Server::start(ServiceConfig {
        max_memory_bytes: Some(LIMIT_BYTES),
        debug_job_delay_ms: 1000,
        ..config()
    })
    .await;
    // Anisotropic smoothing is estimated at 78 bytes per OBJ byte: 29 MB for the level-5 sphere.
    let r = s
        .post(
            "/v1/smooth?method=anisotropic",
            Some("model/obj"),
            sphere_obj(5),
        )
        .await;
    let p = expect_problem(r, 413, "limit-exceeded").await;
    assert_eq!(p["limit_name"], "max_memory_bytes", "{p}");
    assert_eq!(p["limit"], LIMIT_BYTES, "{p}");
    assert!(p["needed_bytes"].as_u64().unwrap() > LIMIT_BYTES, "{p}");
    // Two async jobs (answered 202 at once) keep their reservations until they have computed:
    // a third upload is refused meanwhile, and admitted after.
    let first = s.submit_obj(sphere_obj(5)).await;
    let _second = s.submit_obj(sphere_obj(5)).await;
    let r = s.post_obj_preferring("respond-async", sphere_obj(5)).await;
    assert!(r.headers().contains_key("retry-after"));
    expect_problem(r, 503, "memory-busy").await;
    s.poll_until_finished(&first).await;
    tokio::time::sleep(Duration::from_millis(1200)).await;
    let r = s
        .post("/v1/curvature", Some("model/obj"), sphere_obj(5))
        .await;
    assert_eq!(r.status(), StatusCode::OK);
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_over_its_bound_of_queued_jobs_gets_429() {
    let s = Server::start(ServiceConfig {
        max_queued_per_client: 2,
        client_header: Some("x-client".into()),
        debug_job_delay_ms: 2000,
        ..config()
    })
    .await;
    // By source address: two jobs, then 429.
    for _ in 0..2 {
        s.submit_obj(obj()).await;
    }
    let r = s.post_obj_preferring("respond-async", obj()).await;
    assert_eq!(r.headers()["retry-after"], "2");
    let p = expect_problem(r, 429, "client-queue-full").await;
    assert_eq!(p["limit"], 2, "{p}");
    assert_eq!(p["limit_name"], "max_queued_per_client", "{p}");
    // By the client header: each value has its own bound.
    for client in ["alice", "bob"] {
        let headers = [
            ("content-type", "model/obj"),
            ("prefer", "respond-async"),
            ("x-client", client),
        ];
        for _ in 0..2 {
            let r = s.post_with("/v1/curvature", &headers, obj()).await;
            assert_eq!(r.status(), StatusCode::ACCEPTED, "{client}");
        }
        let r = s.post_with("/v1/curvature", &headers, obj()).await;
        expect_problem(r, 429, "client-queue-full").await;
    }
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_show_admitted_memory_refusals_result_bytes_and_job_time_by_kind() {
    let s = Server::start(ServiceConfig {
        max_queued_per_client: 1,
        debug_job_delay_ms: 1000,
        ..config()
    })
    .await;
    let first = s.submit_obj(obj()).await;
    let r = s.post_obj_preferring("respond-async", obj()).await;
    expect_problem(r, 429, "client-queue-full").await;
    s.poll_until_finished(&first).await;
    let text = s.get("/metrics").await.text().await.unwrap();
    let has = |prefix: &str| text.lines().any(|l| l.starts_with(prefix));
    for prefix in [
        "beltrami_memory_admitted_bytes ",
        "beltrami_memory_limit_bytes ",
        "beltrami_result_bytes ",
        "beltrami_refusals_total{reason=\"client-queue-full\"} ",
        "beltrami_job_duration_seconds_count{kind=\"curvature\",outcome=\"succeeded\"} ",
    ] {
        assert!(has(prefix), "{prefix} in {text}");
    }
    s.shutdown().await.unwrap();
}

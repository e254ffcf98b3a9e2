//! The job routes through the real server: `Prefer: respond-async`, polling, results in any
//! representation, cancellation, expiry, the queue bound and the result memory budget.

use std::time::Duration;

use beltrami::formats::MeshFormat;
use beltrami::pipeline::Task;
use beltrami::pipeline::params::CurvatureJobParams;
use beltrami::service::ServiceConfig;
use beltrami::service::admission::estimate::peak_bytes;
use reqwest::header::CONTENT_TYPE;
use reqwest::{Response, StatusCode};

use super::support::*;

/// A server with one worker, `queue_capacity` queued jobs at most, and jobs that sleep
/// `debug_job_delay_ms` (cancellable) before computing.
async fn one_worker_server(queue_capacity: usize, debug_job_delay_ms: u64) -> Server {
    Server::start(ServiceConfig {
        workers: 1,
        queue_capacity,
        debug_job_delay_ms,
        ..config()
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn job_lifecycle() {
    let s = Server::start(ServiceConfig {
        debug_job_delay_ms: 300,
        job_retention_s: 1,
        ..config()
    })
    .await;
    // Prefer: respond-async -> 202 with Location; 409 until done; then the result.
    let r = s
        .post_with("/v1/curvature", &[("prefer", "respond-async")], obj())
        .await;
    assert_eq!(r.status(), StatusCode::ACCEPTED);
    assert_eq!(r.headers()["preference-applied"], "respond-async");
    let location = location_of(&r);
    let job = json_of(r).await;
    assert_eq!(
        location,
        format!("/v1/jobs/{}", job["id"].as_str().unwrap())
    );
    assert_eq!(job["kind"], "curvature");
    assert!(job["created_at"].as_str().unwrap().ends_with('Z'));
    let r = s.result(&location, None).await;
    expect_problem(r, 409, "result-not-ready").await;
    let job = s.poll_until_finished(&location).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["progress"], 1.0);
    assert!(job["started_at"].is_string() && job["finished_at"].is_string());
    assert_eq!(job["result"], format!("{location}/result"));
    let r = s.result(&location, None).await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_octahedron(&json_of(r).await, 6);
    let r = s.result(&location, Some("application/x-npz")).await;
    assert_eq!(r.headers()[CONTENT_TYPE], "application/x-npz");
    // Retention of 1 s: then 410.
    tokio::time::sleep(Duration::from_millis(1600)).await;
    let p = expect_problem(s.get(&location).await, 410, "job-expired").await;
    assert_eq!(p["reason"], "retention", "{p}");
    let r = s.result(&location, None).await;
    expect_problem(r, 410, "job-expired").await;

    // Prefer: wait=0 -> 202 as well; then cancel.
    let r = s
        .post_with("/v1/curvature", &[("prefer", "wait=0")], obj())
        .await;
    assert_eq!(r.status(), StatusCode::ACCEPTED);
    let location = location_of(&r);
    assert_eq!(s.delete(&location).await.status(), StatusCode::OK);
    let job = s.poll_until_finished(&location).await;
    assert_eq!(job["status"], "cancelled");
    let r = s.result(&location, None).await;
    expect_problem(r, 409, "job-cancelled").await;

    // A failing job reads failed with its problem; its result is that problem.
    let failing = b"v 0 0 0\nf 1 2 3\n".to_vec();
    let location = s.submit_obj(failing).await;
    let job = s.poll_until_finished(&location).await;
    assert_eq!(job["status"], "failed");
    assert_eq!(job["error"]["type"], "/problems/index-out-of-range");
    let r = s.result(&location, None).await;
    expect_problem(r, 422, "index-out-of-range").await;

    // Unknown ids.
    for path in ["/v1/jobs/nope", "/v1/jobs/nope/result"] {
        expect_problem(s.get(path).await, 404, "not-found").await;
    }
    expect_problem(s.delete("/v1/jobs/nope").await, 404, "not-found").await;
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn full_queue_is_503_with_retry_after() {
    let s = one_worker_server(1, 1500).await;
    let submit = || s.post_with("/v1/curvature", &[("prefer", "respond-async")], obj());
    assert_eq!(submit().await.status(), StatusCode::ACCEPTED);
    tokio::time::sleep(Duration::from_millis(200)).await; // the worker takes the first
    assert_eq!(submit().await.status(), StatusCode::ACCEPTED);
    let r = submit().await;
    assert!(r.headers().contains_key("retry-after"));
    expect_problem(r, 503, "queue-full").await;
    let metrics = s.get("/metrics").await.text().await.unwrap();
    assert!(
        metrics.contains("beltrami_http_requests_total"),
        "{metrics}"
    );
    assert!(metrics.contains("beltrami_queue_depth"), "{metrics}");
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_goes_away_cancels_its_waiting_job() {
    // One worker; every job would sleep 30 s (cancellable) before computing.
    let s = one_worker_server(4, 30_000).await;
    // A occupies the worker.
    let a = s.submit_async("/v1/curvature", None, obj()).await;
    s.wait_running(&a, 2000).await;
    // B waits for its result behind A; its client gives up and disconnects.
    let impatient = reqwest::Client::builder()
        .timeout(Duration::from_millis(300))
        .build()
        .unwrap();
    let gave_up = impatient
        .post(s.url("/v1/curvature"))
        .body(obj())
        .send()
        .await;
    assert!(gave_up.unwrap_err().is_timeout());
    // Once A is cancelled, the worker skips B (cancelled when its client left) and takes C at
    // once; had B not been cancelled, C would wait behind B's 30 s.
    s.delete(&a).await;
    let c = s.submit_async("/v1/curvature", None, obj()).await;
    s.wait_running(&c, 2000).await;
    s.delete(&c).await;
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn results_over_the_memory_budget_expire_oldest_first() {
    // A budget smaller than one result: only the newest result is kept.
    let s = Server::start(ServiceConfig {
        result_memory_bytes: 1,
        ..config()
    })
    .await;
    let mut results = Vec::new();
    for _ in 0..3 {
        let r = s.post("/v1/curvature", Some("model/obj"), obj()).await;
        assert_eq!(r.status(), StatusCode::OK);
        results.push(content_location_of(&r));
    }
    for old in &results[..2] {
        let p = expect_problem(s.get(old).await, 410, "job-expired").await;
        // The 410 says the budget removed it, not the retention time (an hour by default).
        assert_eq!(p["reason"], "memory-budget", "{p}");
        let detail = p["detail"].as_str().unwrap();
        assert!(detail.contains("--result-memory-bytes"), "{detail}");
    }
    let r = s.get(&results[2]).await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_octahedron(&json_of(r).await, 6);
    s.shutdown().await.unwrap();
}

/// `n` `respond-async` curvature requests of the octahedron sent at once: their responses.
async fn burst_of_async_requests(s: &Server, n: usize) -> Vec<Response> {
    let posts: Vec<_> = (0..n)
        .map(|_| {
            let api = s.api();
            tokio::spawn(async move { api.post_obj_preferring("respond-async", obj()).await })
        })
        .collect();
    let mut responses = Vec::new();
    for post in posts {
        responses.push(post.await.unwrap());
    }
    responses
}

/// The value of the series `series` (name and labels) in `/metrics`, 0 while absent. The
/// recorder is the test process's, shared by its servers: compare counters before and after.
async fn metric(s: &Server, series: &str) -> f64 {
    let metrics = s.get("/metrics").await.text().await.unwrap();
    metrics
        .lines()
        .find_map(|l| l.strip_prefix(series)?.strip_prefix(' '))
        .map_or(0.0, |v| v.trim().parse().unwrap())
}

/// The budget counts promised jobs from their promise, before any result exists: of ten
/// `respond-async` requests sent at once under a 1-byte budget, one is accepted and nine get
/// `result-budget-full` (their jobs would have had no result yet: each waits 2 s first).
/// Under a budget of ten reservations, ten are accepted and every promised result stays
/// fetchable after they finish (over the budget: results are kept as promised); the next
/// `respond-async` request is refused while a synchronous one is still answered. With
/// `--data-dir` the results are on disk: ten under a 1-byte budget are accepted, fetchable,
/// and nothing is refused.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn promised_results_are_kept_under_a_small_budget() {
    let s = Server::start(ServiceConfig {
        result_memory_bytes: 1,
        debug_job_delay_ms: 2000,
        ..config()
    })
    .await;
    let responses = burst_of_async_requests(&s, 10).await;
    let accepted: Vec<_> = responses
        .iter()
        .filter(|r| r.status() == StatusCode::ACCEPTED)
        .map(location_of)
        .collect();
    assert_eq!(accepted.len(), 1, "{responses:?}");
    for r in responses {
        if r.status() != StatusCode::ACCEPTED {
            let p = expect_problem(r, 503, "result-budget-full").await;
            assert_eq!(p["limit"], 1, "{p}");
        }
    }
    assert_eq!(s.delete(&accepted[0]).await.status(), StatusCode::OK);
    s.poll_until_finished(&accepted[0]).await;
    s.shutdown().await.unwrap();

    // Each job reserves its estimated peak: room for exactly ten.
    let task = Task::Curvature(CurvatureJobParams::default());
    let budget = 10 * peak_bytes(&task, Some(MeshFormat::Obj), obj().len() as u64) as usize;
    let stores = [
        ("memory", None, budget),
        ("sqlite", Some(TempDir::new("promised")), 1),
    ];
    for (name, dir, result_memory_bytes) in stores {
        let s = Server::start(ServiceConfig {
            result_memory_bytes,
            debug_job_delay_ms: 300,
            data_dir: dir.as_ref().map(|d| d.path().to_path_buf()),
            ..config()
        })
        .await;
        let mut locations = Vec::new();
        for r in burst_of_async_requests(&s, 10).await {
            assert_eq!(r.status(), StatusCode::ACCEPTED, "{name}");
            locations.push(location_of(&r));
        }
        for location in &locations {
            let job = s.poll_until_finished(location).await;
            assert_eq!(job["status"], "succeeded", "{name}: {job}");
        }
        for location in &locations {
            let r = s.result(location, None).await;
            assert_eq!(r.status(), StatusCode::OK, "{name}: {location}");
            assert_octahedron(&json_of(r).await, 6);
        }
        let refusals = "beltrami_refusals_total{reason=\"result-budget-full\"}";
        let refused_before = metric(&s, refusals).await;
        let r = s
            .post_with("/v1/curvature", &[("prefer", "respond-async")], obj())
            .await;
        if dir.is_some() {
            assert_eq!(r.status(), StatusCode::ACCEPTED, "{name}");
        } else {
            assert!(r.headers().contains_key("retry-after"), "{name}");
            let p = expect_problem(r, 503, "result-budget-full").await;
            assert_eq!(p["limit"], budget, "{name}: {p}");
            // Synchronous work has no promise to keep: still answered.
            let r = s.post("/v1/curvature", Some("model/obj"), obj()).await;
            assert_eq!(r.status(), StatusCode::OK, "{name}");
            assert_eq!(metric(&s, refusals).await, refused_before + 1.0, "{name}");
            let metrics = s.get("/metrics").await.text().await.unwrap();
            assert!(
                metrics.contains("beltrami_promised_result_bytes "),
                "{name}: {metrics}"
            );
        }
        s.shutdown().await.unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_synchronous_result_is_kept_for_its_short_retention() {
    let s = Server::start(ServiceConfig {
        sync_result_retention_s: 1,
        ..config()
    })
    .await;
    let r = s.post("/v1/curvature", Some("model/obj"), obj()).await;
    assert_eq!(r.status(), StatusCode::OK);
    let location = content_location_of(&r);
    assert_eq!(s.get(&location).await.status(), StatusCode::OK);
    // An async job's result is kept for the retention time (an hour) meanwhile.
    let promised = s.submit_async("/v1/curvature", None, obj()).await;
    s.poll_until_finished(&promised).await;
    tokio::time::sleep(Duration::from_millis(1600)).await;
    let p = expect_problem(s.get(&location).await, 410, "job-expired").await;
    assert_eq!(p["reason"], "sync-retention", "{p}");
    let detail = p["detail"].as_str().unwrap();
    assert!(detail.contains("--sync-result-retention-s"), "{detail}");
    assert_eq!(s.result(&promised, None).await.status(), StatusCode::OK);
    s.shutdown().await.unwrap();
}

/// With two workers, one is reserved for the small lane: a 1k-vertex curvature request is
/// answered (200, not 202 after its wait) while a long smoothing job computes and another
/// waits in the large lane.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_small_job_is_answered_while_long_smoothing_jobs_run() {
    let s = Server::start(ServiceConfig {
        workers: 2,
        ..config()
    })
    .await;
    // 16,386 vertices smoothed for 1,000 steps: seconds at least, each step cancellable.
    let long = sphere_obj(6);
    let path = "/v1/smooth?steps=1000";
    let first = s.submit_async(path, Some("model/obj"), long.clone()).await;
    let second = s.submit_async(path, Some("model/obj"), long).await;
    s.wait_running(&first, 2000).await;
    let r = s.post_obj_preferring("wait=20", sphere_obj(4)).await;
    assert_eq!(r.status(), StatusCode::OK);
    // Answered while the long jobs had not finished: its wait was not theirs.
    assert_eq!(s.job(&first).await["status"], "running");
    assert_eq!(s.job(&second).await["status"], "queued");
    let metrics = s.get("/metrics").await.text().await.unwrap();
    let waiting = "beltrami_lane_queue_depth{lane=\"large\"} 1";
    assert!(metrics.contains(waiting), "{metrics}");
    assert!(
        metrics.contains("beltrami_job_duration_seconds"),
        "{metrics}"
    );
    for location in [&first, &second] {
        assert_eq!(s.delete(location).await.status(), StatusCode::OK);
    }
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_over_the_time_limit_fails_with_job_timeout() {
    // Jobs that sleep (cancellably) 5 s before computing, under a limit of 1 s.
    let s = Server::start(ServiceConfig {
        max_job_seconds: 1,
        debug_job_delay_ms: 5000,
        ..config()
    })
    .await;
    let location = s.submit_obj(obj()).await;
    let job = s.poll_until_finished(&location).await;
    assert_eq!(job["status"], "failed", "{job}");
    assert_eq!(job["error"]["type"], "/problems/job-timeout", "{job}");
    assert_eq!(job["error"]["status"], 413, "{job}");
    assert_eq!(job["error"]["limit_s"], 1, "{job}");
    let r = s.result(&location, None).await;
    expect_problem(r, 413, "job-timeout").await;
    s.shutdown().await.unwrap();
}

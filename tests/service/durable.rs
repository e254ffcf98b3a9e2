//! The durable job stores, `--data-dir` (SQLite) and `--database-url` (PostgreSQL), through
//! the real server (in-process, restarted on the same store): promised jobs and their results
//! survive a restart, a synchronous answer touches no disk, retention and 410 hold across
//! restarts, a client's cancellation is final and a shutdown's is not. Every test runs on each
//! store and prints the store's name first (a failure's captured output names it).

use beltrami::service::ServiceConfig;
use reqwest::StatusCode;
use reqwest::header::CONTENT_TYPE;

use super::support::*;

/// A server on the durable `store`, with `workers` workers and jobs that sleep `delay_ms`
/// before computing.
async fn durable_server(store: &Durable, workers: usize, delay_ms: u64) -> Server {
    Server::start(store.config(ServiceConfig {
        workers,
        debug_job_delay_ms: delay_ms,
        shutdown_grace_s: 0,
        replica_name: Some("replica-a".into()),
        ..config()
    }))
    .await
}

/// Each durable store ([`Durable::each`], in a directory named `dir_name`), its name printed
/// as the test comes to it, so that a failure's captured output names the store.
fn each_store(dir_name: &str) -> impl Iterator<Item = Durable> {
    Durable::each(dir_name).into_iter().map(|(name, store)| {
        println!("store: {name}");
        store
    })
}

/// A one-worker server on `store` whose jobs sleep a minute, with one job running and one
/// queued behind it: the server, the running job's location and the queued one's.
async fn one_running_one_queued(store: &Durable) -> (Server, String, String) {
    let s = durable_server(store, 1, 60_000).await;
    let running = s.submit_obj(obj()).await;
    s.wait_running(&running, 400).await;
    let queued = s.submit_obj(obj()).await;
    (s, running, queued)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_promised_job_and_its_result_survive_a_restart() {
    for store in each_store("durable-result") {
        let s = durable_server(&store, 2, 0).await;
        // A small result (SQLite keeps it in the job's row) and one above 1 MiB (SQLite: a
        // file; PostgreSQL: several chunks).
        let mut jobs = Vec::new();
        for (what, body) in [("small", obj()), ("large", sphere_obj(5))] {
            let location = s.submit_obj(body.clone()).await;
            let job = s.poll_until_finished(&location).await;
            assert_eq!(job["status"], "succeeded", "{what}: {job}");
            assert_eq!(
                (job["attempt"].as_u64(), job["replica"].as_str()),
                (Some(1), Some("replica-a")),
                "{what}"
            );
            let before = s.result(&location, None).await;
            assert_eq!(before.status(), StatusCode::OK, "{what}");
            let before = before.bytes().await.unwrap();
            // Answered the bytes rendered for the store: what a render of the engine result
            // gives (the synchronous answer to the same request); another representation is
            // still rendered from the engine result while it is in memory.
            let rendered = s.post("/v1/curvature", Some("model/obj"), body).await;
            assert!(
                rendered.bytes().await.unwrap() == before,
                "{what}: the stored bytes differ from a render"
            );
            let npz = s.result(&location, Some("application/x-npz")).await;
            assert_eq!(
                npz.status(),
                StatusCode::OK,
                "{what}: another representation"
            );
            jobs.push((what, location, before));
        }
        assert!(
            jobs[1].2.len() > 1 << 20,
            "the large result is {} B",
            jobs[1].2.len()
        );
        s.shutdown().await.unwrap();
        if let Durable::Dir(dir) = &store {
            let files = std::fs::read_dir(dir.path().join("results"))
                .unwrap()
                .count();
            assert_eq!(files, 1, "only the large result is a file");
        }

        let s = durable_server(&store, 2, 0).await;
        for (what, location, before) in jobs {
            let job = s.job(&location).await;
            assert_eq!(job["status"], "succeeded", "{what}: {job}");
            assert_eq!(job["attempt"], 1, "{what}: {job}");
            assert_eq!(job["result"], format!("{location}/result"), "{what}");
            let after = s.result(&location, None).await;
            assert_eq!(after.status(), StatusCode::OK, "{what}");
            assert_eq!(after.headers()[CONTENT_TYPE], "application/json", "{what}");
            assert_eq!(
                after.headers()["content-location"],
                format!("{location}/result"),
                "{what}"
            );
            assert!(
                after.bytes().await.unwrap() == before,
                "{what}: the stored result differs"
            );
            // Only the representation the POST asked for is kept across a restart.
            let p = expect_problem(
                s.result(&location, Some("application/x-npz")).await,
                406,
                "not-acceptable",
            )
            .await;
            assert_eq!(
                p["supported"],
                serde_json::json!(["application/json"]),
                "{what}: {p}"
            );
        }
        s.shutdown().await.unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_synchronous_answer_is_not_recorded() {
    for store in each_store("durable-sync") {
        let s = durable_server(&store, 2, 0).await;
        let r = s.post("/v1/curvature", Some("model/obj"), obj()).await;
        assert_eq!(r.status(), StatusCode::OK);
        let location = content_location_of(&r)
            .trim_end_matches("/result")
            .to_string();
        assert_eq!(s.job(&location).await["status"], "succeeded");
        s.shutdown().await.unwrap();
        let s = durable_server(&store, 2, 0).await;
        expect_problem(s.get(&location).await, 404, "not-found").await;
        s.shutdown().await.unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn jobs_a_shutdown_stopped_run_after_the_restart() {
    for store in each_store("durable-requeue") {
        let (s, running, queued) = one_running_one_queued(&store).await;
        // A wait that expires (Prefer: wait=0) is a promise too: recorded before its 202.
        let r = s.post_obj_preferring("wait=0", obj()).await;
        assert_eq!(r.status(), StatusCode::ACCEPTED);
        assert!(r.headers().get("preference-applied").is_none());
        let waited = location_of(&r);
        let api = s.api();
        s.shutdown().await.unwrap();
        drop(api);

        // The shutdown put the running job back in the queue (attempt 1 done, 2 to come).
        let s = durable_server(&store, 1, 0).await;
        for (location, attempts) in [(&running, 2), (&queued, 1), (&waited, 1)] {
            let job = s.poll_until_finished(location).await;
            assert_eq!(job["status"], "succeeded", "{location}: {job}");
            assert_eq!(job["attempt"], attempts, "{location}: {job}");
            let r = s.result(location, None).await;
            assert_octahedron(&ok_json(r).await, 6);
        }
        let metrics = s.get("/metrics").await.text().await.unwrap();
        for line in [
            "beltrami_jobs_recovered_total{state=\"queued\"}",
            "beltrami_job_retries_total{kind=\"curvature\"}",
            "beltrami_jobs_running",
        ] {
            assert!(metrics.contains(line), "/metrics lacks {line}");
        }
        s.shutdown().await.unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_clients_cancellation_is_final_across_a_restart() {
    for store in each_store("durable-cancel") {
        let (s, running, queued) = one_running_one_queued(&store).await;
        for location in [&queued, &running] {
            assert_eq!(s.delete(location).await.status(), StatusCode::OK);
            assert_eq!(s.poll_until_finished(location).await["status"], "cancelled");
        }
        s.shutdown().await.unwrap();
        let s = durable_server(&store, 1, 0).await;
        for location in [&queued, &running] {
            assert_eq!(s.job(location).await["status"], "cancelled", "{location}");
            expect_problem(s.result(location, None).await, 409, "job-cancelled").await;
        }
        s.shutdown().await.unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn retention_and_410_hold_across_restarts() {
    for store in each_store("durable-retention") {
        let start = |retention_s| {
            Server::start(store.config(ServiceConfig {
                job_retention_s: retention_s,
                ..config()
            }))
        };
        let s = start(1).await;
        let expired = s.submit_obj(obj()).await;
        s.poll_until_finished(&expired).await;
        tokio::time::sleep(std::time::Duration::from_millis(1600)).await;
        expect_problem(s.get(&expired).await, 410, "job-expired").await;
        let finished = s.submit_obj(obj()).await;
        s.poll_until_finished(&finished).await;
        s.shutdown().await.unwrap();
        // Restarted with a longer retention: the tombstone still answers 410; the finished job is
        // still served, until its retention (counted from when it finished) passes.
        let s = start(2).await;
        let p = expect_problem(s.get(&expired).await, 410, "job-expired").await;
        assert_eq!(p["reason"], "retention", "{p}");
        assert_eq!(s.job(&finished).await["status"], "succeeded");
        tokio::time::sleep(std::time::Duration::from_millis(2600)).await;
        expect_problem(s.result(&finished, None).await, 410, "job-expired").await;
        s.shutdown().await.unwrap();
    }
}

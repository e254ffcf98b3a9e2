//! Replicas sharing one PostgreSQL database (`--database-url`): release binaries on loopback
//! share its queue (a replica killed with `kill -9` has its jobs taken over once their leases
//! expire, each job ends with exactly one result), any replica answers for any job, a
//! cancellation sent to one replica stops the job on the replica running it, and while the
//! database is unreachable `/readyz` and the job routes answer 503 until it is back. No
//! wall-clock assertions: generous deadlines, and orders and outcomes asserted.

use std::collections::BTreeMap;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use beltrami::service::ServiceConfig;
use reqwest::StatusCode;
use serde_json::Value;

use super::support::*;

/// A `beltrami serve` process (the release binary) on a database shared with others, killed
/// when dropped.
struct Replica {
    name: String,
    child: Child,
    api: Api,
}

impl Replica {
    /// Starts replica `name` on `url` with two workers, a lease of 2 s, and jobs sleeping
    /// `delay_ms` before they compute; returns once it listens.
    fn start(url: &str, name: &str, delay_ms: u64) -> Self {
        let address = free_address();
        let mut child = Command::new(env!("CARGO_BIN_EXE_beltrami"))
            .args(["serve", "--bind", &address, "--workers", "2"])
            .args(["--compute-threads", "1", "--lease-s", "2"])
            .args(["--replica-name", name, "--database-url", url])
            .args(["--debug-job-delay-ms", &delay_ms.to_string()])
            .env_remove("BELTRAMI_DATA_DIR")
            .env_remove("BELTRAMI_CRASH_AT")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("beltrami serve starts");
        wait_listening(&mut child, &address, &format!("replica {name}"));
        Replica {
            name: name.to_string(),
            child,
            api: Api {
                base: format!("http://{address}"),
                client: reqwest::Client::new(),
            },
        }
    }

    fn kill9(&mut self) {
        let _ = self.child.kill(); // SIGKILL
        let _ = self.child.wait();
    }
}

impl Drop for Replica {
    fn drop(&mut self) {
        self.kill9();
    }
}

/// Polls `check` every 50 ms until it gives a value, `within` at most (then fails, saying
/// `what` never happened).
async fn eventually<T, F: std::future::Future<Output = Option<T>>>(
    what: &str,
    within: Duration,
    mut check: impl FnMut() -> F,
) -> T {
    let deadline = Instant::now() + within;
    loop {
        if let Some(value) = check().await {
            return value;
        }
        assert!(Instant::now() < deadline, "{what} never happened");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Whether a job document's status is final.
fn finished(job: &Value) -> bool {
    ["succeeded", "failed", "cancelled"].contains(&job["status"].as_str().unwrap_or(""))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_replicas_share_the_queue_and_survive_a_kill() {
    let url = fresh_database_url();
    let mut replicas: Vec<Replica> = (0..3)
        .map(|i| Replica::start(&url, &format!("replica-{i}"), 2000))
        .collect();
    let mut locations = Vec::new();
    for i in 0..30 {
        let api = &replicas[i % 3].api;
        locations.push(
            api.submit_async("/v1/curvature", Some("model/obj"), obj())
                .await,
        );
    }
    // Kill replica-0 while it runs a job (as replica-1 sees it, from the shared store); the
    // jobs it was running are those its lease still names right after the kill.
    let observer = replicas[1].api.clone();
    eventually(
        "a job running on replica-0",
        Duration::from_secs(60),
        || async {
            for location in &locations {
                let job = observer.job(location).await;
                if job["status"] == "running" && job["replica"] == "replica-0" {
                    return Some(());
                }
            }
            None
        },
    )
    .await;
    replicas[0].kill9();
    let interrupted: Vec<String> = sql(
        &url,
        "SELECT id FROM jobs WHERE state = 'running' AND replica = 'replica-0'",
    )
    .await
    .iter()
    .map(|row| format!("/v1/jobs/{}", row.get::<_, String>(0)))
    .collect();
    assert!(
        !interrupted.is_empty(),
        "replica-0 ran no job when it was killed"
    );
    let survivors = &replicas[1..];

    // Every job ends succeeded on a survivor; the interrupted ones in a later attempt.
    let mut documents = BTreeMap::new();
    for location in &locations {
        let job = eventually(
            &format!("the end of {location}"),
            Duration::from_secs(120),
            || async {
                let job = survivors[0].api.job(location).await;
                finished(&job).then_some(job)
            },
        )
        .await;
        assert_eq!(job["status"], "succeeded", "{location}: {job}");
        documents.insert(location.clone(), job);
    }
    for location in &interrupted {
        let job = &documents[location];
        assert!(job["attempt"].as_u64().unwrap() >= 2, "{location}: {job}");
        assert_ne!(job["replica"], "replica-0", "{location}: {job}");
    }
    // Every survivor answers every job URL with the same document and the same result.
    let mut reference_result = None;
    for location in &locations {
        let mut results = Vec::new();
        for replica in survivors {
            let job = replica.api.job(location).await;
            assert_eq!(job, documents[location], "{} on {location}", replica.name);
            let r = replica.api.result(location, None).await;
            assert_eq!(r.status(), StatusCode::OK, "{} on {location}", replica.name);
            results.push(r.bytes().await.unwrap());
        }
        assert!(results.windows(2).all(|w| w[0] == w[1]), "{location}");
        let reference = reference_result.get_or_insert_with(|| results[0].clone());
        assert!(results[0] == *reference, "{location}: another result");
    }
    // Exactly one result per job: one chunk each (a small result), and no input left.
    let rows = sql(
        &url,
        "SELECT job_id, part, count(*) FROM job_chunks GROUP BY job_id, part",
    )
    .await;
    assert_eq!(rows.len(), 30, "one part per job");
    for row in &rows {
        let (id, part, chunks): (String, String, i64) = (row.get(0), row.get(1), row.get(2));
        assert_eq!((part.as_str(), chunks), ("result", 1), "job {id}");
    }
    let mut takeovers = 0.0;
    for replica in survivors {
        let metrics = replica.api.get("/metrics").await.text().await.unwrap();
        for line in metrics.lines() {
            if line.starts_with("beltrami_job_takeovers_total") {
                takeovers += line.rsplit(' ').next().unwrap().parse::<f64>().unwrap();
            }
        }
        let running = format!("beltrami_jobs_running{{replica=\"{}\"}}", replica.name);
        assert!(metrics.contains(&running), "{}: no {running}", replica.name);
        assert!(
            metrics.contains("beltrami_shared_queue_depth"),
            "{}",
            replica.name
        );
    }
    assert!(
        takeovers >= interrupted.len() as f64,
        "takeovers: {takeovers}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancellation_sent_to_one_replica_stops_the_job_on_another() {
    let url = fresh_database_url();
    let replicas = [
        Replica::start(&url, "replica-a", 60_000),
        Replica::start(&url, "replica-b", 60_000),
    ];
    let location = replicas[0]
        .api
        .submit_async("/v1/curvature", Some("model/obj"), obj())
        .await;
    let runner = eventually("the job's start", Duration::from_secs(30), || async {
        let job = replicas[1].api.job(&location).await;
        (job["status"] == "running").then(|| job["replica"].as_str().unwrap().to_string())
    })
    .await;
    let (running_on, other) = if runner == replicas[0].name {
        (&replicas[0], &replicas[1])
    } else {
        (&replicas[1], &replicas[0])
    };
    assert_eq!(running_on.name, runner);
    assert_eq!(other.api.delete(&location).await.status(), StatusCode::OK);
    let job = eventually("the cancellation", Duration::from_secs(30), || async {
        let job = running_on.api.job(&location).await;
        finished(&job).then_some(job)
    })
    .await;
    assert_eq!(job["status"], "cancelled", "{job}");
    assert_eq!(other.api.job(&location).await, job);
    expect_problem(
        other.api.result(&location, None).await,
        409,
        "job-cancelled",
    )
    .await;
}

/// Runs `statement` on the tests' server as its superuser, outside the test's database.
async fn admin(url: &str, statement: &str) {
    let (base, _) = url.rsplit_once('/').unwrap();
    sql(&format!("{base}/postgres"), statement).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unreachable_database_is_a_503_until_it_is_back() {
    let url = fresh_database_url();
    let database = url.rsplit('/').next().unwrap().to_string();
    let s = Server::start(ServiceConfig {
        database_url: Some(url.clone()),
        lease_s: 2,
        ..config()
    })
    .await;
    let before = s
        .submit_async("/v1/curvature", Some("model/obj"), obj())
        .await;
    assert_eq!(s.poll_until_finished(&before).await["status"], "succeeded");
    assert_eq!(s.get("/readyz").await.status(), StatusCode::OK);

    // The database refuses connections and drops the open ones.
    admin(
        &url,
        &format!("ALTER DATABASE {database} WITH ALLOW_CONNECTIONS false"),
    )
    .await;
    admin(
        &url,
        &format!(
            "SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = '{database}'"
        ),
    )
    .await;
    let r = s.get("/readyz").await;
    assert_eq!(r.status(), StatusCode::SERVICE_UNAVAILABLE);
    assert_eq!(r.headers()["retry-after"], "2");
    assert_eq!(json_of(r).await["status"], "store-unavailable");
    let r = s
        .post_with(
            "/v1/curvature",
            &[("prefer", "respond-async"), ("content-type", "model/obj")],
            obj(),
        )
        .await;
    let p = expect_problem(r, 503, "store-unavailable").await;
    assert_eq!(p["status"], 503, "{p}");
    // A job this replica does not hold is looked up in the store: 503, never a hang or a 500.
    let unknown = format!("/v1/jobs/{}", "0".repeat(32));
    for path in [unknown.clone(), format!("{unknown}/result")] {
        let r = s.get(&path).await;
        assert!(r.headers().contains_key("retry-after"), "{path}");
        expect_problem(r, 503, "store-unavailable").await;
    }

    // Back: ready again, and new work is accepted and runs.
    admin(
        &url,
        &format!("ALTER DATABASE {database} WITH ALLOW_CONNECTIONS true"),
    )
    .await;
    eventually("readiness", Duration::from_secs(30), || async {
        (s.get("/readyz").await.status() == StatusCode::OK).then_some(())
    })
    .await;
    let after = s
        .submit_async("/v1/curvature", Some("model/obj"), obj())
        .await;
    assert_eq!(s.poll_until_finished(&after).await["status"], "succeeded");
    expect_problem(s.get(&unknown).await, 404, "not-found").await;
    s.shutdown().await.unwrap();
}

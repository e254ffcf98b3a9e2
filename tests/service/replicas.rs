//! Replicas sharing one PostgreSQL database (`--database-url`): release binaries on loopback
//! share its queue (a replica killed with `kill -9` has its jobs taken over once their leases
//! expire, each job ends with exactly one result), any replica answers for any job, a
//! cancellation sent to one replica stops the job on the replica running it, while the
//! database is unreachable `/readyz` and the job routes answer 503 until it is back, and an
//! `Idempotency-Key` names one job on every replica until that job expires. No wall-clock
//! assertions: generous deadlines, and orders and outcomes asserted.

use std::collections::BTreeMap;
use std::process::{Child, Stdio};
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
        Self::start_with(url, name, delay_ms, &[])
    }

    /// Replicas `names`, each as [`Self::start`] starts it.
    fn start_all(url: &str, names: &[&str], delay_ms: u64) -> Vec<Self> {
        names
            .iter()
            .map(|name| Self::start(url, name, delay_ms))
            .collect()
    }

    /// [`Self::start`] with `flags` added to `beltrami serve`'s.
    fn start_with(url: &str, name: &str, delay_ms: u64, flags: &[&str]) -> Self {
        let address = free_address();
        let mut child = serve_command(&address)
            .args(["--workers", "2", "--lease-s", "2"])
            .args(["--replica-name", name, "--database-url", url])
            .args(["--debug-job-delay-ms", &delay_ms.to_string()])
            .args(flags)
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
        locations.push(api.submit_obj(obj()).await);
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
    let replicas = Replica::start_all(&url, &["replica-a", "replica-b"], 60_000);
    let location = replicas[0].api.submit_obj(obj()).await;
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
    let before = s.submit_obj(obj()).await;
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
    let r = s.post_obj_preferring("respond-async", obj()).await;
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
    let after = s.submit_obj(obj()).await;
    assert_eq!(s.poll_until_finished(&after).await["status"], "succeeded");
    expect_problem(s.get(&unknown).await, 404, "not-found").await;
    s.shutdown().await.unwrap();
}

/// How many job rows not expired carry `Idempotency-Key` `key`.
async fn jobs_with_key(url: &str, key: &str) -> i64 {
    let rows = sql(
        url,
        &format!(
            "SELECT count(*) FROM jobs WHERE idempotency_key = '{key}' AND state <> 'expired'"
        ),
    )
    .await;
    rows[0].get(0)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_idempotency_key_names_the_same_job_on_every_replica() {
    let url = fresh_database_url();
    let replicas = Replica::start_all(&url, &["replica-a", "replica-b", "replica-c"], 500);
    let [a, b, c] = [&replicas[0].api, &replicas[1].api, &replicas[2].api];
    let first = post_curvature_keyed(a, "shared-1", Some("respond-async"), obj()).await;
    assert_eq!(first.status(), StatusCode::ACCEPTED);
    let location = location_of(&first);
    // The same request on another replica: the same job, answered as its own Prefer asks.
    let again = post_curvature_keyed(b, "shared-1", Some("respond-async"), obj()).await;
    assert_eq!(again.status(), StatusCode::ACCEPTED);
    assert_eq!(location_of(&again), location);
    assert_eq!(again.headers()["preference-applied"], "respond-async");
    // Another request with the key, on a replica that never saw it: 422.
    let other = post_curvature_keyed(c, "shared-1", Some("respond-async"), sphere_obj(1)).await;
    let p = expect_problem(other, 422, "idempotency-key-reused").await;
    assert_eq!(p["parameter"], "Idempotency-Key", "{p}");
    // A waiting duplicate on a third replica gets the job's result once it finished.
    let waited = post_curvature_keyed(c, "shared-1", Some("wait=60"), obj()).await;
    assert_eq!(waited.status(), StatusCode::OK);
    assert_eq!(
        waited.headers()["content-location"],
        format!("{location}/result")
    );
    let result = a.result(&location, None).await;
    assert_eq!(result.status(), StatusCode::OK);
    assert!(waited.bytes().await.unwrap() == result.bytes().await.unwrap());
    assert_eq!(a.job(&location).await["status"], "succeeded");
    // A finished job's key still names it: a 202 with its Location, as in one process.
    let late = post_curvature_keyed(b, "shared-1", Some("respond-async"), obj()).await;
    assert_eq!(late.status(), StatusCode::ACCEPTED);
    assert_eq!(location_of(&late), location);
    assert_eq!(jobs_with_key(&url, "shared-1").await, 1);
    let all: i64 = sql(&url, "SELECT count(*) FROM jobs").await[0].get(0);
    assert_eq!(all, 1, "one job in all");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_submissions_of_a_new_key_to_replicas_make_one_job() {
    let url = fresh_database_url();
    let replicas: Vec<Replica> = (0..3)
        .map(|i| Replica::start(&url, &format!("racer-{i}"), 200))
        .collect();
    for round in 0..8 {
        let key = format!("race-{round}");
        // Every replica gets the new key at once, twice.
        let requests: Vec<_> = (0..6)
            .map(|i| {
                let (api, key) = (replicas[i % 3].api.clone(), key.clone());
                tokio::spawn(async move {
                    post_curvature_keyed(&api, &key, Some("respond-async"), obj()).await
                })
            })
            .collect();
        let mut locations = Vec::new();
        for (i, request) in requests.into_iter().enumerate() {
            let answer = request.await.unwrap();
            match answer.status() {
                StatusCode::ACCEPTED => locations.push(location_of(&answer)),
                StatusCode::CONFLICT => {
                    expect_problem(answer, 409, "idempotency-key-in-use").await;
                }
                status => panic!(
                    "{key}, request {i}: {status}: {}",
                    answer.text().await.unwrap()
                ),
            }
        }
        assert!(!locations.is_empty(), "{key}: only 409s");
        assert!(
            locations.windows(2).all(|w| w[0] == w[1]),
            "{key}: {locations:?}"
        );
        assert_eq!(jobs_with_key(&url, &key).await, 1, "{key}");
    }
    let all: i64 = sql(&url, "SELECT count(*) FROM jobs").await[0].get(0);
    assert_eq!(all, 8, "one job per key");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_key_is_gone_on_every_replica_after_its_jobs_retention() {
    let url = fresh_database_url();
    let flags = ["--job-retention-s", "1"];
    let replicas = [
        Replica::start_with(&url, "keeper-a", 0, &flags),
        Replica::start_with(&url, "keeper-b", 0, &flags),
    ];
    let [a, b] = [&replicas[0].api, &replicas[1].api];
    let first = post_curvature_keyed(a, "expiring", Some("respond-async"), obj()).await;
    assert_eq!(first.status(), StatusCode::ACCEPTED);
    let location = location_of(&first);
    eventually("the job's expiry", Duration::from_secs(60), || async {
        (b.get(&location).await.status() == StatusCode::GONE).then_some(())
    })
    .await;
    eventually(
        "the expiry of the key's row",
        Duration::from_secs(60),
        || async { (jobs_with_key(&url, "expiring").await == 0).then_some(()) },
    )
    .await;
    // Another body with the key is now a new job, on either replica: the same one.
    let second = post_curvature_keyed(b, "expiring", Some("respond-async"), sphere_obj(1)).await;
    assert_eq!(second.status(), StatusCode::ACCEPTED);
    assert_ne!(location_of(&second), location);
    let on_a = post_curvature_keyed(a, "expiring", Some("respond-async"), sphere_obj(1)).await;
    assert_eq!(on_a.status(), StatusCode::ACCEPTED);
    assert_eq!(location_of(&on_a), location_of(&second));
    assert_eq!(jobs_with_key(&url, "expiring").await, 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_retry_to_the_accepting_replica_gets_the_job_another_replica_ran() {
    let url = fresh_database_url();
    let busy = Replica::start(&url, "busy", 60_000);
    let free = Replica::start(&url, "free", 0);
    // Both of busy's workers run a synchronous job (never recorded: no other replica can
    // take them), so a job it accepts next stays in its lanes and free runs it.
    let waiting: Vec<_> = (0..2)
        .map(|_| {
            let api = busy.api.clone();
            tokio::spawn(async move {
                let _ = api.post_obj_preferring("wait=120", obj()).await;
            })
        })
        .collect();
    let running = "beltrami_jobs_running{replica=\"busy\"} 2";
    eventually(
        "two jobs running on busy",
        Duration::from_secs(30),
        || async {
            let metrics = busy.api.get("/metrics").await.text().await.unwrap();
            metrics.contains(running).then_some(())
        },
    )
    .await;
    let first =
        post_curvature_keyed(&busy.api, "ran-elsewhere", Some("respond-async"), obj()).await;
    assert_eq!(first.status(), StatusCode::ACCEPTED);
    let location = location_of(&first);
    let job = eventually("the job's end", Duration::from_secs(30), || async {
        let job = free.api.job(&location).await;
        finished(&job).then_some(job)
    })
    .await;
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["replica"], "free", "{job}");
    // Retries on the replica that accepted it: the same job, its result once it finished.
    let again =
        post_curvature_keyed(&busy.api, "ran-elsewhere", Some("respond-async"), obj()).await;
    assert_eq!(again.status(), StatusCode::ACCEPTED);
    assert_eq!(location_of(&again), location);
    let waited = post_curvature_keyed(&busy.api, "ran-elsewhere", Some("wait=30"), obj()).await;
    assert_eq!(waited.status(), StatusCode::OK);
    assert_eq!(
        waited.headers()["content-location"],
        format!("{location}/result")
    );
    assert_eq!(jobs_with_key(&url, "ran-elsewhere").await, 1);
    for request in waiting {
        request.abort();
    }
}

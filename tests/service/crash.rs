//! Crash tests with the release binary on `--data-dir`: the server is killed (`kill -9`) at
//! random moments and aborts at named points (the `BELTRAMI_CRASH_AT` test hook:
//! `after-commit`, `mid-solve`, `before-result`, `after-result`), then restarts on the same
//! directory. Every job answered 202 must end `succeeded` with a result byte-identical to an
//! undisturbed run, none lost and none run to two results; a job that crashes the server on
//! every attempt ends `failed` with `crashed-repeatedly`.

use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use reqwest::StatusCode;

use super::support::*;

/// `beltrami serve --data-dir DIR` on a fresh port; killed (`SIGKILL`) on drop.
struct Process {
    child: Child,
    api: Api,
}

impl Process {
    /// Starts the server on `dir` with `workers` workers, jobs sleeping `delay_ms`, and the
    /// crash hook at `crash_at`; returns once it listens, or `None` if it exited first (a
    /// recovered job that reached the crash point at once).
    fn start(dir: &Path, delay_ms: u64, crash_at: Option<&str>) -> (Child, Option<Api>) {
        let port = TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let address = format!("127.0.0.1:{port}");
        let mut command = serve_command(&address);
        command
            .args(["--workers", "1", "--max-attempts", "3"])
            .args(["--debug-job-delay-ms", &delay_ms.to_string()])
            .arg("--data-dir")
            .arg(dir)
            .stderr(Stdio::null());
        if let Some(point) = crash_at {
            command.env("BELTRAMI_CRASH_AT", point);
        }
        let mut child = command.spawn().expect("beltrami serve starts");
        let deadline = Instant::now() + Duration::from_secs(20);
        while TcpStream::connect(&address).is_err() {
            if child.try_wait().unwrap().is_some() {
                return (child, None);
            }
            assert!(Instant::now() < deadline, "beltrami serve never listened");
            std::thread::sleep(Duration::from_millis(10));
        }
        let api = Api {
            base: format!("http://{address}"),
            client: reqwest::Client::new(),
        };
        (child, Some(api))
    }

    /// A server that must come up.
    fn up(dir: &Path, delay_ms: u64, crash_at: Option<&str>) -> Self {
        let (child, api) = Self::start(dir, delay_ms, crash_at);
        Process {
            child,
            api: api.expect("the server exited before listening"),
        }
    }

    /// Starts the server with the crash hook at `point` and waits for it to die there; it may
    /// die before it listens (a recovered job that reaches the hook at once).
    fn start_until_crash(dir: &Path, delay_ms: u64, point: &str) {
        let (child, api) = Self::start(dir, delay_ms, Some(point));
        let no_api = || Api {
            base: String::new(),
            client: reqwest::Client::new(),
        };
        let crashing = Process {
            child,
            api: api.unwrap_or_else(no_api),
        };
        crashing.wait_for_crash();
    }

    fn kill9(mut self) {
        let _ = self.child.kill(); // SIGKILL
        let _ = self.child.wait();
    }

    /// Waits for the server to die by itself (the crash hook), 20 s at most.
    fn wait_for_crash(mut self) {
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                assert!(!status.success(), "the server exited cleanly: {status}");
                return;
            }
            assert!(Instant::now() < deadline, "the server did not crash");
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The requests the tests submit: path and `Accept` (one result per representation kind).
const REQUESTS: [(&str, &str); 3] = [
    ("/v1/curvature", "application/json"),
    (
        "/v1/curvature?quantities=mean_curvature,gaussian_curvature",
        "application/x-npz",
    ),
    ("/v1/smooth?steps=2", "model/obj"),
];

/// The results of [`REQUESTS`] from an undisturbed in-memory server.
async fn undisturbed() -> Vec<Vec<u8>> {
    let s = Server::default().await;
    let mut results = Vec::new();
    for (path, accept) in REQUESTS {
        let r = s.post_accept(path, "model/obj", accept, obj()).await;
        assert_eq!(r.status(), StatusCode::OK, "{path}");
        results.push(r.bytes().await.unwrap().to_vec());
    }
    s.shutdown().await.unwrap();
    results
}

/// Submits request `i` of [`REQUESTS`] with `Prefer: respond-async`; the Location of its
/// 202, or `None` when the server died before answering.
async fn submit(api: &Api, i: usize) -> Option<String> {
    let (path, accept) = REQUESTS[i % REQUESTS.len()];
    let r = api
        .client
        .post(api.url(path))
        .header("prefer", "respond-async")
        .header("content-type", "model/obj")
        .header("accept", accept)
        .body(obj())
        .send()
        .await
        .ok()?;
    assert_eq!(r.status(), StatusCode::ACCEPTED, "{path}");
    Some(location_of(&r))
}

/// Asserts that every job in `jobs` (request index, Location) succeeded with the undisturbed
/// result, fetched with its request's `Accept`; returns their attempts.
async fn assert_all_succeeded(
    api: &Api,
    jobs: &[(usize, String)],
    reference: &[Vec<u8>],
) -> Vec<u64> {
    let mut attempts = Vec::new();
    for (i, location) in jobs {
        let job = api.poll_until_finished(location).await;
        assert_eq!(job["status"], "succeeded", "{location}: {job}");
        let (_, accept) = REQUESTS[i % REQUESTS.len()];
        let r = api.result(location, Some(accept)).await;
        assert_eq!(r.status(), StatusCode::OK, "{location}");
        let bytes = r.bytes().await.unwrap();
        assert!(
            bytes == reference[i % REQUESTS.len()],
            "{location}: the result differs from an undisturbed run"
        );
        attempts.push(job["attempt"].as_u64().unwrap());
    }
    attempts
}

/// The results in the store: how many jobs have one (in their row or in a file). Asserts that
/// every file belongs to a row that points at it (none half written, none left by a second
/// run), so the count is one per succeeded job.
fn stored_results(dir: &Path) -> usize {
    let db = rusqlite::Connection::open(dir.join("jobs.sqlite3")).unwrap();
    let in_files: Vec<String> = db
        .prepare("SELECT id FROM jobs WHERE result IS NOT NULL AND result_bytes IS NULL")
        .unwrap()
        .query_map([], |row| row.get(0))
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    let with_result: i64 = db
        .query_row(
            "SELECT count(*) FROM jobs WHERE result IS NOT NULL",
            [],
            |r| r.get(0),
        )
        .unwrap();
    let mut files: Vec<String> = std::fs::read_dir(dir.join("results"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    let mut expected = in_files;
    expected.sort();
    assert_eq!(
        files, expected,
        "the result files are those the rows point at"
    );
    with_result as usize
}

/// Jobs submitted to a server whose jobs sleep a minute, which is then killed: the first job
/// is running (attempt 1), the others queued.
async fn killed_with_jobs(dir: &Path, count: usize) -> Vec<(usize, String)> {
    let p = Process::up(dir, 60_000, None);
    let mut jobs = Vec::new();
    for i in 0..count {
        jobs.push((i, submit(&p.api, i).await.expect("a 202")));
    }
    p.api.wait_running(&jobs[0].1, 400).await;
    wait_attempt_recorded(dir, &jobs[0].1);
    p.kill9();
    jobs
}

/// Waits (10 s at most) until the row of job `location` in `dir`'s store counts a started
/// attempt. The registry says `running` just before the start is committed, and a kill in
/// between would leave attempt 1 unrecorded: every later count would be one short.
fn wait_attempt_recorded(dir: &Path, location: &str) {
    let id = location.rsplit('/').next().unwrap();
    let db = rusqlite::Connection::open(dir.join("jobs.sqlite3")).unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let attempt: i64 = db
            .query_row("SELECT attempt FROM jobs WHERE id = ?1", [id], |r| r.get(0))
            .unwrap();
        if attempt >= 1 {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "attempt 1 of {id} never recorded"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn crashes_at_each_named_point_lose_nothing_and_run_nothing_twice() {
    let reference = undisturbed().await;
    // Where the recovered first job crashes, and the attempts each job then shows: the first
    // was interrupted once by the kill and once by the hook, unless its result was already
    // committed (`after-result`: it is not run again).
    for (point, first_attempts) in [("mid-solve", 3), ("before-result", 3), ("after-result", 2)] {
        let dir = TempDir::new("crash-point");
        let jobs = killed_with_jobs(dir.path(), 3).await;
        Process::start_until_crash(dir.path(), 0, point);
        let p = Process::up(dir.path(), 0, None);
        let attempts = assert_all_succeeded(&p.api, &jobs, &reference).await;
        assert_eq!(attempts, [first_attempts, 1, 1], "{point}");
        assert_eq!(stored_results(dir.path()), jobs.len(), "{point}");
        p.kill9();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_crash_after_the_commit_keeps_the_job() {
    let dir = TempDir::new("crash-commit");
    let p = Process::up(dir.path(), 0, Some("after-commit"));
    assert_eq!(
        submit(&p.api, 0).await,
        None,
        "the server answered past the crash point"
    );
    p.wait_for_crash();
    // The client got no Location, but the committed job runs after the restart.
    let p = Process::up(dir.path(), 0, None);
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let metrics = p.api.get("/metrics").await.text().await.unwrap();
        let finished = "beltrami_jobs_finished_total{kind=\"curvature\",status=\"succeeded\"} 1";
        if metrics.contains(finished) {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the recovered job did not run: {metrics}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert_eq!(stored_results(dir.path()), 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kills_at_random_moments_lose_nothing() {
    let reference = undisturbed().await;
    // A seed from the clock, printed, so that a failing run can be told apart.
    let mut seed = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos() as u64;
    println!("kill moments seed {seed}");
    let dir = TempDir::new("crash-random");
    let mut jobs = Vec::new();
    for round in 0..3 {
        let p = Process::up(dir.path(), 20, None);
        for i in 0..4 {
            if let Some(location) = submit(&p.api, round * 4 + i).await {
                jobs.push((round * 4 + i, location));
            }
        }
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let moment = Duration::from_millis((seed >> 33) % 150);
        tokio::time::sleep(moment).await;
        p.kill9();
    }
    let p = Process::up(dir.path(), 0, None);
    let attempts = assert_all_succeeded(&p.api, &jobs, &reference).await;
    assert!(attempts.iter().all(|a| (1..=3).contains(a)), "{attempts:?}");
    assert_eq!(stored_results(dir.path()), jobs.len());
    p.kill9();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_that_crashes_every_attempt_fails_crashed_repeatedly() {
    let dir = TempDir::new("crash-poison");
    let jobs = killed_with_jobs(dir.path(), 1).await;
    // Attempt 1 was killed; attempts 2 and 3 crash at the hook; then it is not run again.
    for _ in 2..=3 {
        Process::start_until_crash(dir.path(), 0, "mid-solve");
    }
    let p = Process::up(dir.path(), 0, Some("mid-solve"));
    let job = p.api.poll_until_finished(&jobs[0].1).await;
    assert_eq!(job["status"], "failed", "{job}");
    assert_eq!(job["attempt"], 3, "{job}");
    assert_eq!(
        job["error"]["type"], "/problems/crashed-repeatedly",
        "{job}"
    );
    assert_eq!(job["error"]["attempts"], 3, "{job}");
    let p500 = expect_problem(
        p.api.result(&jobs[0].1, None).await,
        500,
        "crashed-repeatedly",
    )
    .await;
    assert_eq!(p500["attempts"], 3);
    p.kill9();
}

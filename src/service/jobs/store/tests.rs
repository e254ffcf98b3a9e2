//! The conformance suite of [`JobStore`]: every case runs against the memory store, the
//! SQLite store (in a fresh temporary directory) and the PostgreSQL store (in a fresh database
//! on the server `test_postgres` starts), and a failing case names its store.

use std::collections::HashMap;
use std::io::Read as _;
use std::path::PathBuf;
use std::sync::Arc;

use axum::http::StatusCode;
use bytes::Bytes;
use time::OffsetDateTime;

use super::*;
use crate::formats::MeshFormat;

/// A temporary directory removed when dropped.
pub(super) struct TempDir(pub(super) PathBuf);

impl TempDir {
    pub(super) fn new() -> Self {
        let dir =
            std::env::temp_dir().join(format!("beltrami-store-{}", uuid::Uuid::new_v4().simple()));
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Runs `case` against each store; the durable stores are also reopened (a restart) and
/// handed to `after_reopen`, which sees what a new process would.
fn each_store(case: impl Fn(&str, &dyn JobStore), after_reopen: impl Fn(&str, &dyn JobStore)) {
    case("memory", &MemoryStore::new());
    let dir = TempDir::new();
    {
        let store = SqliteStore::open(&dir.0).unwrap();
        case("sqlite", &store);
    }
    let reopened = SqliteStore::open(&dir.0).unwrap();
    after_reopen("sqlite reopened", &reopened);
    let url = test_postgres::fresh_database_url();
    {
        let store = PgStore::connect(&url).unwrap();
        case("postgres", &store);
    }
    let reopened = PgStore::connect(&url).unwrap();
    after_reopen("postgres reopened", &reopened);
}

pub(super) fn time(seconds: i64) -> OffsetDateTime {
    OffsetDateTime::from_unix_timestamp(1_800_000_000 + seconds).unwrap()
}

pub(super) fn new_job(id: &str, created: i64) -> NewJob {
    let mut resources = HashMap::new();
    resources.insert("mesh.bin".to_string(), vec![1, 2, 3]);
    NewJob {
        id: id.to_string(),
        kind: JobKind::Smooth,
        params: StoredParams {
            query: vec![
                ("steps".into(), "3".into()),
                ("method".into(), "implicit".into()),
            ],
            format: "gltf".into(),
        },
        accept: Some("model/gltf-binary".into()),
        created_at: time(created),
        input: Input {
            body: Bytes::from_static(b"{\"asset\":{}}"),
            format: MeshFormat::Gltf,
            resources: Arc::new(resources),
            hold: Default::default(),
        },
        running: None,
        idempotency: Some(IdempotencyKey {
            key: format!("key-{id}"),
            fingerprint: "0f".repeat(32),
        }),
        cost: Some(1000),
    }
}

pub(super) fn succeeded(at: i64, len: u64) -> Finished {
    Finished {
        status: JobStatus::Succeeded,
        at: time(at),
        error: None,
        result: Some(StoredResult {
            representation: "Glb".into(),
            complex: false,
            headers: vec![("content-type".into(), "model/gltf-binary".into())],
            len,
        }),
        output_bytes: 4096,
    }
}

pub(super) fn read_all(body: ResultBody) -> Vec<u8> {
    match body {
        ResultBody::Bytes(b) => b.to_vec(),
        ResultBody::File(mut f) => {
            let mut v = Vec::new();
            f.read_to_end(&mut v).unwrap();
            v
        }
        ResultBody::Stream(mut reader) => {
            let mut v = Vec::new();
            reader.read_to_end(&mut v).unwrap();
            v
        }
    }
}

#[test]
fn a_new_job_is_queued_with_its_input_and_parameters() {
    let check = |name: &str, store: &dyn JobStore| {
        let record = store.get("a").unwrap().expect(name);
        assert_eq!(record.state, RecordState::Queued, "{name}");
        assert_eq!(record.attempt, 0, "{name}");
        assert_eq!(record.kind, JobKind::Smooth, "{name}");
        assert_eq!(record.params, new_job("a", 0).params, "{name}");
        assert_eq!(
            record.accept.as_deref(),
            Some("model/gltf-binary"),
            "{name}"
        );
        assert_eq!(record.created_at, time(0), "{name}");
        assert_eq!(record.idempotency, new_job("a", 0).idempotency, "{name}");
        let input = store.input("a").unwrap().expect(name);
        assert_eq!(&input.body[..], b"{\"asset\":{}}", "{name}");
        assert_eq!(input.format, MeshFormat::Gltf, "{name}");
        assert_eq!(
            input.resources.get("mesh.bin"),
            Some(&vec![1, 2, 3]),
            "{name}"
        );
        assert!(store.get("unknown").unwrap().is_none(), "{name}");
        assert!(store.input("unknown").unwrap().is_none(), "{name}");
    };
    each_store(
        |name, store| {
            store.insert(&new_job("a", 0)).unwrap();
            check(name, store);
        },
        check,
    );
}

#[test]
fn attempts_count_up_and_a_stopped_job_goes_back_to_the_queue() {
    let check = |name: &str, store: &dyn JobStore| {
        let record = store.get("a").unwrap().unwrap();
        assert_eq!(record.state, RecordState::Running, "{name}");
        assert_eq!(record.attempt, 2, "{name}");
        assert_eq!(record.started_at, Some(time(20)), "{name}");
        assert_eq!(record.replica.as_deref(), Some("two"), "{name}");
        let b = store.get("b").unwrap().unwrap();
        assert_eq!((b.state, b.attempt), (RecordState::Queued, 1), "{name}");
    };
    each_store(
        |name, store| {
            store.insert(&new_job("a", 0)).unwrap();
            assert_eq!(
                store.start_attempt("a", "one", time(10)).unwrap(),
                1,
                "{name}"
            );
            assert_eq!(
                store.start_attempt("a", "two", time(20)).unwrap(),
                2,
                "{name}"
            );
            store.insert(&new_job("b", 1)).unwrap();
            store.start_attempt("b", "one", time(30)).unwrap();
            store.requeue("b").unwrap();
            assert!(
                matches!(
                    store.start_attempt("x", "one", time(0)),
                    Err(StoreError::Unknown(_))
                ),
                "{name}"
            );
            check(name, store);
        },
        check,
    );
}

#[test]
fn a_job_recorded_while_running_keeps_its_attempt() {
    each_store(
        |name, store| {
            let mut job = new_job("a", 0);
            job.running = Some((1, time(5), "one".into()));
            store.insert(&job).unwrap();
            let record = store.get("a").unwrap().unwrap();
            assert_eq!(record.state, RecordState::Running, "{name}");
            assert_eq!(record.attempt, 1, "{name}");
            assert_eq!(record.started_at, Some(time(5)), "{name}");
            assert_eq!(
                store.start_attempt("a", "one", time(9)).unwrap(),
                2,
                "{name}"
            );
        },
        |_, _| {},
    );
}

#[test]
fn a_finished_job_keeps_its_result_or_problem_and_drops_its_input() {
    let problem = Problem::new(
        StatusCode::UNPROCESSABLE_ENTITY,
        "empty-mesh",
        "Empty mesh",
        "the mesh has no faces",
    )
    .with("line", 3)
    .retry_after(7);
    // A small result (SQLite keeps it in the row) and a large one (in a file).
    let result: Vec<u8> = (0..200_000u32).map(|i| (i % 251) as u8).collect();
    let large_len = super::sqlite::INLINE_RESULT_BYTES + 1;
    let large: Vec<u8> = (0..large_len).map(|i| (i % 253) as u8).collect();
    let check = |name: &str, store: &dyn JobStore| {
        let a = store.get("a").unwrap().unwrap();
        assert_eq!(
            a.state,
            RecordState::Finished(succeeded(40, 200_000)),
            "{name}"
        );
        assert!(store.input("a").unwrap().is_none(), "{name}");
        let body = store.result("a").unwrap().expect(name);
        assert!(read_all(body) == result, "{name}: the stored bytes");
        let d = store.get("d").unwrap().unwrap();
        let finished = succeeded(42, large_len as u64);
        assert_eq!(d.state, RecordState::Finished(finished), "{name}");
        let body = store.result("d").unwrap().expect(name);
        assert!(read_all(body) == large, "{name}: the large result's bytes");
        let b = store.get("b").unwrap().unwrap();
        let RecordState::Finished(f) = b.state else {
            panic!("{name}: {b:?}")
        };
        assert_eq!(f.status, JobStatus::Failed, "{name}");
        assert_eq!(f.error.as_ref(), Some(&problem), "{name}");
        assert!(store.result("b").unwrap().is_none(), "{name}");
        let c = store.get("c").unwrap().unwrap();
        assert!(
            matches!(
                c.state,
                RecordState::Finished(Finished {
                    status: JobStatus::Cancelled,
                    ..
                })
            ),
            "{name}"
        );
    };
    each_store(
        |name, store| {
            for (id, created) in [("a", 0), ("b", 1), ("c", 2), ("d", 3)] {
                store.insert(&new_job(id, created)).unwrap();
            }
            store.start_attempt("a", "one", time(10)).unwrap();
            store
                .finish("a", &succeeded(40, 200_000), Some(&result))
                .unwrap();
            let finished = succeeded(42, large_len as u64);
            store.finish("d", &finished, Some(&large)).unwrap();
            let failed = Finished {
                status: JobStatus::Failed,
                at: time(41),
                error: Some(problem.clone()),
                result: None,
                output_bytes: 0,
            };
            store.finish("b", &failed, None).unwrap();
            let cancelled = Finished {
                status: JobStatus::Cancelled,
                error: None,
                ..failed
            };
            store.finish("c", &cancelled, None).unwrap();
            check(name, store);
        },
        check,
    );
}

#[test]
fn an_expired_job_keeps_only_its_reason_and_a_removed_one_is_gone() {
    let check = |name: &str, store: &dyn JobStore| {
        let a = store.get("a").unwrap().unwrap();
        assert_eq!(
            a.state,
            RecordState::Expired {
                reason: ExpiryReason::MemoryBudget,
                at: time(50)
            },
            "{name}"
        );
        assert!(store.result("a").unwrap().is_none(), "{name}");
        assert!(store.get("b").unwrap().is_none(), "{name}");
        assert!(store.result("b").unwrap().is_none(), "{name}");
        let ids: Vec<String> = store.all().unwrap().into_iter().map(|r| r.id).collect();
        assert_eq!(ids, ["a", "c"], "{name}");
    };
    each_store(
        |name, store| {
            for (id, created) in [("c", 3), ("a", 0), ("b", 1)] {
                store.insert(&new_job(id, created)).unwrap();
            }
            for id in ["a", "b"] {
                store.finish(id, &succeeded(40, 3), Some(b"abc")).unwrap();
            }
            store
                .expire("a", ExpiryReason::MemoryBudget, time(50))
                .unwrap();
            store.remove("b").unwrap();
            check(name, store);
        },
        check,
    );
}

#[test]
fn problems_survive_their_json() {
    let problem = Problem::new(
        StatusCode::PAYLOAD_TOO_LARGE,
        "job-timeout",
        "Job timeout",
        "x",
    )
    .with("limit_s", 900);
    assert_eq!(problem_from_json(&problem_to_json(&problem)), Some(problem));
    assert_eq!(problem_from_json("{}"), None);
}

/// Data directories written by schema version 1 (every result in a file, no `result_bytes`)
/// and version 2 (every blob as it came, no `zstd` flags) open with this build: they are
/// migrated, and their inputs and results are still served.
#[test]
fn older_data_directories_are_migrated() {
    for old in [1, 2] {
        let dir = TempDir::new();
        let result = b"a result of the old schema".to_vec();
        let input = b"v 0.5 0.25 1\n".repeat(1000);
        {
            let store = SqliteStore::open(&dir.0).unwrap();
            store.insert(&new_job("old", 0)).unwrap();
            store.start_attempt("old", "one", time(1)).unwrap();
            let len = result.len() as u64;
            store
                .finish("old", &succeeded(2, len), Some(&result))
                .unwrap();
            store.insert(&new_job("queued", 1)).unwrap();
        }
        {
            // What the old version left: blobs as they came, no flags; in version 1 the
            // result in a file and no `result_bytes`.
            let connection = rusqlite::Connection::open(dir.0.join("jobs.sqlite3")).unwrap();
            connection
                .execute("UPDATE jobs SET input = ?1 WHERE id = 'queued'", [&input])
                .unwrap();
            connection
                .execute(
                    "UPDATE jobs SET result_bytes = ?1 WHERE id = 'old'",
                    [&result],
                )
                .unwrap();
            connection
                .execute_batch(
                    "ALTER TABLE jobs DROP COLUMN input_zstd; \
                     ALTER TABLE jobs DROP COLUMN result_zstd;",
                )
                .unwrap();
            if old == 1 {
                std::fs::write(dir.0.join("results").join("old"), &result).unwrap();
                connection
                    .execute_batch("ALTER TABLE jobs DROP COLUMN result_bytes;")
                    .unwrap();
            }
            connection.pragma_update(None, "user_version", old).unwrap();
        }
        let store = SqliteStore::open(&dir.0).unwrap();
        let body = store.result("old").unwrap().expect("the old result");
        assert_eq!(read_all(body), result, "version {old}");
        let queued = store.input("queued").unwrap().expect("the old input");
        assert!(queued.body[..] == input[..], "version {old}: the input");
        store.insert(&new_job("new", 3)).unwrap();
        store.finish("new", &succeeded(4, 3), Some(b"new")).unwrap();
        assert_eq!(read_all(store.result("new").unwrap().unwrap()), b"new");
        let version: i64 = rusqlite::Connection::open(dir.0.join("jobs.sqlite3"))
            .unwrap()
            .pragma_query_value(None, "user_version", |r| r.get(0))
            .unwrap();
        assert_eq!(version, 3, "version {old}");
    }
}

/// Inputs and inline results are stored packed (zstd) when that is smaller, and come back
/// as they were given.
#[test]
fn sqlite_packs_compressible_inputs_and_results() {
    let dir = TempDir::new();
    let store = SqliteStore::open(&dir.0).unwrap();
    let text = b"v 0.5 0.25 1\n".repeat(10_000);
    let noise = super::packing::tests::noise(50_000);
    for (id, bytes) in [("text", &text), ("noise", &noise)] {
        let mut job = new_job(id, 0);
        job.input.body = Bytes::from(bytes.clone());
        store.insert(&job).unwrap();
        assert!(
            store.input(id).unwrap().unwrap().body[..] == bytes[..],
            "{id}: input"
        );
    }
    for (id, bytes) in [("text", &text), ("noise", &noise)] {
        let len = bytes.len() as u64;
        store.finish(id, &succeeded(1, len), Some(bytes)).unwrap();
        assert!(
            read_all(store.result(id).unwrap().unwrap()) == bytes[..],
            "{id}: result"
        );
    }
    store.insert(&new_job("queued", 1)).unwrap();
    let mut queued = new_job("queued-text", 1);
    queued.input.body = Bytes::from(text.clone());
    store.insert(&queued).unwrap();
    let connection = rusqlite::Connection::open(dir.0.join("jobs.sqlite3")).unwrap();
    let stored = |sql: &str| -> (i64, bool) {
        connection
            .query_row(sql, [], |r| Ok((r.get(0)?, r.get(1)?)))
            .unwrap()
    };
    let (len, zstd) = stored("SELECT length(input), input_zstd FROM jobs WHERE id = 'queued-text'");
    assert!(
        zstd && (len as usize) * 10 < text.len(),
        "packed input: {len} bytes"
    );
    let (len, zstd) =
        stored("SELECT length(result_bytes), result_zstd FROM jobs WHERE id = 'text'");
    assert!(
        zstd && (len as usize) * 10 < text.len(),
        "packed result: {len} bytes"
    );
    let (len, zstd) =
        stored("SELECT length(result_bytes), result_zstd FROM jobs WHERE id = 'noise'");
    assert!(
        !zstd && len as usize == noise.len(),
        "raw result: {len} bytes"
    );
}

/// A new data directory's database has 32 KiB pages; one an older version made (4 KiB)
/// keeps its own and still works.
#[test]
fn a_new_database_has_32_kib_pages_and_an_old_one_keeps_its_own() {
    let page_size = |dir: &TempDir| -> i64 {
        rusqlite::Connection::open(dir.0.join("jobs.sqlite3"))
            .unwrap()
            .pragma_query_value(None, "page_size", |r| r.get(0))
            .unwrap()
    };
    let new = TempDir::new();
    drop(SqliteStore::open(&new.0).unwrap());
    assert_eq!(page_size(&new), 32 * 1024);
    let old = TempDir::new();
    {
        let connection = rusqlite::Connection::open(old.0.join("jobs.sqlite3")).unwrap();
        connection
            .execute_batch("PRAGMA page_size = 4096; CREATE TABLE before (x);")
            .unwrap();
    }
    let store = SqliteStore::open(&old.0).unwrap();
    store.insert(&new_job("a", 0)).unwrap();
    store.finish("a", &succeeded(1, 1), Some(b"r")).unwrap();
    assert_eq!(read_all(store.result("a").unwrap().unwrap()), b"r");
    drop(store);
    assert_eq!(page_size(&old), 4096);
}

/// A data directory of a newer schema is refused with a message, not misread.
#[test]
fn a_newer_data_directory_is_refused() {
    let dir = TempDir::new();
    drop(SqliteStore::open(&dir.0).unwrap());
    rusqlite::Connection::open(dir.0.join("jobs.sqlite3"))
        .unwrap()
        .execute_batch("PRAGMA user_version = 99;")
        .unwrap();
    let Err(error) = SqliteStore::open(&dir.0) else {
        panic!("a schema from the future was opened");
    };
    assert!(error.to_string().contains("version 99"), "{error}");
}

#[test]
fn inputs_and_results_of_several_chunks_come_back_whole() {
    // Over two PostgreSQL chunks (1 MiB each), the last one partial.
    let len = (5 << 20) / 2 + 17;
    let bytes: Vec<u8> = (0..len as u32).map(|i| (i % 253) as u8).collect();
    let check = |name: &str, store: &dyn JobStore| {
        let body = store.result("a").unwrap().expect(name);
        assert!(read_all(body) == bytes, "{name}: the stored result");
        let input = store.input("b").unwrap().expect(name);
        assert!(input.body[..] == bytes[..], "{name}: the stored input");
    };
    each_store(
        |name, store| {
            let mut a = new_job("a", 0);
            a.input.body = Bytes::from(bytes.clone());
            store.insert(&a).unwrap();
            let mut b = new_job("b", 1);
            b.input.body = Bytes::from(bytes.clone());
            store.insert(&b).unwrap();
            store
                .finish("a", &succeeded(40, len as u64), Some(&bytes))
                .unwrap();
            check(name, store);
        },
        check,
    );
}

#[test]
fn a_postgres_schema_is_migrated_once_and_a_newer_one_is_refused() {
    let url = test_postgres::fresh_database_url();
    drop(PgStore::connect(&url).unwrap());
    // A second start finds the schema current and keeps the records.
    let store = PgStore::connect(&url).unwrap();
    store.insert(&new_job("a", 0)).unwrap();
    drop(store);
    let store = PgStore::connect(&url).unwrap();
    assert!(store.get("a").unwrap().is_some());
    drop(store);
    let mut client = ::postgres::Client::connect(&url, ::postgres::NoTls).unwrap();
    client
        .execute("INSERT INTO schema_version (version) VALUES (1000)", &[])
        .unwrap();
    drop(client);
    let refused = PgStore::connect(&url)
        .err()
        .expect("a newer schema is refused");
    assert!(
        refused.to_string().contains("newer than this binary"),
        "{refused}"
    );
}

/// A job's end that a rerun reproduces (succeeded, failed) is committed without waiting for
/// the disk, a cancellation is not; either way the end is read back at once and the SQLite
/// store's WAL is fsynced over it right after (the flusher thread), before the store closes.
#[test]
fn a_reproducible_end_is_flushed_after_its_commit_and_a_cancellation_before() {
    let end = |status| Finished {
        status,
        ..succeeded(1, 1)
    };
    assert!(end(JobStatus::Succeeded).reproducible());
    assert!(end(JobStatus::Failed).reproducible());
    assert!(!end(JobStatus::Cancelled).reproducible());
    let dir = TempDir::new();
    let store = SqliteStore::open(&dir.0).unwrap();
    store.insert(&new_job("a", 0)).unwrap();
    store.insert(&new_job("b", 0)).unwrap();
    let durable = store.group_commit.on_disk();
    store.finish("b", &end(JobStatus::Cancelled), None).unwrap();
    assert_eq!(
        store.group_commit.on_disk(),
        durable + 1,
        "a cancellation returns once its commit is on disk"
    );
    let finishing = std::time::Instant::now();
    store.finish("a", &succeeded(1, 1), Some(b"r")).unwrap();
    if finishing.elapsed() < super::group_commit::FLUSH_DELAY {
        assert_eq!(
            store.group_commit.on_disk(),
            durable + 1,
            "a succeeded end returns before its fsync"
        );
    }
    assert_eq!(read_all(store.result("a").unwrap().unwrap()), b"r");
    let asked_at = std::time::Instant::now();
    while store.group_commit.on_disk() < durable + 2 {
        assert!(
            asked_at.elapsed() < std::time::Duration::from_secs(30),
            "the succeeded job's end was never fsynced"
        );
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
}

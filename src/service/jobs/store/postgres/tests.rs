//! The shared queue of [`PgStore`] ([`SharedQueue`]): claims (small jobs first, never one row
//! twice), leases and their takeover, fencing by the attempt, cancellation requests, and the
//! notification of new work. Each case on a fresh database of the tests' server.

use std::sync::Arc;
use std::time::Duration;

use super::super::test_postgres::fresh_database_url;
use super::super::tests::{new_job, read_all, succeeded, time};
use super::*;
use crate::service::jobs::model::JobStatus;
use crate::service::jobs::store::{ClaimFilter, IdempotencyKey, Lease, RecordState};

/// Claims of every cost, for a worker that takes any job.
const ANY: ClaimFilter = ClaimFilter {
    small_cost: 1000,
    small_only: false,
};

/// A store on a fresh database whose claims are leased for `lease`.
fn store(lease: Duration) -> PgStore {
    PgStore::connect(&fresh_database_url())
        .unwrap()
        .with_lease(lease)
}

/// Records job `id`, created at `created` (seconds), of cost `cost`.
fn insert(store: &PgStore, id: &str, created: i64, cost: Option<u64>) {
    let job = NewJob {
        cost,
        idempotency: None,
        ..new_job(id, created)
    };
    store.insert(&job).unwrap();
}

/// The id and attempt of the next job `replica` claims, if any.
fn claim_next(store: &PgStore, replica: &str, filter: ClaimFilter) -> Option<(String, u32)> {
    let claimed = store.claim_next(replica, filter, time(100)).unwrap()?;
    assert_eq!(claimed.record.state, RecordState::Running);
    assert_eq!(claimed.record.replica.as_deref(), Some(replica));
    Some((claimed.record.id, claimed.record.attempt))
}

#[test]
fn claims_take_small_jobs_first_then_the_oldest_and_each_row_once() {
    let store = store(Duration::from_secs(30));
    insert(&store, "old-large", 0, Some(5000));
    insert(&store, "unknown", 1, None);
    insert(&store, "small", 2, Some(10));
    insert(&store, "newer-large", 3, Some(5000));
    let small_only = ClaimFilter {
        small_only: true,
        ..ANY
    };
    assert_eq!(
        claim_next(&store, "a", small_only),
        Some(("small".into(), 1))
    );
    assert_eq!(
        claim_next(&store, "a", small_only),
        None,
        "no other small job"
    );
    // Of the large (and unknown-cost) jobs, the oldest first; a claimed job is not claimed again.
    assert_eq!(claim_next(&store, "b", ANY), Some(("old-large".into(), 1)));
    assert_eq!(claim_next(&store, "a", ANY), Some(("unknown".into(), 1)));
    assert_eq!(
        claim_next(&store, "b", ANY),
        Some(("newer-large".into(), 1))
    );
    assert_eq!(claim_next(&store, "a", ANY), None);
    assert_eq!(store.queue_depth().unwrap(), 0);
    // A job claimed by id is claimed once too.
    insert(&store, "by-id", 4, None);
    assert_eq!(store.queue_depth().unwrap(), 1);
    assert!(store.claim("by-id", "a", time(5)).unwrap().is_some());
    assert!(store.claim("by-id", "b", time(5)).unwrap().is_none());
}

#[test]
fn concurrent_claims_never_share_a_job() {
    let store = Arc::new(store(Duration::from_secs(30)));
    for i in 0..40 {
        insert(&store, &format!("job-{i:02}"), i, Some(10));
    }
    let claimers: Vec<_> = (0..4)
        .map(|n| {
            let store = store.clone();
            std::thread::spawn(move || {
                let mut mine = Vec::new();
                while let Some((id, _)) = claim_next(&store, &format!("r{n}"), ANY) {
                    mine.push(id);
                }
                mine
            })
        })
        .collect();
    let mut all: Vec<String> = claimers
        .into_iter()
        .flat_map(|c| c.join().unwrap())
        .collect();
    all.sort();
    let expected: Vec<String> = (0..40).map(|i| format!("job-{i:02}")).collect();
    assert_eq!(all, expected, "every job claimed exactly once");
}

#[test]
fn an_expired_lease_is_taken_over_and_the_stale_attempt_is_fenced_off() {
    let store = store(Duration::from_secs(1));
    insert(&store, "a", 0, None);
    assert_eq!(claim_next(&store, "r1", ANY), Some(("a".into(), 1)));
    assert_eq!(
        store.renew("a", 1, 0.25).unwrap(),
        Lease::Held {
            cancel_requested: false
        }
    );
    assert_eq!(
        store.lookup("a").unwrap().unwrap().1,
        0.25,
        "progress stored"
    );
    assert_eq!(claim_next(&store, "r2", ANY), None, "the lease holds");
    std::thread::sleep(Duration::from_millis(1500));
    let claimed = store.claim_next("r2", ANY, time(1)).unwrap().unwrap();
    assert!(claimed.takeover, "taken over from an expired lease");
    assert_eq!(
        (claimed.record.id.as_str(), claimed.record.attempt),
        ("a", 2)
    );
    // The first attempt comes back: its renewal is refused, its result dropped.
    assert_eq!(store.renew("a", 1, 0.5).unwrap(), Lease::Lost);
    assert!(
        !store
            .finish_attempt("a", 1, &succeeded(2, 3), Some(b"old"))
            .unwrap()
    );
    assert!(
        store
            .finish_attempt("a", 2, &succeeded(3, 3), Some(b"new"))
            .unwrap()
    );
    assert!(
        !store
            .finish_attempt("a", 2, &succeeded(4, 3), Some(b"bad"))
            .unwrap()
    );
    assert_eq!(read_all(store.result("a").unwrap().unwrap()), b"new");
    let (record, _) = store.lookup("a").unwrap().unwrap();
    assert_eq!((record.attempt, record.replica.as_deref()), (2, Some("r2")));
    assert_eq!(record.state, RecordState::Finished(succeeded(3, 3)));
    assert_eq!(store.renew("a", 2, 1.0).unwrap(), Lease::Lost, "finished");
}

/// `synchronous_commit` as the transaction in which `statement` (with `params`) ran sees it
/// before its commit, and as the connection sees it after.
fn synchronous_commit_around(
    client: &mut postgres::Client,
    statement: &str,
    params: &[&(dyn postgres::types::ToSql + Sync)],
) -> (String, String) {
    let mut transaction = client.transaction().unwrap();
    let changed = transaction.execute(statement, params).unwrap();
    assert_eq!(changed, 1, "the statement changed its row: {statement}");
    let during: String = transaction
        .query_one("SHOW synchronous_commit", &[])
        .unwrap()
        .get(0);
    transaction.commit().unwrap();
    let after: String = client
        .query_one("SHOW synchronous_commit", &[])
        .unwrap()
        .get(0);
    (during, after)
}

#[test]
fn claims_and_renewals_commit_without_waiting_for_the_wal_flush() {
    let url = fresh_database_url();
    let store = PgStore::connect(&url).unwrap();
    insert(&store, "a", 0, None);
    let mut client = postgres::Client::connect(&url, postgres::NoTls).unwrap();
    // The server's own default, whatever the tests' server runs with.
    client.batch_execute("SET synchronous_commit = on").unwrap();
    let claim = queue::claim_statement("id = $4", "created_ns");
    let at = nanos(time(100));
    let lease_s = 30.0_f64;
    assert_eq!(
        synchronous_commit_around(&mut client, &claim, &[&"r1", &lease_s, &at, &"a"]),
        ("off".to_string(), "on".to_string()),
        "a claim's transaction commits asynchronously, and only that transaction"
    );
    let (attempt, progress) = (1_i64, 0.5_f64);
    assert_eq!(
        synchronous_commit_around(
            &mut client,
            &queue::renew_statement(),
            &[&"a", &attempt, &lease_s, &progress]
        ),
        ("off".to_string(), "on".to_string()),
        "so does a renewal's"
    );
    // The claim and the renewal above are the store's: the job runs in attempt 1.
    let (record, stored_progress) = store.lookup("a").unwrap().unwrap();
    assert_eq!((record.attempt, record.replica.as_deref()), (1, Some("r1")));
    assert_eq!(stored_progress, 0.5);
}

#[test]
fn a_restarted_replica_releases_its_jobs_and_a_stopped_one_is_requeued() {
    let store = store(Duration::from_secs(30));
    insert(&store, "a", 0, None);
    insert(&store, "b", 1, None);
    assert_eq!(claim_next(&store, "r1", ANY), Some(("a".into(), 1)));
    assert_eq!(claim_next(&store, "r2", ANY), Some(("b".into(), 1)));
    store.release_replica("r1").unwrap();
    let claimed = store.claim_next("r1", ANY, time(2)).unwrap().unwrap();
    assert!(claimed.takeover);
    assert_eq!(
        (claimed.record.id.as_str(), claimed.record.attempt),
        ("a", 2)
    );
    // A requeue by a stale attempt changes nothing; by the current one, the job is queued.
    store.requeue_attempt("b", 7).unwrap();
    assert_eq!(claim_next(&store, "r3", ANY), None);
    store.requeue_attempt("b", 1).unwrap();
    let claimed = store.claim_next("r3", ANY, time(3)).unwrap().unwrap();
    assert!(!claimed.takeover, "a requeued job is not a takeover");
    assert_eq!(
        (claimed.record.id.as_str(), claimed.record.attempt),
        ("b", 2)
    );
}

#[test]
fn a_cancellation_ends_a_queued_job_and_flags_a_running_one() {
    let store = store(Duration::from_secs(30));
    insert(&store, "queued", 0, None);
    insert(&store, "running", 1, None);
    assert!(store.claim("running", "r1", time(2)).unwrap().is_some());
    store.request_cancel("queued", time(3)).unwrap();
    store.request_cancel("running", time(3)).unwrap();
    let (record, _) = store.lookup("queued").unwrap().unwrap();
    let RecordState::Finished(finished) = record.state else {
        panic!("{:?}", record.state);
    };
    assert_eq!(
        (finished.status, finished.at),
        (JobStatus::Cancelled, time(3))
    );
    assert_eq!(
        claim_next(&store, "r2", ANY),
        None,
        "a cancelled job is not claimed"
    );
    assert_eq!(
        store.renew("running", 1, 0.5).unwrap(),
        Lease::Held {
            cancel_requested: true
        }
    );
    // A finished job's cancellation changes nothing.
    store.request_cancel("running", time(4)).unwrap();
    assert!(
        store
            .finish_attempt("running", 1, &succeeded(5, 1), Some(b"x"))
            .unwrap()
    );
    store.request_cancel("running", time(6)).unwrap();
    let (record, _) = store.lookup("running").unwrap().unwrap();
    assert_eq!(record.state, RecordState::Finished(succeeded(5, 1)));
}

#[test]
fn new_work_is_announced_to_listeners() {
    let store = store(Duration::from_secs(30));
    let wake = Arc::new(tokio::sync::Notify::new());
    store.listen(Arc::downgrade(&wake));
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .build()
        .unwrap();
    // The listener connects on its own thread: insert until one notification arrives. The
    // store's calls block, so they run outside the runtime, between its waits.
    for i in 0..100 {
        let mut notified = std::pin::pin!(wake.notified());
        notified.as_mut().enable();
        insert(&store, &format!("job-{i}"), i, None);
        let arrived = runtime
            .block_on(async { tokio::time::timeout(Duration::from_millis(200), notified).await });
        if arrived.is_ok() {
            return;
        }
    }
    panic!("no notification of new work arrived");
}

#[test]
fn a_sweep_expires_old_finished_jobs_and_forgets_old_tombstones() {
    let store = store(Duration::from_secs(30));
    for (id, created) in [("old", 0), ("new", 1), ("queued", 2), ("tombstone", 3)] {
        insert(&store, id, created, None);
    }
    store
        .finish("old", &succeeded(10, 3), Some(b"old"))
        .unwrap();
    store
        .finish("new", &succeeded(30, 3), Some(b"new"))
        .unwrap();
    store
        .finish("tombstone", &succeeded(5, 1), Some(b"t"))
        .unwrap();
    store
        .expire("tombstone", ExpiryReason::Retention, time(6))
        .unwrap();
    assert_eq!(store.sweep(time(20), time(8), time(40)).unwrap(), 1);
    let (record, _) = store.lookup("old").unwrap().unwrap();
    assert_eq!(
        record.state,
        RecordState::Expired {
            reason: ExpiryReason::Retention,
            at: time(40)
        }
    );
    assert!(store.result("old").unwrap().is_none());
    assert_eq!(read_all(store.result("new").unwrap().unwrap()), b"new");
    assert_eq!(
        store.lookup("queued").unwrap().unwrap().0.state,
        RecordState::Queued
    );
    assert!(store.lookup("tombstone").unwrap().is_none(), "forgotten");
    // Idempotent: a second sweep (another replica's) changes nothing.
    assert_eq!(store.sweep(time(20), time(8), time(41)).unwrap(), 0);
}

#[test]
fn a_key_names_one_job_until_it_expires_and_a_second_insert_is_key_taken() {
    let store = store(Duration::from_secs(30));
    let first = new_job("first", 0);
    let key = first.idempotency.clone().unwrap();
    assert_eq!(store.job_with_key(&key.key).unwrap(), None);
    store.insert(&first).unwrap();
    assert_eq!(
        store.job_with_key(&key.key).unwrap(),
        Some(("first".to_string(), key.fingerprint.clone()))
    );
    // Another request with the key (another replica's): refused as the key's, not kept.
    let other_key = IdempotencyKey {
        key: key.key.clone(),
        fingerprint: "1e".repeat(32),
    };
    let second = NewJob {
        idempotency: Some(other_key.clone()),
        ..new_job("second", 1)
    };
    let refused = store.insert(&second);
    assert!(matches!(refused, Err(StoreError::KeyTaken)), "{refused:?}");
    assert!(store.get("second").unwrap().is_none(), "nothing of it kept");
    // Other unique violations stay the database's errors (a second row with the same id).
    let same_id = NewJob {
        idempotency: None,
        ..new_job("first", 2)
    };
    let refused = store.insert(&same_id);
    assert!(
        matches!(refused, Err(StoreError::Postgres(_))),
        "{refused:?}"
    );
    // The key goes with its job's expiry (a sweep's or a replica's): then it is free again.
    store
        .finish("first", &succeeded(10, 1), Some(b"r"))
        .unwrap();
    assert_eq!(store.sweep(time(20), time(0), time(30)).unwrap(), 1);
    assert_eq!(store.job_with_key(&key.key).unwrap(), None);
    store.insert(&second).unwrap();
    assert_eq!(
        store.job_with_key(&key.key).unwrap(),
        Some(("second".to_string(), other_key.fingerprint))
    );
}

#[test]
fn concurrent_inserts_of_one_new_key_record_one_job() {
    let store = Arc::new(store(Duration::from_secs(30)));
    let inserts: Vec<_> = (0..4)
        .map(|i| {
            let store = store.clone();
            std::thread::spawn(move || {
                let job = NewJob {
                    idempotency: Some(IdempotencyKey {
                        key: "shared-key".into(),
                        fingerprint: format!("{i:064}"),
                    }),
                    ..new_job(&format!("job-{i}"), i)
                };
                store.insert(&job)
            })
        })
        .collect();
    let outcomes: Vec<_> = inserts.into_iter().map(|t| t.join().unwrap()).collect();
    let recorded = outcomes.iter().filter(|o| o.is_ok()).count();
    assert_eq!(recorded, 1, "{outcomes:?}");
    for outcome in &outcomes {
        assert!(
            matches!(outcome, Ok(()) | Err(StoreError::KeyTaken)),
            "{outcome:?}"
        );
    }
    let (id, _) = store.job_with_key("shared-key").unwrap().unwrap();
    assert!(outcomes[id["job-".len()..].parse::<usize>().unwrap()].is_ok());
}

/// Job `id` as a small upload: no resources, one chunk, so one statement records it.
fn small_job(id: &str) -> NewJob {
    let mut job = new_job(id, 0);
    job.input.resources = Arc::new(Default::default());
    job
}

/// The WAL position a query on `client` reads: `pg_current_wal_insert_lsn()` or
/// `pg_current_wal_flush_lsn()`, in bytes.
fn wal_position(client: &mut postgres::Client, function: &str) -> i64 {
    client
        .query_one(&format!("SELECT ({function}() - '0/0')::int8"), &[])
        .unwrap()
        .get(0)
}

#[test]
fn a_small_record_is_committed_before_its_flush_and_wait_recorded_flushes_it() {
    let url = fresh_database_url();
    let mut client = postgres::Client::connect(&url, postgres::NoTls).unwrap();
    // The tests' server commits asynchronously (test_postgres.rs); the store's sessions on
    // this database commit as a production server's do.
    client
        .batch_execute(
            "DO $$ BEGIN EXECUTE format('ALTER DATABASE %I SET synchronous_commit = on', \
             current_database()); END $$",
        )
        .unwrap();
    let store = PgStore::connect(&url).unwrap();
    assert!(
        store.flush_by_message,
        "the tests' role may emit the flush message"
    );
    let ticket = store.insert_committed(&small_job("a")).unwrap();
    assert!(matches!(ticket, RecordTicket::WalFlush), "{ticket:?}");
    // Committed: another connection sees it, before any flush was asked for.
    let state: String = client
        .query_one("SELECT state FROM jobs WHERE id = 'a'", &[])
        .unwrap()
        .get(0);
    assert_eq!(state, "queued");
    let committed_to = wal_position(&mut client, "pg_current_wal_insert_lsn");
    store.wait_recorded(ticket).unwrap();
    let flushed_to = wal_position(&mut client, "pg_current_wal_flush_lsn");
    assert!(
        flushed_to >= committed_to,
        "the WAL is on disk through the record's commit: flushed to {flushed_to}, \
         the record ends before {committed_to}"
    );
    // A job with resources takes a transaction, which commits durably as `insert` does.
    let ticket = store.insert_committed(&new_job("b", 1)).unwrap();
    assert!(matches!(ticket, RecordTicket::OnDisk), "{ticket:?}");
    assert!(store.get("b").unwrap().is_some());
}

#[test]
fn a_role_that_may_not_emit_the_flush_message_records_durably_at_commit() {
    let url = fresh_database_url();
    let mut admin = postgres::Client::connect(&url, postgres::NoTls).unwrap();
    let role = format!("r_{}", uuid::Uuid::new_v4().simple());
    // Functions belong to their database: this revocation changes only this test's.
    admin
        .batch_execute(&format!(
            "CREATE ROLE {role} LOGIN; GRANT ALL ON SCHEMA public TO {role}; \
             REVOKE EXECUTE ON FUNCTION pg_logical_emit_message(boolean, text, text) FROM PUBLIC"
        ))
        .unwrap();
    let restricted = url.replacen("postgres://postgres@", &format!("postgres://{role}@"), 1);
    let store = PgStore::connect(&restricted).unwrap();
    assert!(!store.flush_by_message);
    let ticket = store.insert_committed(&small_job("a")).unwrap();
    assert!(matches!(ticket, RecordTicket::OnDisk), "{ticket:?}");
    store.wait_recorded(ticket).unwrap();
    assert_eq!(store.get("a").unwrap().unwrap().state, RecordState::Queued);
}

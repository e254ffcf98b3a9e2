//! [`Checkpointer`]: copies [`super::SqliteStore`]'s WAL into its database on a thread and a
//! connection of its own, so that the copy and its fsyncs do not hold the one connection that
//! every store call waits for.
//!
//! SQLite's automatic checkpoint runs inside the commit that crosses its threshold, under that
//! connection's lock: at four connections of 1k-vertex async jobs such a commit held the lock
//! 8 to 10 ms (the copy of 4 MiB and two fsyncs), every sixth job, two thirds of all the time
//! the lock was held (benches/README.md, job stores). Here the store's connection leaves the
//! WAL alone up to [`BACKSTOP_WAL_BYTES`], and after commits this thread
//!
//! 1. runs a PASSIVE checkpoint on its own connection: it copies what is committed while the
//!    writer goes on appending (WAL readers and a writer do not block a passive checkpoint);
//! 2. once the WAL holds [`RESTART_WAL_BYTES`] or more, runs one more under the writer's lock,
//!    which copies only what was appended during the first. Every frame is then in the
//!    database, and SQLite starts the WAL again from its beginning at the next commit, so the
//!    file stays near that size rather than growing with every job.
//!
//! The data's safety does not depend on it: a checkpoint fsyncs the WAL before it copies
//! and the database after (`synchronous=NORMAL` on this connection too), and a commit is in
//! the WAL, fsynced by [`super::group_commit`], whether or not it was copied yet. If this
//! thread fails or falls behind, the writer's own automatic checkpoint at
//! [`BACKSTOP_WAL_BYTES`] bounds the WAL as before.

use std::path::Path;
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use rusqlite::Connection;

use super::StoreError;

/// The WAL's size from which a pass also runs the short checkpoint under the writer's lock
/// that lets SQLite restart the WAL. The automatic threshold this store used before (4 MiB).
pub(super) const RESTART_WAL_BYTES: i64 = 4 << 20;

/// The WAL's size at which the writer's connection checkpoints it itself (SQLite's automatic
/// checkpoint): reached only if the checkpointer fails or falls behind.
pub(super) const BACKSTOP_WAL_BYTES: i64 = 64 << 20;

/// The pause after a pass before the next: passes then cover several commits each (a pass
/// that copies anything costs two fsyncs).
const PASS_INTERVAL: Duration = Duration::from_millis(10);

/// The store's checkpoint thread; stopped and joined on drop.
pub(super) struct Checkpointer {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

/// What the store's writers and the thread share.
struct Shared {
    state: Mutex<State>,
    wake: Condvar,
}

#[derive(Default)]
struct State {
    /// Commits since the thread's last pass began.
    commits: u64,
    stop: bool,
    /// Passes that ran the checkpoint under the writer's lock (read by the tests).
    restarts: u64,
}

impl Checkpointer {
    /// Opens a second connection to `database` and starts the thread. `writer` is the store's
    /// connection, locked for the short second checkpoint; `restart_frames` is
    /// [`RESTART_WAL_BYTES`] in the database's pages.
    pub(super) fn start(
        database: &Path,
        writer: Arc<Mutex<Connection>>,
        restart_frames: i64,
    ) -> Result<Self, StoreError> {
        let connection = Connection::open(database)?;
        connection.pragma_update(None, "synchronous", "NORMAL")?;
        connection.busy_timeout(Duration::from_secs(10))?;
        let shared = Arc::new(Shared {
            state: Mutex::new(State::default()),
            wake: Condvar::new(),
        });
        let thread = {
            let shared = shared.clone();
            std::thread::Builder::new()
                .name("beltrami-wal-checkpoint".into())
                .spawn(move || shared.run(&connection, &writer, restart_frames))?
        };
        Ok(Self {
            shared,
            thread: Some(thread),
        })
    }

    /// Tells the thread that a transaction committed (call after each commit).
    pub(super) fn committed(&self) {
        let mut state = self.shared.lock();
        state.commits += 1;
        if state.commits == 1 {
            self.shared.wake.notify_one();
        }
    }

    /// Passes so far that ran the checkpoint under the writer's lock.
    #[cfg(test)]
    pub(super) fn restarts(&self) -> u64 {
        self.shared.lock().restarts
    }
}

impl Drop for Checkpointer {
    /// Stops the thread after its pass in progress. What it leaves in the WAL the writer's
    /// close checkpoints (SQLite's last connection copies the WAL and removes it).
    fn drop(&mut self) {
        self.shared.lock().stop = true;
        self.shared.wake.notify_one();
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

impl Shared {
    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The thread: waits for commits, runs a pass, pauses [`PASS_INTERVAL`], until stopped.
    fn run(&self, connection: &Connection, writer: &Mutex<Connection>, restart_frames: i64) {
        loop {
            {
                let mut state = self.lock();
                while state.commits == 0 && !state.stop {
                    state = self.wake.wait(state).unwrap_or_else(|e| e.into_inner());
                }
                if state.stop {
                    return;
                }
                state.commits = 0;
            }
            match pass(connection, writer, restart_frames) {
                Ok(true) => self.lock().restarts += 1,
                Ok(false) => {}
                Err(e) => tracing::warn!(error = %e, "checkpointing the job store's WAL failed"),
            }
            let state = self.lock();
            let _ = self
                .wake
                .wait_timeout_while(state, PASS_INTERVAL, |state| !state.stop);
        }
    }
}

/// One pass (the module's doc): whether it ran the second checkpoint, under the writer's lock.
fn pass(
    connection: &Connection,
    writer: &Mutex<Connection>,
    restart_frames: i64,
) -> rusqlite::Result<bool> {
    if passive_checkpoint(connection)? < restart_frames {
        return Ok(false);
    }
    let _writer = writer.lock().unwrap_or_else(|e| e.into_inner());
    passive_checkpoint(connection)?;
    Ok(true)
}

/// Runs `PRAGMA wal_checkpoint(PASSIVE)` and returns the frames in the WAL it found.
fn passive_checkpoint(connection: &Connection) -> rusqlite::Result<i64> {
    // Its row: busy (1 if another checkpoint ran), the WAL's frames, the frames checkpointed.
    connection.query_row("PRAGMA wal_checkpoint(PASSIVE)", [], |row| row.get(1))
}

#[cfg(test)]
mod tests {
    use std::time::{Duration, Instant};

    use bytes::Bytes;

    use super::super::packing::tests::noise;
    use super::super::tests::{TempDir, new_job};
    use super::super::{JobStore, SqliteStore};
    use super::*;

    /// Each time the WAL passes RESTART_WAL_BYTES the thread copies it into the database
    /// under the writer's lock and the next commit starts it from its beginning: the WAL file
    /// stays near that size (five times as much written: without the restarts the file
    /// would hold it all), and every record is read back.
    #[test]
    fn the_wal_is_copied_off_the_writer_and_started_again_past_its_threshold() {
        let dir = TempDir::new();
        let store = SqliteStore::open(&dir.0).unwrap();
        const INPUT_BYTES: usize = 200_000;
        // Incompressible: stored as they are (the store packs what zstd shrinks).
        let input = Bytes::from(noise(INPUT_BYTES));
        // Each insert writes its input and two pages of 32 KiB: a round passes the threshold.
        let per_round = RESTART_WAL_BYTES as usize / INPUT_BYTES;
        let rounds = 5;
        for round in 0..rounds {
            for i in 0..per_round {
                let mut job = new_job(&format!("j{round}-{i}"), 0);
                job.input.body = input.clone();
                store.insert(&job).unwrap();
            }
            // The thread's pass may lag on a busy machine: wait for it, so that the bound
            // below does not depend on its timing.
            let began = Instant::now();
            while store.checkpointer.restarts() <= round as u64 {
                assert!(
                    began.elapsed() < Duration::from_secs(30),
                    "round {round}: no checkpoint under the writer's lock within 30 s"
                );
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        let wal_bytes = std::fs::metadata(dir.0.join("jobs.sqlite3-wal"))
            .unwrap()
            .len();
        assert!(
            wal_bytes < (RESTART_WAL_BYTES as u64) * 5 / 2,
            "the WAL grew to {wal_bytes} bytes: it was not started again"
        );
        for round in 0..rounds {
            for i in 0..per_round {
                let stored = store.input(&format!("j{round}-{i}")).unwrap();
                assert!(stored.expect("a job").body == input, "job j{round}-{i}");
            }
        }
    }
}

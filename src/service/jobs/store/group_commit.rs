//! Group commit for [`super::SqliteStore`]: its transactions commit with
//! `synchronous=NORMAL` (the commit's frames written to `jobs.sqlite3-wal`, not yet fsynced),
//! and a write that must be on disk before it returns then waits for one fsync of the WAL
//! that covers its commit ([`GroupCommit::wait_on_disk`]). Writers that commit while an fsync
//! runs share the next one, so jobs recorded or finished together cost one fsync, not one each.
//! A write that need not wait (a job's reproducible end, see [`super::Finished::reproducible`])
//! asks for that fsync without waiting for it ([`GroupCommit::flush_soon`]): a thread of the
//! store's runs it within [`FLUSH_DELAY`], off the caller's path, unless a durable write's
//! fsync covered it meanwhile (the next job's acceptance usually does: one device flush a job
//! instead of two).
//!
//! Why the promise of `synchronous=FULL` holds: in WAL mode a commit appends frames to the
//! WAL, and FULL fsyncs that file before the commit returns; NORMAL leaves the fsync to the
//! next checkpoint (which fsyncs the WAL before copying it into the database, and the
//! database after). Here the writer fsyncs the WAL itself after its commit and before it
//! returns, so a returned write is on disk as with FULL; only the fsync moved out of the
//! connection's lock. An fsync flushes the file, whichever descriptor it comes through.

use std::fs::File;
use std::io;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

/// How long a commit asked for with [`GroupCommit::flush_soon`] may wait for another writer's
/// fsync to cover it before the flusher runs one itself: the longest a power loss can forget
/// a committed job's end by, beyond the fsync's own time. A tenth of PostgreSQL's
/// `wal_writer_delay` default, which bounds the same window there.
pub(super) const FLUSH_DELAY: Duration = Duration::from_millis(20);

/// Counts a store's commits and fsyncs its WAL for the writers waiting on them.
pub(super) struct GroupCommit {
    log: Arc<CommitLog>,
    /// The thread that runs the fsyncs asked for by [`Self::flush_soon`]; joined on drop.
    flusher: Option<JoinHandle<()>>,
}

/// What the writers and the flusher thread share.
struct CommitLog {
    /// The database's write-ahead log (`jobs.sqlite3-wal`).
    wal: PathBuf,
    /// Commits made so far, counted in WAL order (under the connection's lock).
    committed: AtomicU64,
    /// Commits known to be on disk: every one up to this count. Held across an fsync, so the
    /// writers that come meanwhile wait for it and then find themselves covered or run the
    /// next one.
    on_disk: Mutex<u64>,
    /// The highest commit the flusher is asked to put on disk, and whether it is to stop.
    asked: Mutex<FlushAsked>,
    /// Wakes the flusher when `asked` changes.
    wake: Condvar,
    /// fsyncs run so far (by the writers and the flusher; read by the tests).
    fsyncs: AtomicU64,
}

#[derive(Default)]
struct FlushAsked {
    up_to: u64,
    stop: bool,
}

impl GroupCommit {
    pub(super) fn new(wal: PathBuf) -> io::Result<Self> {
        let log = Arc::new(CommitLog {
            wal,
            committed: AtomicU64::new(0),
            on_disk: Mutex::new(0),
            asked: Mutex::new(FlushAsked::default()),
            wake: Condvar::new(),
            fsyncs: AtomicU64::new(0),
        });
        let flusher = {
            let log = log.clone();
            std::thread::Builder::new()
                .name("beltrami-wal-flush".into())
                .spawn(move || log.flush_when_asked())?
        };
        Ok(Self {
            log,
            flusher: Some(flusher),
        })
    }

    /// Counts a commit that just returned (call it with the connection still locked, so the
    /// count follows the WAL's order) and returns its ticket for [`Self::wait_on_disk`].
    pub(super) fn count_commit(&self) -> u64 {
        self.log.committed.fetch_add(1, Ordering::SeqCst) + 1
    }

    /// Returns once commit `ticket` is on disk: at once if an fsync since covered it, else
    /// after an fsync of the WAL covering every commit counted so far.
    pub(super) fn wait_on_disk(&self, ticket: u64) -> io::Result<()> {
        self.log.wait_on_disk(ticket)
    }

    /// Asks for commit `ticket` to be put on disk and returns at once: within [`FLUSH_DELAY`]
    /// the flusher thread runs [`Self::wait_on_disk`] for it (and for every commit counted by
    /// then), which costs nothing when a durable write's fsync covered it meanwhile. An fsync
    /// that fails there is logged; the next durable write's own fsync then fails and reports it.
    pub(super) fn flush_soon(&self, ticket: u64) {
        let mut asked = self.log.lock_asked();
        asked.up_to = asked.up_to.max(ticket);
        self.log.wake.notify_one();
    }

    /// Commits known to be on disk (every one up to this count).
    #[cfg(test)]
    pub(super) fn on_disk(&self) -> u64 {
        *self.log.on_disk.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Drop for GroupCommit {
    /// Stops the flusher once it has run the fsync last asked for.
    fn drop(&mut self) {
        self.log.lock_asked().stop = true;
        self.log.wake.notify_one();
        if let Some(flusher) = self.flusher.take() {
            let _ = flusher.join();
        }
    }
}

impl CommitLog {
    fn lock_asked(&self) -> std::sync::MutexGuard<'_, FlushAsked> {
        self.asked.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn wait_on_disk(&self, ticket: u64) -> io::Result<()> {
        let mut on_disk = self.on_disk.lock().unwrap_or_else(|e| e.into_inner());
        if *on_disk >= ticket {
            return Ok(());
        }
        // Every commit counted has written its frames: this fsync covers them all.
        let covered = self.committed.load(Ordering::SeqCst);
        match File::open(&self.wal) {
            Ok(wal) => {
                self.fsyncs.fetch_add(1, Ordering::Relaxed);
                wal.sync_all()?
            }
            // No WAL: the last connection's close checkpointed it into the database, fsynced.
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
        *on_disk = covered;
        Ok(())
    }

    /// The flusher thread: waits to be asked, gives the durable writers [`FLUSH_DELAY`] to
    /// cover the asked commits, puts them on disk if they did not, until stopped with nothing
    /// left to flush (a stop flushes at once).
    fn flush_when_asked(&self) {
        let mut flushed = 0;
        loop {
            let up_to = {
                let mut asked = self.lock_asked();
                while asked.up_to <= flushed && !asked.stop {
                    asked = self.wake.wait(asked).unwrap_or_else(|e| e.into_inner());
                }
                if asked.up_to <= flushed {
                    return;
                }
                let (asked, _) = self
                    .wake
                    .wait_timeout_while(asked, FLUSH_DELAY, |asked| !asked.stop)
                    .unwrap_or_else(|e| e.into_inner());
                asked.up_to
            };
            if let Err(e) = self.wait_on_disk(up_to) {
                tracing::error!(error = %e, "fsyncing the job store's WAL failed");
            }
            flushed = up_to;
        }
    }
}

#[cfg(test)]
mod tests {
    use std::time::{Duration, Instant};

    use super::super::tests::TempDir;
    use super::*;

    #[test]
    fn a_flush_asked_for_puts_the_commit_on_disk_without_the_caller_waiting() {
        let dir = TempDir::new();
        let wal = dir.0.join("wal");
        std::fs::write(&wal, b"frames").unwrap();
        let commits = GroupCommit::new(wal).unwrap();
        let first = commits.count_commit();
        let second = commits.count_commit();
        assert_eq!(
            commits.on_disk(),
            0,
            "nothing flushed before it is asked for"
        );
        commits.flush_soon(first);
        let asked_at = Instant::now();
        while commits.on_disk() < first {
            assert!(
                asked_at.elapsed() < Duration::from_secs(30),
                "the flusher never put commit {first} on disk"
            );
            std::thread::sleep(Duration::from_millis(1));
        }
        // One fsync covers every commit counted before it ran.
        assert_eq!(commits.on_disk(), second);
        commits.wait_on_disk(second).unwrap();
        assert_eq!(commits.log.fsyncs.load(Ordering::Relaxed), 1);
        // A flush asked for waits FLUSH_DELAY for a durable write's fsync, which covers it:
        // no fsync of its own. (The flusher never runs before the delay is out, so the two
        // counts below hold whenever the next commit came sooner; on a machine so loaded that
        // it did not, only the end state is checked.)
        let third = commits.count_commit();
        let asked_at = Instant::now();
        commits.flush_soon(third);
        std::thread::sleep(FLUSH_DELAY / 4);
        let fourth = commits.count_commit();
        let within_the_delay = asked_at.elapsed() < FLUSH_DELAY;
        if within_the_delay {
            assert_eq!(
                commits.log.fsyncs.load(Ordering::Relaxed),
                1,
                "the flusher waits for the delay"
            );
        }
        commits.wait_on_disk(fourth).unwrap();
        std::thread::sleep(FLUSH_DELAY * 5);
        assert_eq!(commits.on_disk(), fourth);
        if within_the_delay {
            assert_eq!(
                commits.log.fsyncs.load(Ordering::Relaxed),
                2,
                "one fsync for both"
            );
        }
        // A flush asked for just before the store closes still runs.
        let fifth = commits.count_commit();
        commits.flush_soon(fifth);
        let log = commits.log.clone();
        drop(commits);
        assert_eq!(*log.on_disk.lock().unwrap(), fifth);
    }
}

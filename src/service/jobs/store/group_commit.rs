//! Group commit for [`super::SqliteStore`]: its transactions commit with
//! `synchronous=NORMAL` (the commit's frames written to `jobs.sqlite3-wal`, not yet fsynced),
//! and a write that must be on disk before it returns then waits for one fsync of the WAL
//! that covers its commit ([`GroupCommit::wait_on_disk`]). Writers that commit while an fsync
//! runs share the next one, so jobs recorded or finished together cost one fsync, not one each.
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
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

/// Counts a store's commits and fsyncs its WAL for the writers waiting on them.
pub(super) struct GroupCommit {
    /// The database's write-ahead log (`jobs.sqlite3-wal`).
    wal: PathBuf,
    /// Commits made so far, counted in WAL order (under the connection's lock).
    committed: AtomicU64,
    /// Commits known to be on disk: every one up to this count. Held across an fsync, so the
    /// writers that come meanwhile wait for it and then find themselves covered or run the
    /// next one.
    on_disk: Mutex<u64>,
}

impl GroupCommit {
    pub(super) fn new(wal: PathBuf) -> Self {
        Self {
            wal,
            committed: AtomicU64::new(0),
            on_disk: Mutex::new(0),
        }
    }

    /// Counts a commit that just returned (call it with the connection still locked, so the
    /// count follows the WAL's order) and returns its ticket for [`Self::wait_on_disk`].
    pub(super) fn count_commit(&self) -> u64 {
        self.committed.fetch_add(1, Ordering::SeqCst) + 1
    }

    /// Returns once commit `ticket` is on disk: at once if an fsync since covered it, else
    /// after an fsync of the WAL covering every commit counted so far.
    pub(super) fn wait_on_disk(&self, ticket: u64) -> io::Result<()> {
        let mut on_disk = self.on_disk.lock().unwrap_or_else(|e| e.into_inner());
        if *on_disk >= ticket {
            return Ok(());
        }
        // Every commit counted has written its frames: this fsync covers them all.
        let covered = self.committed.load(Ordering::SeqCst);
        match File::open(&self.wal) {
            Ok(wal) => wal.sync_all()?,
            // No WAL: the last connection's close checkpointed it into the database, fsynced.
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
        *on_disk = covered;
        Ok(())
    }
}

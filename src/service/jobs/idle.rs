//! Giving freed memory back to the operating system once the job system is idle.
//!
//! glibc's malloc keeps what a process frees in its arenas (one per thread that allocated, up
//! to eight per core) and hands back to the kernel only the free top of each heap: after a
//! burst of jobs, once their results expired, the process's RSS stayed near its peak although
//! its heap was mostly free (the load benchmark, benches/load.py). `malloc_trim(0)` releases
//! the free pages of every arena. The expiry task calls [`IdleTrim::after_tick`] on each of
//! its ticks; it trims when no job is queued or running and something may have been freed
//! since the last trim (jobs ran, or the results held changed: they expired).

/// What the expiry task remembers between its ticks to trim only when it may help.
#[derive(Debug, Default)]
pub(super) struct IdleTrim {
    /// Jobs were queued or running at a tick since the last trim.
    busy_since_trim: bool,
    /// The results' estimated bytes at the last trim.
    result_bytes_at_trim: usize,
}

impl IdleTrim {
    /// After an expiry tick: `idle` when no job is queued or running, `result_bytes` those of
    /// the results held now.
    pub(super) fn after_tick(&mut self, idle: bool, result_bytes: usize) {
        if !idle {
            self.busy_since_trim = true;
            return;
        }
        if self.busy_since_trim || result_bytes != self.result_bytes_at_trim {
            release_free_memory();
            self.busy_since_trim = false;
            self.result_bytes_at_trim = result_bytes;
        }
    }
}

/// Returns malloc's free pages to the kernel (glibc only; elsewhere nothing).
fn release_free_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim takes no pointer: it only gives the free pages of malloc's own
    // arenas back to the kernel, under each arena's lock.
    unsafe {
        libc::malloc_trim(0);
    }
}

//! The eviction policy of finished jobs, the same whichever store keeps them: a finished job
//! expires after the retention time (`--job-retention-s`), or earlier, oldest first, while the
//! finished results' estimated sizes exceed `--result-memory-bytes` (the newest is kept even if
//! it alone is over). An expired id keeps a tombstone with its [`ExpiryReason`] for the 410,
//! forgotten after a day; a recorded job's expiry is recorded in the store too.

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use time::OffsetDateTime;

use super::{Entry, ExpiryReason, JobManager};

impl JobManager {
    pub(super) fn finish_order(&self) -> std::sync::MutexGuard<'_, VecDeque<String>> {
        self.inner
            .with_output
            .lock()
            .unwrap_or_else(|e| e.into_inner())
    }

    /// Expires the oldest finished results while the total exceeds the budget (the newest one
    /// is kept even if it alone is over). O(1) per expired result: the results are kept in
    /// finish order (this used to sort every stored result on every finish once over budget).
    pub(super) fn enforce_budget(&self) {
        if self.inner.result_bytes.load(Ordering::Relaxed) <= self.inner.result_budget {
            return;
        }
        let mut registry = self.lock();
        let mut order = self.finish_order();
        while self.inner.result_bytes.load(Ordering::Relaxed) > self.inner.result_budget
            && order.len() > 1
        {
            let Some(id) = order.pop_front() else { break };
            if has_result(&registry, &id) {
                self.expire_entry(&mut registry, &id, ExpiryReason::MemoryBudget);
            }
        }
    }

    fn expire_entry(&self, registry: &mut HashMap<String, Entry>, id: &str, reason: ExpiryReason) {
        let tombstone = Entry::Expired(Instant::now(), reason);
        if let Some(Entry::Live(j)) = registry.insert(id.to_string(), tombstone) {
            self.inner
                .result_bytes
                .fetch_sub(j.output_bytes, Ordering::Relaxed);
            if let Some(key) = &j.idempotency {
                self.release_key(key, id);
            }
            if j.gate.is_recorded() {
                let id = id.to_string();
                let now = OffsetDateTime::now_utc();
                self.in_background(move |s| s.expire(&id, reason, now));
            }
        }
    }

    /// Expires finished jobs past retention; forgets tombstones after a day.
    pub(super) fn expire(&self) {
        let now = Instant::now();
        let retention = self.inner.retention;
        let mut registry = self.lock();
        let due: Vec<String> = registry
            .iter()
            .filter_map(|(id, e)| match e {
                Entry::Live(j) => j
                    .finished_instant
                    .filter(|t| now.duration_since(*t) >= retention)
                    .map(|_| id.clone()),
                Entry::Expired(..) => None,
            })
            .collect();
        for id in due {
            self.expire_entry(&mut registry, &id, ExpiryReason::Retention);
        }
        // Retention expires the oldest first: forget their ids at the front of the finish order.
        let mut order = self.finish_order();
        while order.front().is_some_and(|id| !has_result(&registry, id)) {
            order.pop_front();
        }
        drop(order);
        let forget = Duration::from_secs(86_400).max(retention);
        let forgotten: Vec<String> = registry
            .iter()
            .filter(|(_, e)| matches!(e, Entry::Expired(t, _) if now.duration_since(*t) > forget))
            .map(|(id, _)| id.clone())
            .collect();
        for id in forgotten {
            registry.remove(&id);
            if self.is_durable() {
                self.in_background(move |s| s.remove(&id));
            }
        }
    }
}

/// Whether `id` is a live job holding a result (in memory or in the store; not expired, not
/// forgotten).
fn has_result(registry: &HashMap<String, Entry>, id: &str) -> bool {
    matches!(registry.get(id), Some(Entry::Live(j)) if j.output.is_some() || j.stored_result.is_some())
}

//! The eviction policy of finished jobs, the same whichever store keeps them.
//!
//! - A result promised to a client (its job was recorded: answered 202, or its wait expired)
//!   expires after the retention time (`--job-retention-s`), never earlier: the memory budget
//!   does not evict it. While such results held only in memory reach `--result-memory-bytes`,
//!   new `respond-async` work is refused (`result-budget-full`, [`JobManager::reserve_result_budget`]).
//!   A promised job not yet finished counts too, by a reservation of its estimated peak bytes
//!   (its result is part of its peak) from its promise to its end, so that a burst of
//!   `respond-async` requests cannot promise more than the budget holds. Only a job whose
//!   wait expired is promised over the budget (its client is already waiting; refusing it
//!   then would throw its work away).
//!   With a durable store the result is on disk already: the budget may drop its engine result
//!   (and the stored bytes kept with it, counted with it) from memory, and it is then served
//!   from the store.
//! - A result answered 200 (nobody was promised it) is kept for `--sync-result-retention-s`
//!   (at most the retention time), for its answer's `Content-Location`, and such results are
//!   the first the budget evicts, oldest first (the newest is kept even if it alone is over).
//! - An expired id keeps a tombstone with its [`ExpiryReason`] for the 410, forgotten after a
//!   day; a recorded job's expiry is recorded in the store too.

use std::collections::{HashMap, VecDeque};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use time::OffsetDateTime;

use super::model::result_budget_full;
use super::{Entry, ExpiryReason, Job, JobManager};
use crate::pipeline::Output;
use crate::service::problem::Problem;

/// The results in memory the budget may evict or drop, each list in finish order (oldest
/// first), so that enforcing the budget is O(1) per result. Ids whose result is already gone
/// are skipped as they are met.
#[derive(Debug, Default)]
pub(super) struct Evictable {
    /// Results answered 200: evicted (410 `memory-budget`).
    unpromised: VecDeque<String>,
    /// Promised results a durable store has on disk: their engine results are dropped.
    on_disk: VecDeque<String>,
}

impl JobManager {
    fn evictable(&self) -> std::sync::MutexGuard<'_, Evictable> {
        self.inner
            .evictable
            .lock()
            .unwrap_or_else(|e| e.into_inner())
    }

    /// Keeps `output`, the result of finished job `j`, in memory, counted against the budget
    /// as its promise says (module docs). Called with the registry locked.
    pub(super) fn hold_result(&self, j: &mut Job, output: Arc<Output>) {
        let stored_bytes = j.stored_bytes.as_ref().map_or(0, |b| b.len());
        let bytes = output.estimated_bytes() + stored_bytes;
        j.output_bytes = bytes;
        j.output = Some(output);
        self.inner.result_bytes.fetch_add(bytes, Ordering::Relaxed);
        let mut evictable = self.evictable();
        if !j.gate.is_recorded() {
            evictable.unpromised.push_back(j.id.clone());
        } else if self.is_durable() && j.stored_result.is_some() {
            evictable.on_disk.push_back(j.id.clone());
        } else {
            j.promised_bytes = bytes;
            self.inner
                .promised_bytes
                .fetch_add(bytes, Ordering::Relaxed);
        }
    }

    /// Reserves `bytes` of the result budget for job `j`, promised when its wait expired, until
    /// its result is held or it ends otherwise (memory store only: a durable store keeps its
    /// results on disk). Over the budget too: the client is already waiting.
    pub(super) fn reserve_result(&self, j: &mut Job, bytes: usize) {
        if self.is_durable() || j.reserved_bytes != 0 {
            return;
        }
        j.reserved_bytes = bytes;
        self.inner
            .reserved_bytes
            .fetch_add(bytes, Ordering::Relaxed);
    }

    /// Gives back what job `j` reserved (its result is held now, or it will have none).
    pub(super) fn release_reservation(&self, j: &mut Job) {
        let bytes = std::mem::take(&mut j.reserved_bytes);
        self.inner
            .reserved_bytes
            .fetch_sub(bytes, Ordering::Relaxed);
    }

    /// Reserves `bytes` of the result budget for a new `respond-async` job, to be stored in
    /// its `reserved_bytes`: `Err(result-budget-full)` while the promised results that only
    /// memory holds and the reservations of promised jobs not yet finished fill the budget (a
    /// new promise could not be kept). Checked and reserved in one atomic step, so that
    /// concurrent requests cannot all pass the check. `Ok(0)` with a durable store.
    pub(super) fn reserve_result_budget(&self, bytes: usize) -> Result<usize, Problem> {
        if self.is_durable() {
            return Ok(0);
        }
        let budget = self.inner.result_budget;
        let reserved = self.inner.reserved_bytes.fetch_update(
            Ordering::AcqRel,
            Ordering::Acquire,
            |reserved| {
                let promised = self.inner.promised_bytes.load(Ordering::Acquire);
                (promised.saturating_add(reserved) < budget).then(|| reserved.saturating_add(bytes))
            },
        );
        if reserved.is_ok() {
            return Ok(bytes);
        }
        // Promised results leave only when their retention ends: retry within a minute.
        let retry_after_s = self.inner.retention.as_secs().clamp(1, 60);
        Err(result_budget_full(budget, retry_after_s))
    }

    fn over_budget(&self) -> bool {
        self.inner.result_bytes.load(Ordering::Relaxed) > self.inner.result_budget
    }

    /// While the results in memory exceed the budget: expires the oldest results answered 200
    /// (the newest is kept even if it alone is over), then drops the engine results of the
    /// oldest promised ones a durable store has on disk. Promised results only memory holds
    /// are never touched.
    pub(super) fn enforce_budget(&self) {
        if !self.over_budget() {
            return;
        }
        let mut registry = self.lock();
        let mut evictable = self.evictable();
        while self.over_budget() && evictable.unpromised.len() > 1 {
            let Some(id) = evictable.unpromised.pop_front() else {
                break;
            };
            if holds_output(&registry, &id) {
                self.expire_entry(&mut registry, &id, ExpiryReason::MemoryBudget);
            }
        }
        while self.over_budget() {
            let Some(id) = evictable.on_disk.pop_front() else {
                break;
            };
            if let Some(Entry::Live(j)) = registry.get_mut(&id)
                && j.output.take().is_some()
            {
                j.stored_bytes = None;
                self.inner
                    .result_bytes
                    .fetch_sub(j.output_bytes, Ordering::Relaxed);
                j.output_bytes = 0;
            }
        }
    }

    fn expire_entry(&self, registry: &mut HashMap<String, Entry>, id: &str, reason: ExpiryReason) {
        let tombstone = Entry::Expired(Instant::now(), reason);
        if let Some(Entry::Live(mut j)) = registry.insert(id.to_string(), tombstone) {
            self.release_reservation(&mut j);
            if j.output.is_some() {
                self.inner
                    .result_bytes
                    .fetch_sub(j.output_bytes, Ordering::Relaxed);
            }
            self.inner
                .promised_bytes
                .fetch_sub(j.promised_bytes, Ordering::Relaxed);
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

    /// How long finished job `j` is kept, and the reason it then expires for.
    fn kept_for(&self, j: &Job) -> (Duration, ExpiryReason) {
        let (retention, sync) = (self.inner.retention, self.inner.sync_retention);
        if j.gate.is_recorded() || sync >= retention {
            (retention, ExpiryReason::Retention)
        } else {
            (sync, ExpiryReason::SyncRetention)
        }
    }

    /// Expires finished jobs past their retention; forgets tombstones after a day.
    pub(super) fn expire(&self) {
        let now = Instant::now();
        let mut registry = self.lock();
        let due: Vec<(String, ExpiryReason)> = registry
            .iter()
            .filter_map(|(id, e)| match e {
                Entry::Live(j) => {
                    let (kept, reason) = self.kept_for(j);
                    j.finished_instant
                        .filter(|t| now.duration_since(*t) >= kept)
                        .map(|_| (id.clone(), reason))
                }
                Entry::Expired(..) => None,
            })
            .collect();
        for (id, reason) in due {
            self.expire_entry(&mut registry, &id, reason);
        }
        // Retention expires the oldest first: forget their ids at the front of the lists.
        let mut evictable = self.evictable();
        let Evictable {
            unpromised,
            on_disk,
        } = &mut *evictable;
        for list in [unpromised, on_disk] {
            while list.front().is_some_and(|id| !holds_output(&registry, id)) {
                list.pop_front();
            }
        }
        drop(evictable);
        let forget = Duration::from_secs(86_400).max(self.inner.retention);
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

/// Whether `id` is a live job holding its engine result in memory.
fn holds_output(registry: &HashMap<String, Entry>, id: &str) -> bool {
    matches!(registry.get(id), Some(Entry::Live(j)) if j.output.is_some())
}

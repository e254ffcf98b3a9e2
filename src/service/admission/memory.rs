//! The memory budget of `--max-memory-bytes` and its permits (the module above says how they
//! are used).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};

use axum::http::StatusCode;

use crate::service::problem::Problem;

/// Seconds a client refused for memory is asked to wait.
pub const MEMORY_RETRY_AFTER_S: u64 = 5;

/// Memory admitted to jobs, against the limit (bytes).
#[derive(Debug)]
pub struct MemoryBudget {
    limit: u64,
    admitted: AtomicU64,
}

/// Why a reservation was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// It fits the limit but not what is left now: 503, retry later.
    Busy {
        needed: u64,
        admitted: u64,
        limit: u64,
    },
    /// It is larger than the whole limit: 413.
    NeverFits { needed: u64, limit: u64 },
}

impl Refusal {
    /// The problem answered: 503 `memory-busy` (with `Retry-After`) or 413 `limit-exceeded`
    /// (`limit_name: max_memory_bytes`).
    pub fn problem(self) -> Problem {
        match self {
            Refusal::Busy {
                needed,
                admitted,
                limit,
            } => Problem::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "memory-busy",
                "Server memory busy",
                format!(
                    "the job needs an estimated {needed} bytes and {} of the {limit} bytes of \
                     --max-memory-bytes are free now; retry later",
                    limit.saturating_sub(admitted)
                ),
            )
            .with("needed_bytes", needed)
            .with("limit", limit)
            .retry_after(MEMORY_RETRY_AFTER_S),
            Refusal::NeverFits { needed, limit } => Problem::new(
                StatusCode::PAYLOAD_TOO_LARGE,
                "limit-exceeded",
                "Limit exceeded",
                format!(
                    "the job needs an estimated {needed} bytes, more than the server's whole \
                     memory limit of {limit} bytes (--max-memory-bytes); send a smaller input"
                ),
            )
            .with("limit", limit)
            .with("limit_name", "max_memory_bytes")
            .with("needed_bytes", needed),
        }
    }

    /// The `reason` label of `beltrami_refusals_total`.
    pub fn reason(self) -> &'static str {
        match self {
            Refusal::Busy { .. } => "memory-busy",
            Refusal::NeverFits { .. } => "memory-limit",
        }
    }
}

impl MemoryBudget {
    pub fn new(limit: u64) -> Arc<Self> {
        metrics::gauge!("beltrami_memory_limit_bytes").set(limit as f64);
        Arc::new(Self {
            limit,
            admitted: AtomicU64::new(0),
        })
    }

    pub fn limit(&self) -> u64 {
        self.limit
    }

    /// Bytes reserved by admitted requests now.
    pub fn admitted(&self) -> u64 {
        self.admitted.load(Ordering::Relaxed)
    }

    /// Reserves `bytes` more, all or nothing.
    fn take(&self, bytes: u64) -> Result<(), Refusal> {
        if bytes > self.limit {
            return Err(Refusal::NeverFits {
                needed: bytes,
                limit: self.limit,
            });
        }
        let mut admitted = self.admitted.load(Ordering::Relaxed);
        loop {
            if admitted + bytes > self.limit {
                return Err(Refusal::Busy {
                    needed: bytes,
                    admitted,
                    limit: self.limit,
                });
            }
            match self.admitted.compare_exchange_weak(
                admitted,
                admitted + bytes,
                Ordering::AcqRel,
                Ordering::Relaxed,
            ) {
                Ok(_) => {
                    self.publish();
                    return Ok(());
                }
                Err(now) => admitted = now,
            }
        }
    }

    fn give_back(&self, bytes: u64) {
        self.admitted.fetch_sub(bytes, Ordering::AcqRel);
        self.publish();
    }

    fn publish(&self) {
        metrics::gauge!("beltrami_memory_admitted_bytes").set(self.admitted() as f64);
    }

    /// A permit for `bytes`, or the refusal.
    pub fn reserve(self: &Arc<Self>, bytes: u64) -> Result<MemoryPermit, Refusal> {
        self.take(bytes)?;
        Ok(MemoryPermit(Arc::new(Reservation {
            budget: self.clone(),
            bytes: AtomicU64::new(bytes),
            refused: OnceLock::new(),
        })))
    }
}

/// A share of the budget, given back when the last clone is dropped.
#[derive(Debug, Clone)]
pub struct MemoryPermit(Arc<Reservation>);

#[derive(Debug)]
struct Reservation {
    budget: Arc<MemoryBudget>,
    bytes: AtomicU64,
    /// The refusal that stopped a body being read, for the handler's answer.
    refused: OnceLock<Refusal>,
}

impl MemoryPermit {
    /// Bytes held.
    pub fn bytes(&self) -> u64 {
        self.0.bytes.load(Ordering::Relaxed)
    }

    /// Raises the reservation to `total` bytes (nothing when it holds as much already); a
    /// refusal (of `total`, 413 when it is above the whole limit) leaves it as it was.
    pub fn grow_to(&self, total: u64) -> Result<(), Refusal> {
        let held = self.bytes();
        if total <= held {
            return Ok(());
        }
        let limit = self.0.budget.limit;
        if total > limit {
            return Err(Refusal::NeverFits {
                needed: total,
                limit,
            });
        }
        self.0
            .budget
            .take(total - held)
            .map_err(|_| Refusal::Busy {
                needed: total,
                admitted: self.0.budget.admitted(),
                limit,
            })?;
        self.0.bytes.fetch_add(total - held, Ordering::Relaxed);
        Ok(())
    }

    /// Lowers the reservation to `total` bytes (nothing when it holds less), giving the rest
    /// back: once an estimate is refined.
    pub fn shrink_to(&self, total: u64) {
        let held = self.bytes();
        if total < held {
            self.0.bytes.fetch_sub(held - total, Ordering::Relaxed);
            self.0.budget.give_back(held - total);
        }
    }

    /// Remembers the refusal that stopped a body being read, for the handler's answer.
    pub fn remember(&self, refusal: Refusal) {
        let _ = self.0.refused.set(refusal);
    }

    /// The refusal [`MemoryPermit::remember`]ed, if any.
    pub fn refusal(&self) -> Option<Refusal> {
        self.0.refused.get().copied()
    }
}

impl Drop for Reservation {
    fn drop(&mut self) {
        self.budget.give_back(*self.bytes.get_mut());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permits_reserve_grow_shrink_and_give_back() {
        let budget = MemoryBudget::new(100);
        let a = budget.reserve(60).unwrap();
        assert_eq!(
            budget.reserve(50).unwrap_err(),
            Refusal::Busy {
                needed: 50,
                admitted: 60,
                limit: 100
            }
        );
        assert!(matches!(
            budget.reserve(101),
            Err(Refusal::NeverFits { needed: 101, .. })
        ));
        assert!(matches!(a.grow_to(101), Err(Refusal::NeverFits { .. })));
        a.grow_to(90).unwrap();
        assert_eq!(budget.admitted(), 90);
        a.shrink_to(30);
        assert_eq!((a.bytes(), budget.admitted()), (30, 30));
        let b = budget.reserve(70).unwrap();
        assert!(matches!(a.grow_to(31), Err(Refusal::Busy { .. })));
        let a2 = a.clone();
        drop(a);
        assert_eq!(budget.admitted(), 100);
        drop(a2);
        drop(b);
        assert_eq!(budget.admitted(), 0);
    }
}

//! Admission of job requests, before their bodies are read: a per-client bound on queued work
//! ([`clients`]) and a memory budget ([`memory`]) that a request's body and its job's
//! estimated peak ([`estimate`]) must fit, else it is refused at once (429, 503 with
//! `Retry-After`, or 413 when it could never fit).
//!
//! A request admitted holds a [`JobHold`]: its client slot and its memory permit. The hold is
//! taken before the body is read and travels with the job's input
//! ([`crate::pipeline::Input::hold`]), so both are given back when the job drops its input:
//! its computation ended (succeeded, failed, cancelled or timed out), it was cancelled while
//! queued, or it was never queued (a bad body, a full queue). A `202` job keeps its hold
//! after the response, until it has computed. Results are outside the budget: they have
//! `--result-memory-bytes`.
//!
//! The memory reservation is made from `Content-Length` and the declared format before the
//! body is read; a body without a length, or one that runs past it, raises the reservation as
//! its bytes arrive and is refused the moment it no longer fits
//! (`http::routes::admit::MeteredBody`). Once the body is read the estimate is refined: a
//! sniffed mesh format lowers it to that format's, and a field's header (a PNG of a few kB may
//! be a 2048 x 2048 image) raises it to the values it declares.
//!
//! The default limit ([`limit::default_max_memory_bytes`]) is [`DEFAULT_MEMORY_SHARE`] of
//! the memory the process may use: its cgroup's limit when one is set, else the physical
//! memory.

pub mod clients;
pub mod estimate;
pub mod limit;
pub mod memory;

use std::sync::Arc;

pub use self::clients::{ClientQueues, ClientSlot};
pub use self::memory::{MemoryBudget, MemoryPermit, Refusal};

/// The default `--max-memory-bytes` as a share of the memory the process may use: the other
/// half is for the stored results (`--result-memory-bytes`, 4 GiB by default), rendering
/// answers (a JSON result is about 350 bytes per vertex) and the process itself.
pub const DEFAULT_MEMORY_SHARE: f64 = 0.5;

/// The default `--max-queued-per-client`: half the default queue, so that one client can
/// never fill it, and more than the 16 connections of the load benchmark.
pub const DEFAULT_MAX_QUEUED_PER_CLIENT: usize = 32;

/// The service's admission state: the memory budget and the per-client counts.
#[derive(Debug, Clone)]
pub struct Admission {
    pub memory: Arc<MemoryBudget>,
    pub clients: Arc<ClientQueues>,
}

impl Admission {
    /// A budget of `max_memory_bytes` and a bound of `max_queued_per_client` (0: none).
    pub fn new(max_memory_bytes: u64, max_queued_per_client: usize) -> Self {
        Self {
            memory: MemoryBudget::new(max_memory_bytes),
            clients: ClientQueues::new(max_queued_per_client),
        }
    }
}

/// What an admitted request holds until its job has computed (module docs).
#[derive(Debug)]
pub struct JobHold {
    pub memory: MemoryPermit,
    pub client: ClientSlot,
}

/// Counts a refused request in `beltrami_refusals_total` by its reason (the problem's slug:
/// `client-queue-full`, `memory-busy`, `limit-exceeded`, `queue-full`, `shutting-down`).
pub fn count_refusal(reason: &'static str) {
    metrics::counter!("beltrami_refusals_total", "reason" => reason).increment(1);
}

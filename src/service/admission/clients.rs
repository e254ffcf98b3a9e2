//! The per-client bound on queued work: at most `--max-queued-per-client` jobs of one client
//! queued or running (their bodies being read included); the next is answered 429
//! `client-queue-full` with `Retry-After`. A client is its source IP address, or the value of
//! the `--client-header` header when one is configured and sent (behind a proxy that sets it).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use axum::http::StatusCode;

use crate::service::problem::Problem;

/// Seconds a client over its bound is asked to wait.
pub const CLIENT_RETRY_AFTER_S: u64 = 2;

/// Jobs in progress per client.
#[derive(Debug)]
pub struct ClientQueues {
    limit: usize,
    counts: Mutex<HashMap<String, usize>>,
}

/// One job's place in its client's count, given back when dropped.
#[derive(Debug)]
pub struct ClientSlot {
    queues: Arc<ClientQueues>,
    client: String,
}

impl ClientQueues {
    /// `limit` jobs per client; 0 means no bound.
    pub fn new(limit: usize) -> Arc<Self> {
        Arc::new(Self {
            limit,
            counts: Mutex::new(HashMap::new()),
        })
    }

    fn counts(&self) -> std::sync::MutexGuard<'_, HashMap<String, usize>> {
        self.counts.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A slot for one more job of `client`, or the 429 problem.
    pub fn enter(self: &Arc<Self>, client: &str) -> Result<ClientSlot, Problem> {
        let mut counts = self.counts();
        let count = counts.entry(client.to_string()).or_insert(0);
        if self.limit > 0 && *count >= self.limit {
            let limit = self.limit;
            return Err(Problem::new(
                StatusCode::TOO_MANY_REQUESTS,
                "client-queue-full",
                "Too many jobs from this client",
                format!(
                    "this client already has {limit} jobs queued or running, the most one client \
                     may have (--max-queued-per-client); retry when one has finished"
                ),
            )
            .with("limit", limit)
            .with("limit_name", "max_queued_per_client")
            .retry_after(CLIENT_RETRY_AFTER_S));
        }
        *count += 1;
        Ok(ClientSlot {
            queues: self.clone(),
            client: client.to_string(),
        })
    }
}

impl Drop for ClientSlot {
    fn drop(&mut self) {
        let mut counts = self.queues.counts();
        if let Some(count) = counts.get_mut(&self.client) {
            *count -= 1;
            if *count == 0 {
                counts.remove(&self.client);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_client_over_its_bound_is_refused_until_a_slot_is_given_back() {
        let queues = ClientQueues::new(2);
        let a1 = queues.enter("a").unwrap();
        let _a2 = queues.enter("a").unwrap();
        let refused = queues.enter("a").unwrap_err();
        assert_eq!(refused.status, StatusCode::TOO_MANY_REQUESTS);
        assert_eq!(refused.retry_after, Some(CLIENT_RETRY_AFTER_S));
        let _b = queues.enter("b").unwrap();
        drop(a1);
        let _a3 = queues.enter("a").unwrap();
        assert!(ClientQueues::new(0).enter("a").is_ok());
    }
}

//! `Idempotency-Key`s: which request first sent a key and which job it made. A key is claimed
//! when its request arrives (a duplicate arriving while the first is still being accepted is
//! a 409), gets the request's fingerprint once its body is read (the same key with another
//! fingerprint is a 422), names the job once it is queued, and is released when the job
//! expires (or when the first request fails before making one). Keys live beside the registry
//! and, for recorded jobs, in the store, so a restart keeps them.
//!
//! **Across replicas** (a shared store, PostgreSQL): a key this replica does not know is
//! looked up among every replica's recorded jobs before a new job is made
//! ([`JobManager::claim_across_replicas`]), and the store refuses a second job with a key
//! ([`super::store::StoreError::KeyTaken`]): a request that loses that race is answered with
//! the first job ([`JobManager::taken_key`]; a 409 if it is gone already), and a job it had
//! started is cancelled ([`JobManager::yield_key`]). A job answered 200 within its wait is
//! never recorded, so its key is known only to the replica that ran it.

use super::model::{idempotency_key_in_use, idempotency_key_reused, store_unavailable};
use super::store::IdempotencyKey;
use super::{Entry, JobManager, Lookup};
use crate::service::problem::Problem;

/// What a key names: the fingerprint of its first request (`None` until its body is read)
/// and the job it made (`None` while it is being accepted).
pub(super) struct KeyEntry {
    fingerprint: Option<String>,
    job: Option<String>,
}

/// What claiming a key found.
pub enum KeyClaim {
    /// The key is new: this request makes the job.
    New(KeyGuard),
    /// The key names job `id`, made by a request with this fingerprint: the same request
    /// (answer with that job) if this one's fingerprint is the same.
    Existing { id: String, fingerprint: String },
}

/// A claimed key; dropped before [`KeyGuard::bind`], it is released (the request failed
/// before making a job).
pub struct KeyGuard {
    manager: JobManager,
    key: String,
    fingerprint: Option<String>,
}

impl KeyGuard {
    /// Sets the fingerprint of the request that claimed the key (once its body is read).
    pub fn set_fingerprint(&mut self, fingerprint: String) {
        if let Some(entry) = self.manager.keys().get_mut(&self.key) {
            entry.fingerprint = Some(fingerprint.clone());
        }
        self.fingerprint = Some(fingerprint);
    }

    /// The key and fingerprint, for the job's record.
    pub(super) fn key(&self) -> Option<IdempotencyKey> {
        Some(IdempotencyKey {
            key: self.key.clone(),
            fingerprint: self.fingerprint.clone()?,
        })
    }

    /// The key now names job `id`.
    pub(super) fn bind(mut self, id: &str) {
        if let Some(entry) = self.manager.keys().get_mut(&self.key) {
            entry.job = Some(id.to_string());
        }
        self.key.clear(); // bound: nothing to release
    }
}

impl Drop for KeyGuard {
    fn drop(&mut self) {
        if !self.key.is_empty() {
            self.manager.keys().remove(&self.key);
        }
    }
}

impl JobManager {
    pub(super) fn keys(
        &self,
    ) -> std::sync::MutexGuard<'_, std::collections::HashMap<String, KeyEntry>> {
        self.inner.keys.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Claims `key` for a request that just arrived: a 409 problem while another request with
    /// it is being accepted.
    pub fn claim_key(&self, key: &str) -> Result<KeyClaim, Problem> {
        let mut keys = self.keys();
        match keys.get(key) {
            Some(KeyEntry {
                job: Some(id),
                fingerprint: Some(fingerprint),
            }) => Ok(KeyClaim::Existing {
                id: id.clone(),
                fingerprint: fingerprint.clone(),
            }),
            Some(_) => Err(idempotency_key_in_use(key)),
            None => {
                let entry = KeyEntry {
                    fingerprint: None,
                    job: None,
                };
                keys.insert(key.to_string(), entry);
                Ok(KeyClaim::New(KeyGuard {
                    manager: self.clone(),
                    key: key.to_string(),
                    fingerprint: None,
                }))
            }
        }
    }

    /// Checks a request's `fingerprint` against an existing key's: the job's id if they are
    /// the same request, else the 422 problem.
    pub fn same_request(
        key: &str,
        claim: (String, String),
        fingerprint: &str,
    ) -> Result<String, Problem> {
        let (id, first) = claim;
        if first == fingerprint {
            Ok(id)
        } else {
            Err(idempotency_key_reused(key))
        }
    }

    /// Forgets `key` if it still names job `id` (the job expired).
    pub(super) fn release_key(&self, key: &IdempotencyKey, id: &str) {
        self.release_key_named(&key.key, id);
    }

    /// Forgets the key named `key` if it still names job `id`.
    fn release_key_named(&self, key: &str, id: &str) {
        let mut keys = self.keys();
        if keys.get(key).and_then(|e| e.job.as_deref()) == Some(id) {
            keys.remove(key);
        }
    }

    /// A recovered job's key.
    pub(super) fn restore_key(&self, key: &IdempotencyKey, id: &str) {
        let entry = KeyEntry {
            fingerprint: Some(key.fingerprint.clone()),
            job: Some(id.to_string()),
        };
        self.keys().insert(key.key.clone(), entry);
    }
}

impl JobManager {
    /// Cancels job `id`, whose waiting client went away before it learnt the id, and releases
    /// its key: the client's retry with the same key makes a new job, not this cancelled one.
    pub fn abandon(&self, id: &str) {
        self.cancel(id);
        let key = match self.lock().get(id) {
            Some(super::Entry::Live(j)) => j.idempotency.clone(),
            _ => None,
        };
        if let Some(key) = key {
            self.release_key(&key, id);
        }
    }
}

impl JobManager {
    /// Completes `claim`, what [`Self::claim_key`] found for `key` in this replica, with what
    /// every replica recorded, on a shared store (else `claim` is the answer): a key new here
    /// that names a job another replica recorded claims that job, and a key here whose job
    /// expired (on whichever replica) is gone, so it is claimed anew.
    pub async fn claim_across_replicas(
        &self,
        key: &str,
        claim: KeyClaim,
    ) -> Result<KeyClaim, Problem> {
        if !self.is_shared() {
            return Ok(claim);
        }
        let claim = match claim {
            KeyClaim::Existing { id, fingerprint } => match self.lookup(&id).await? {
                Lookup::Found(_) => return Ok(KeyClaim::Existing { id, fingerprint }),
                Lookup::Expired(_) | Lookup::NotFound => {
                    self.release_key_named(key, &id);
                    self.claim_key(key)?
                }
            },
            new => new,
        };
        let KeyClaim::New(guard) = claim else {
            return Ok(claim); // a request here bound the key meanwhile
        };
        match self.job_with_key(key).await? {
            Some((id, fingerprint)) => {
                drop(guard); // the key is another replica's job's, not this request's
                Ok(KeyClaim::Existing { id, fingerprint })
            }
            None => Ok(KeyClaim::New(guard)),
        }
    }

    /// The job a shared store's record names with `key`, and its request's fingerprint.
    async fn job_with_key(&self, key: &str) -> Result<Option<(String, String)>, Problem> {
        let key = key.to_string();
        self.on_shared(move |q| q.job_with_key(&key))
            .await
            .map_err(|e| store_unavailable(&e))
    }

    /// The answer to a request with `key` (its key and fingerprint) whose new job the store
    /// refused because another replica recorded a job with the key first: that job's id if it
    /// is the same request, else the 422; the 409 if that job is gone already (retry).
    pub(super) async fn taken_key(&self, key: &IdempotencyKey) -> Result<String, Problem> {
        match self.job_with_key(&key.key).await? {
            Some(first) => Self::same_request(&key.key, first, &key.fingerprint),
            None => Err(idempotency_key_in_use(&key.key)),
        }
    }

    /// Gives up job `id`, which this replica accepted and ran while its wait lasted, because
    /// another replica recorded a job with its key first: cancels it here (nobody has its id)
    /// and returns the other job's id, as [`Self::taken_key`].
    pub(super) async fn yield_key(&self, id: &str) -> Result<String, Problem> {
        let key = match self.lock().get(id) {
            Some(Entry::Live(j)) => j.idempotency.clone(),
            _ => None,
        };
        self.abandon(id);
        match key {
            Some(key) => self.taken_key(&key).await,
            None => Err(Problem::internal(
                "a job without an Idempotency-Key conflicted on one",
            )),
        }
    }
}

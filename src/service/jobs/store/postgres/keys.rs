//! The `Idempotency-Key`s the replicas on one database share: the unique index
//! `jobs_by_idempotency_key` (schema version 3) allows one job per key among the jobs not
//! expired, so two replicas accepting one new key at once record one job, and the second's
//! insert fails as [`StoreError::KeyTaken`]; any replica finds a key's job here.

use postgres::error::SqlState;

use super::super::StoreError;
use super::PgStore;
use super::pool::Prepared as _;

/// The unique index on the keys of the jobs not expired (schema.rs).
const KEY_INDEX: &str = "jobs_by_idempotency_key";

/// A failed insert of a job's row: [`StoreError::KeyTaken`] when its key already names a job
/// (the unique index refused it), else the database's error.
pub(super) fn insert_error(error: postgres::Error) -> StoreError {
    let on_key_index = error
        .as_db_error()
        .is_some_and(|db| db.constraint() == Some(KEY_INDEX));
    if error.code() == Some(&SqlState::UNIQUE_VIOLATION) && on_key_index {
        StoreError::KeyTaken
    } else {
        StoreError::Postgres(error)
    }
}

/// The id of the job, not expired, that `key` names and the fingerprint of its request.
pub(super) fn job_with_key(
    store: &PgStore,
    key: &str,
) -> Result<Option<(String, String)>, StoreError> {
    let row = store.pool.get()?.query_opt(
        "SELECT id, fingerprint FROM jobs WHERE idempotency_key = $1 AND state <> 'expired'",
        &[&key],
    )?;
    let Some(row) = row else {
        return Ok(None);
    };
    let id: String = row.try_get(0)?;
    // Written with the key in one insert; a row without one is damaged.
    let fingerprint: Option<String> = row.try_get(1)?;
    let fingerprint = fingerprint.ok_or_else(|| StoreError::Damaged {
        id: id.clone(),
        what: "an Idempotency-Key without its fingerprint".into(),
    })?;
    Ok(Some((id, fingerprint)))
}

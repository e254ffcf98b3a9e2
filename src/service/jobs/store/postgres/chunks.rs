//! Inputs and results as `job_chunks` rows of [`CHUNK_BYTES`]: written inside the caller's
//! transaction, read back one chunk per statement, so a result of any size (a 1M-vertex
//! `.npz` is 168 MB) streams to a client with one chunk in memory and no connection held
//! between chunks.

use std::io::Read;
use std::sync::Arc;

use bytes::Bytes;

use super::super::StoreError;
use super::pool::{Pool, Pooled, PooledTransaction, Prepared as _};

/// The bytes of one `job_chunks` row (1 MiB).
pub(super) const CHUNK_BYTES: usize = 1 << 20;

/// A job's part: its upload's body, or its rendered result.
#[derive(Debug, Clone, Copy)]
pub(super) enum Part {
    Input,
    Result,
}

impl Part {
    pub(super) fn name(self) -> &'static str {
        match self {
            Part::Input => "input",
            Part::Result => "result",
        }
    }
}

/// Writes `bytes` as job `id`'s `part`, in `transaction`. The part has no chunks yet (a new
/// job's input; a result once its job's end deleted the job's chunks, `PgStore::finish_in`).
pub(super) fn write(
    transaction: &mut PooledTransaction<'_>,
    id: &str,
    part: Part,
    bytes: &[u8],
) -> Result<(), StoreError> {
    for (seq, chunk) in bytes.chunks(CHUNK_BYTES).enumerate() {
        transaction.execute(
            "INSERT INTO job_chunks (job_id, part, seq, bytes) VALUES ($1, $2, $3, $4)",
            &[&id, &part.name(), &(seq as i32), &chunk],
        )?;
    }
    Ok(())
}

/// Reads all of job `id`'s `part` (an input, which the job needs whole anyway).
pub(super) fn read_all(
    client: &mut Pooled<'_>,
    id: &str,
    part: Part,
) -> Result<Vec<u8>, StoreError> {
    let rows = client.query(
        "SELECT bytes FROM job_chunks WHERE job_id = $1 AND part = $2 ORDER BY seq",
        &[&id, &part.name()],
    )?;
    let mut bytes = Vec::with_capacity(rows.len() * CHUNK_BYTES);
    for row in rows {
        bytes.extend_from_slice(row.get::<_, &[u8]>(0));
    }
    Ok(bytes)
}

/// A stored result as a [`Read`]er, fetching its next chunk when the last one is consumed
/// (each fetch takes a pooled connection for one statement). A job that expires while its
/// result streams ends the stream early (short of its `Content-Length`: the client sees a
/// broken body, never different bytes).
pub(super) struct ChunkReader {
    pub(super) pool: Arc<Pool>,
    pub(super) id: String,
    pub(super) next_seq: i32,
    pub(super) chunk: Bytes,
}

impl ChunkReader {
    /// The next chunk, or `None` after the last.
    fn fetch(&mut self) -> Result<Option<Bytes>, StoreError> {
        let row = self.pool.get()?.query_opt(
            "SELECT bytes FROM job_chunks WHERE job_id = $1 AND part = $2 AND seq = $3",
            &[&self.id, &Part::Result.name(), &self.next_seq],
        )?;
        self.next_seq += 1;
        Ok(row.map(|row| Bytes::from(row.get::<_, Vec<u8>>(0))))
    }
}

impl Read for ChunkReader {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        while self.chunk.is_empty() {
            match self.fetch().map_err(std::io::Error::other)? {
                Some(chunk) => self.chunk = chunk,
                None => return Ok(0),
            }
        }
        let n = buf.len().min(self.chunk.len());
        buf[..n].copy_from_slice(&self.chunk.split_to(n));
        Ok(n)
    }
}

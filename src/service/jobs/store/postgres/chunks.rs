//! Inputs and results as `job_chunks` rows of [`CHUNK_BYTES`]: written inside the caller's
//! transaction, read back one chunk per statement, so a result of any size (a 1M-vertex
//! `.npz` is 168 MB) streams to a client with one chunk in memory and no connection held
//! between chunks.
//!
//! A chunk is stored packed ([`super::super::packing`]: a zstd frame when that is smaller,
//! column `zstd` true); reading unpacks one chunk at a time, into at most `CHUNK_BYTES`.

use std::io::Read;
use std::sync::Arc;

use bytes::Bytes;

use super::super::StoreError;
use super::super::packing::{pack, unpack};
use super::pool::{Pool, Pooled, PooledTransaction, Prepared as _};

/// The bytes of one `job_chunks` row before compression (1 MiB).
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
    write_from(transaction, id, part, 0, bytes)
}

/// `bytes` split where [`write`] splits them: the first chunk (none if empty) and the rest.
pub(super) fn first_and_rest(bytes: &[u8]) -> (Option<&[u8]>, &[u8]) {
    if bytes.is_empty() {
        return (None, bytes);
    }
    let (first, rest) = bytes.split_at(bytes.len().min(CHUNK_BYTES));
    (Some(first), rest)
}

/// [`write`] of the chunks from number `first_seq` on: `bytes` is the part from that chunk.
pub(super) fn write_from(
    transaction: &mut PooledTransaction<'_>,
    id: &str,
    part: Part,
    first_seq: i32,
    bytes: &[u8],
) -> Result<(), StoreError> {
    for (seq, chunk) in (first_seq..).zip(bytes.chunks(CHUNK_BYTES)) {
        let (stored, zstd) = pack(chunk)?;
        transaction.execute(
            "INSERT INTO job_chunks (job_id, part, seq, bytes, zstd) VALUES ($1, $2, $3, $4, $5)",
            &[&id, &part.name(), &seq, &&stored[..], &zstd],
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
        "SELECT bytes, zstd FROM job_chunks WHERE job_id = $1 AND part = $2 ORDER BY seq",
        &[&id, &part.name()],
    )?;
    let mut bytes = Vec::with_capacity(rows.len() * CHUNK_BYTES);
    for row in rows {
        bytes.extend_from_slice(&unpack(id, row.try_get(0)?, row.try_get(1)?, CHUNK_BYTES)?);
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
            "SELECT bytes, zstd FROM job_chunks WHERE job_id = $1 AND part = $2 AND seq = $3",
            &[&self.id, &Part::Result.name(), &self.next_seq],
        )?;
        self.next_seq += 1;
        row.map(|row| {
            let chunk = unpack(&self.id, row.try_get(0)?, row.try_get(1)?, CHUNK_BYTES)?;
            Ok(Bytes::from(chunk.into_owned()))
        })
        .transpose()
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

#[cfg(test)]
mod tests {
    use super::super::super::JobStore as _;
    use super::super::super::packing::tests::noise;
    use super::super::super::test_postgres::fresh_database_url;
    use super::super::super::tests::{new_job, read_all, succeeded};
    use super::super::PgStore;
    use super::CHUNK_BYTES;
    use bytes::Bytes;

    #[test]
    fn chunks_are_zstd_frames_when_smaller_else_raw_and_both_read_back() {
        let url = fresh_database_url();
        let store = PgStore::connect(&url).unwrap();
        // An upload of noise over two chunks (stored raw, as every row before version 4),
        // and a result of number text under one chunk (stored compressed).
        let input = noise(CHUNK_BYTES + 1000);
        let text: Vec<u8> = (0..60_000u32)
            .flat_map(|i| format!("{:.9} ", f64::from(i).sqrt()).into_bytes())
            .collect();
        let mut a = new_job("a", 0);
        a.input.body = Bytes::from(input.clone());
        store.insert(&a).unwrap();
        store.insert(&new_job("b", 1)).unwrap();
        store
            .finish("b", &succeeded(40, text.len() as u64), Some(&text))
            .unwrap();
        assert!(store.input("a").unwrap().unwrap().body[..] == input[..]);
        assert!(read_all(store.result("b").unwrap().unwrap()) == text);

        let mut client = ::postgres::Client::connect(&url, ::postgres::NoTls).unwrap();
        let rows: Vec<(String, String, i32, bool, i32)> = client
            .query(
                "SELECT job_id, part, seq, zstd, length(bytes) FROM job_chunks \
                 ORDER BY job_id, part, seq",
                &[],
            )
            .unwrap()
            .iter()
            .map(|r| (r.get(0), r.get(1), r.get(2), r.get(3), r.get(4)))
            .collect();
        let (len, rest) = (CHUNK_BYTES as i32, 1000);
        let text_stored = rows[2].4;
        assert_eq!(
            rows,
            [
                ("a".into(), "input".into(), 0, false, len),
                ("a".into(), "input".into(), 1, false, rest),
                ("b".into(), "result".into(), 0, true, text_stored),
            ]
        );
        assert!(
            (text_stored as usize) < text.len() / 2,
            "{text_stored} B stored for {} B of text",
            text.len()
        );
    }
}

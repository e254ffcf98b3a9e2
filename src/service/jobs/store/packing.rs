//! zstd frames for the durable stores' blobs (PostgreSQL's chunks, SQLite's inputs and inline
//! results): a blob is stored as a frame at [`ZSTD_LEVEL`] when that is smaller, else as it is,
//! with a flag beside it that says which.
//!
//! Writing the bytes is most of what either store spends on a small job: PostgreSQL's TOAST
//! rows and WAL (5.5 of about 6 ms of statement time for the 1k-vertex sphere's 88 kB upload
//! and 354 kB JSON result), SQLite's WAL frames, their fsyncs and the checkpoint's copy (about
//! 750 kB a job in 32 KiB pages). Those 442 kB shrink 6.3 times (`zstd -b1`: the OBJ 4.5x, the
//! JSON 6.9x); compressing costs this process about 1.1 ms for them, reading them back
//! 0.4 ms (benches/README.md, job stores).

use std::borrow::Cow;
use std::cell::RefCell;

use super::StoreError;
use super::columns::damaged;

/// zstd's fastest regular level: about 400 MB/s here, 6.3x on the 1k-vertex sphere's OBJ
/// and JSON result together (`zstd -b1`).
const ZSTD_LEVEL: i32 = 1;

thread_local! {
    /// A compression context per store thread, reused: a fresh one per blob allocates and
    /// clears its tables again (measured once, on a loaded machine: 1.29 ms fresh against
    /// 1.08 ms reused for a 1k-vertex job's 442 kB).
    static COMPRESSOR: RefCell<Option<zstd::bulk::Compressor<'static>>> = const { RefCell::new(None) };
}

/// `bytes` as they are to be stored, and whether that is a zstd frame of them (when the frame
/// is smaller).
pub(super) fn pack(bytes: &[u8]) -> std::io::Result<(Cow<'_, [u8]>, bool)> {
    let frame = COMPRESSOR.with_borrow_mut(|compressor| {
        let compressor = match compressor {
            Some(c) => c,
            None => compressor.insert(zstd::bulk::Compressor::new(ZSTD_LEVEL)?),
        };
        compressor.compress(bytes)
    })?;
    Ok(if frame.len() < bytes.len() {
        (Cow::Owned(frame), true)
    } else {
        (Cow::Borrowed(bytes), false)
    })
}

/// Job `id`'s blob as [`pack`] was given it: `stored` itself, or the zstd frame in it
/// decompressed, into at most `limit` bytes (a frame that says more, says nothing or does not
/// decompress is a damaged row, never a larger allocation).
pub(super) fn unpack<'a>(
    id: &str,
    stored: &'a [u8],
    zstd: bool,
    limit: usize,
) -> Result<Cow<'a, [u8]>, StoreError> {
    if !zstd {
        return Ok(Cow::Borrowed(stored));
    }
    let declared = zstd::zstd_safe::get_frame_content_size(stored)
        .ok()
        .flatten()
        .and_then(|len| usize::try_from(len).ok())
        .filter(|&len| len <= limit)
        .ok_or_else(|| {
            damaged(
                id,
                "a stored blob's zstd frame declares no size within the limit",
            )
        })?;
    zstd::bulk::decompress(stored, declared)
        .map(Cow::Owned)
        .map_err(|e| damaged(id, format!("a stored blob does not decompress: {e}")))
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// Bytes zstd cannot shrink (xorshift64 noise).
    pub(in super::super) fn noise(len: usize) -> Vec<u8> {
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        (0..len)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 32) as u8
            })
            .collect()
    }

    #[test]
    fn text_is_packed_noise_is_kept_and_both_come_back() {
        let text: Vec<u8> = (0..20_000u32)
            .flat_map(|i| format!("{:.9} ", f64::from(i).sqrt()).into_bytes())
            .collect();
        let (stored, zstd) = pack(&text).unwrap();
        assert!(
            zstd && stored.len() * 2 < text.len(),
            "{} bytes",
            stored.len()
        );
        assert_eq!(
            unpack("a", &stored, zstd, text.len()).unwrap()[..],
            text[..]
        );
        let raw = noise(5000);
        let (stored, zstd) = pack(&raw).unwrap();
        assert!(!zstd && stored[..] == raw[..]);
        assert_eq!(unpack("a", &stored, zstd, 0).unwrap()[..], raw[..]);
    }

    #[test]
    fn a_frame_over_the_limit_or_damaged_is_refused() {
        let text = vec![b'7'; 10_000];
        let (stored, _) = pack(&text).unwrap();
        let over = unpack("a", &stored, true, 9_999).unwrap_err().to_string();
        assert!(over.contains("within the limit"), "{over}");
        let cut = unpack("a", &stored[..stored.len() - 3], true, 10_000).unwrap_err();
        assert!(cut.to_string().contains("does not decompress"), "{cut}");
    }
}

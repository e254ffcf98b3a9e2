//! Response compression off the async runtime: a body the client accepts compressed (zstd or
//! gzip, from `Accept-Encoding`) is compressed on tokio's blocking threads, in independent
//! chunks of [`CHUNK_BYTES`] of which at most [`window`] are compressed at once, and streamed
//! in order as they are done. The request threads only move finished chunks, so `/healthz`
//! answers while large results are compressed; a 369 MB JSON is sent as it is compressed
//! rather than after.
//!
//! Each gzip chunk is raw deflate ended by a sync flush (byte-aligned, no final bit) from a
//! fresh compressor, and the stream is one gzip member: a header, the chunks, the last one
//! finished, then the CRC-32 of the whole body (combined from the chunks') and its length, as
//! pigz writes it. Each zstd chunk is one frame; a zstd stream is a sequence of frames (RFC
//! 8878, section 3.1).
//!
//! Which bodies are compressed is tower-http's `CompressionLayer` default rule, which this
//! replaced: at least 32 bytes of known size, not an image (SVG aside), gRPC or server-sent
//! events, no `Content-Encoding` or `Content-Range` already; `Vary: accept-encoding` is added
//! to every such response, compressed or not.
//!
//! Levels, measured on the JSON curvature result of a 1,048,578-vertex sphere (369,458,386
//! bytes), one thread, flate2 on zlib-rs and zstd 0.13 (the 2-core development machine,
//! shared): gzip 1: ratio 0.556, 129 MB/s; gzip 2: 0.374, 91 MB/s; gzip 3: 0.360, 64 MB/s;
//! zstd 1: 0.327, 165 MB/s; zstd 2: 0.323, 116 MB/s; zstd 3: 0.325, 75 MB/s (tower-http's
//! default, gzip 6, took 14 s). zstd 1 is smaller and faster than any gzip level; gzip 2 has a
//! third fewer bytes than gzip 1 for 40 % more time, which the time goal could not afford. See
//! benches/README.md for the service's figures.

use std::collections::VecDeque;
use std::pin::Pin;
use std::task::{Context, Poll};

use axum::body::{Body, Bytes, HttpBody};
use axum::extract::Request;
use axum::http::{HeaderMap, HeaderValue, header};
use axum::middleware::Next;
use axum::response::Response;
use tokio::sync::mpsc;

/// The gzip level of responses (see the module's measurements): the fastest, so that a gzip
/// answer stays within twice the identity answer's time (level 2 measured 2.5x the identity
/// time on the 369 MB JSON, on the shared 2-core machine).
pub const GZIP_LEVEL: u32 = 1;
/// The gzip level of bodies compressed inline (up to [`INLINE_MAX_BYTES`]): well under a
/// millisecond at either level, so the smaller output wins (a 3.4 kB style sheet: ratio 0.40
/// at level 2, 0.52 at level 1).
pub const GZIP_INLINE_LEVEL: u32 = 2;
/// The zstd level of responses.
pub const ZSTD_LEVEL: i32 = 1;
/// Bytes of body per independently compressed chunk: large enough that a chunk's fresh
/// dictionary costs nothing measurable, small enough that the first bytes leave early.
pub const CHUNK_BYTES: usize = 4 << 20;
/// Bodies up to this size are compressed inline on the request thread (well under a
/// millisecond); larger ones on the blocking threads.
pub const INLINE_MAX_BYTES: usize = 64 << 10;
/// The smallest body compressed (tower-http's default).
const MIN_BYTES: u64 = 32;

/// The content codings offered, in order of preference when a client accepts several equally.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Coding {
    Zstd,
    Gzip,
}

impl Coding {
    fn name(self) -> &'static str {
        match self {
            Coding::Zstd => "zstd",
            Coding::Gzip => "gzip",
        }
    }
}

/// The coding to answer in from `Accept-Encoding`: the offered coding with the highest
/// q-value (zstd on a tie; `*` stands for any coding not named), `None` for identity (no
/// header, nothing offered accepted, or identity preferred).
pub fn negotiate(headers: &HeaderMap) -> Option<Coding> {
    let mut named: Vec<(String, u16)> = Vec::new();
    for value in headers.get_all(header::ACCEPT_ENCODING) {
        let Ok(text) = value.to_str() else { continue };
        for item in text.split(',') {
            let mut parts = item.split(';');
            let name = parts.next().unwrap_or("").trim().to_ascii_lowercase();
            if name.is_empty() {
                continue;
            }
            let q = parts
                .find_map(|p| p.trim().strip_prefix("q=").or(p.trim().strip_prefix("Q=")))
                .map_or(Some(1000), parse_q);
            if let Some(q) = q {
                named.push((
                    if name == "x-gzip" {
                        "gzip".into()
                    } else {
                        name
                    },
                    q,
                ));
            }
        }
    }
    let q_of = |name: &str| {
        named
            .iter()
            .find(|(n, _)| n == name)
            .or_else(|| named.iter().find(|(n, _)| n == "*"))
            .map(|&(_, q)| q)
    };
    let identity = named
        .iter()
        .find(|(n, _)| n == "identity")
        .map_or(1, |&(_, q)| q);
    [Coding::Zstd, Coding::Gzip]
        .into_iter()
        .filter_map(|c| Some((c, q_of(c.name())?)))
        .filter(|&(_, q)| q > 0 && q >= identity)
        .max_by_key(|&(c, q)| (q, c == Coding::Zstd))
        .map(|(c, _)| c)
}

/// A q-value in thousandths (`1`, `0.5`, `0.125`), `None` when malformed.
fn parse_q(text: &str) -> Option<u16> {
    let (whole, fraction) = text.split_once('.').unwrap_or((text, ""));
    if fraction.len() > 3 || !fraction.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let thousandths = format!("{fraction:0<3}").parse::<u16>().ok()?;
    match whole {
        "0" => Some(thousandths),
        "1" if thousandths == 0 => Some(1000),
        _ => None,
    }
}

/// Whether a response is compressed when its client accepts it (tower-http's default rule).
fn compressible(response: &Response) -> bool {
    let h = response.headers();
    if h.contains_key(header::CONTENT_ENCODING) || h.contains_key(header::CONTENT_RANGE) {
        return false;
    }
    let content_type = h
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_ascii_lowercase();
    let excluded = (content_type.starts_with("image/")
        && !content_type.starts_with("image/svg+xml"))
        || (content_type.starts_with("application/grpc")
            && !content_type.starts_with("application/grpc-web"))
        || content_type.starts_with("text/event-stream");
    !excluded
        && response
            .body()
            .size_hint()
            .exact()
            .is_none_or(|n| n >= MIN_BYTES)
}

/// The middleware: negotiates the coding, then compresses the response's body inline (small)
/// or on the blocking threads (large). Bodies of unknown size (none of the service's) pass
/// uncompressed.
pub(super) async fn compress_responses(request: Request, next: Next) -> Response {
    let coding = negotiate(request.headers());
    let response = next.run(request).await;
    if !compressible(&response) {
        return response;
    }
    let (mut parts, body) = response.into_parts();
    if !parts
        .headers
        .get_all(header::VARY)
        .iter()
        .any(|v| v.as_bytes().eq_ignore_ascii_case(b"accept-encoding"))
    {
        parts
            .headers
            .append(header::VARY, HeaderValue::from_static("accept-encoding"));
    }
    let (Some(coding), Some(size)) = (coding, body.size_hint().exact()) else {
        return Response::from_parts(parts, body);
    };
    let Ok(bytes) = axum::body::to_bytes(body, usize::MAX).await else {
        return Response::from_parts(parts, Body::empty());
    };
    debug_assert_eq!(bytes.len() as u64, size);
    parts.headers.remove(header::CONTENT_LENGTH);
    parts.headers.remove(header::ACCEPT_RANGES);
    parts.headers.insert(
        header::CONTENT_ENCODING,
        HeaderValue::from_static(coding.name()),
    );
    let body = if bytes.len() <= INLINE_MAX_BYTES {
        Body::from(compress_whole(coding, &bytes))
    } else {
        Body::from_stream(ChunkStream::spawn(coding, bytes))
    };
    Response::from_parts(parts, body)
}

/// `bytes` compressed in one piece.
pub fn compress_whole(coding: Coding, bytes: &[u8]) -> Vec<u8> {
    match coding {
        Coding::Zstd => zstd_chunk(bytes),
        Coding::Gzip => {
            let mut crc = flate2::Crc::new();
            crc.update(bytes);
            let mut out = GZIP_HEADER.to_vec();
            out.extend(deflate_chunk(bytes, true, GZIP_INLINE_LEVEL));
            out.extend(gzip_trailer(&crc));
            out
        }
    }
}

/// A gzip member's header: deflate, no flags, no time, default compression, unknown OS.
const GZIP_HEADER: [u8; 10] = [0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 0xff];

fn gzip_trailer(crc: &flate2::Crc) -> [u8; 8] {
    let mut t = [0; 8];
    t[..4].copy_from_slice(&crc.sum().to_le_bytes());
    t[4..].copy_from_slice(&crc.amount().to_le_bytes());
    t
}

/// Raw deflate of one chunk at `level` from a fresh compressor: ended by a sync flush
/// (byte-aligned, not final) unless `last`, which finishes the stream.
fn deflate_chunk(input: &[u8], last: bool, level: u32) -> Vec<u8> {
    use flate2::{Compress, Compression, FlushCompress, Status};
    let mut compressor = Compress::new(Compression::new(level), false);
    let mut out = Vec::with_capacity(input.len() / 2 + 1024);
    let flush = if last {
        FlushCompress::Finish
    } else {
        FlushCompress::Sync
    };
    loop {
        if out.capacity() - out.len() < 1024 {
            out.reserve(out.capacity().max(4096));
        }
        let consumed = compressor.total_in() as usize;
        let status = compressor
            .compress_vec(&input[consumed..], &mut out, flush)
            .expect("deflate of a complete buffer does not fail");
        let all_in = compressor.total_in() as usize == input.len();
        let done = match status {
            Status::StreamEnd => true,
            // A flush is complete once it returns with output space left over.
            _ => !last && all_in && out.len() < out.capacity(),
        };
        if done {
            return out;
        }
    }
}

fn zstd_chunk(input: &[u8]) -> Vec<u8> {
    zstd::bulk::compress(input, ZSTD_LEVEL).expect("zstd of a complete buffer does not fail")
}

/// Chunks compressed at once per response: the cores, at most 4 (more only queue on the
/// blocking pool).
fn window() -> usize {
    std::thread::available_parallelism().map_or(2, |n| n.get().clamp(1, 4))
}

/// A compressed body arriving from a producer task, chunk by chunk in order.
struct ChunkStream {
    receiver: mpsc::Receiver<Bytes>,
}

impl ChunkStream {
    /// Starts the producer: up to [`window`] chunks compress on blocking threads at once; each
    /// is sent when it and all before it are done. When the client goes away the receiver is
    /// dropped and the producer stops after the chunks in flight.
    fn spawn(coding: Coding, bytes: Bytes) -> Self {
        let (sender, receiver) = mpsc::channel(window());
        tokio::spawn(produce(coding, bytes, sender));
        Self { receiver }
    }
}

async fn produce(coding: Coding, bytes: Bytes, sender: mpsc::Sender<Bytes>) {
    let chunks = bytes.len().div_ceil(CHUNK_BYTES);
    let mut in_flight = VecDeque::new();
    let mut next = 0;
    let mut crc = flate2::Crc::new();
    if coding == Coding::Gzip && sender.send(Bytes::from_static(&GZIP_HEADER)).await.is_err() {
        return;
    }
    loop {
        while in_flight.len() < window() && next < chunks {
            let chunk =
                bytes.slice(next * CHUNK_BYTES..((next + 1) * CHUNK_BYTES).min(bytes.len()));
            let last = next + 1 == chunks;
            in_flight.push_back(tokio::task::spawn_blocking(move || match coding {
                Coding::Zstd => (zstd_chunk(&chunk), None),
                Coding::Gzip => {
                    let mut chunk_crc = flate2::Crc::new();
                    chunk_crc.update(&chunk);
                    (deflate_chunk(&chunk, last, GZIP_LEVEL), Some(chunk_crc))
                }
            }));
            next += 1;
        }
        let Some(task) = in_flight.pop_front() else {
            break;
        };
        let Ok((compressed, chunk_crc)) = task.await else {
            return; // a panic in a compressor: the body ends short and the client sees an error
        };
        if let Some(c) = chunk_crc {
            crc.combine(&c);
        }
        if sender.send(Bytes::from(compressed)).await.is_err() {
            return;
        }
    }
    if coding == Coding::Gzip {
        let _ = sender
            .send(Bytes::copy_from_slice(&gzip_trailer(&crc)))
            .await;
    }
}

/// The chunks as a stream, for [`Body::from_stream`] (no size hint: the length is not known
/// before the last chunk).
impl futures_core::Stream for ChunkStream {
    type Item = Result<Bytes, std::convert::Infallible>;

    fn poll_next(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        self.receiver.poll_recv(cx).map(|chunk| chunk.map(Ok))
    }
}

#[cfg(test)]
mod tests {
    use std::io::Read;

    use super::*;

    fn accept(value: &str) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert(
            header::ACCEPT_ENCODING,
            HeaderValue::from_str(value).unwrap(),
        );
        h
    }

    #[test]
    fn negotiation_follows_q_values_and_prefers_zstd_on_ties() {
        let cases: [(&str, Option<Coding>); 12] = [
            ("gzip", Some(Coding::Gzip)),
            ("x-gzip", Some(Coding::Gzip)),
            ("gzip, deflate, br, zstd", Some(Coding::Zstd)),
            ("gzip;q=1.0, zstd;q=0.5", Some(Coding::Gzip)),
            ("zstd;q=0, gzip", Some(Coding::Gzip)),
            ("*", Some(Coding::Zstd)),
            ("*;q=0.5, gzip", Some(Coding::Gzip)),
            ("identity", None),
            ("gzip;q=0.5, identity", None),
            ("br, deflate", None),
            ("gzip;q=2", None),
            ("", None),
        ];
        for (value, expected) in cases {
            assert_eq!(negotiate(&accept(value)), expected, "{value:?}");
        }
        assert_eq!(negotiate(&HeaderMap::new()), None);
    }

    fn sample(len: usize) -> Vec<u8> {
        (0..len)
            .map(|i| b"0123456789.,-e[]{}\"abc"[(i * 7 + i / 13) % 22])
            .collect()
    }

    fn gunzip(bytes: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        flate2::read::GzDecoder::new(bytes)
            .read_to_end(&mut out)
            .unwrap();
        out
    }

    #[test]
    fn whole_bodies_decode_to_their_bytes() {
        for len in [0, 1, 32, 1000, INLINE_MAX_BYTES] {
            let body = sample(len);
            assert_eq!(gunzip(&compress_whole(Coding::Gzip, &body)), body, "{len}");
            let zstd = compress_whole(Coding::Zstd, &body);
            assert_eq!(zstd::decode_all(&zstd[..]).unwrap(), body, "{len}");
        }
    }

    #[tokio::test]
    async fn chunked_streams_are_one_gzip_member_and_a_sequence_of_zstd_frames() {
        for len in [INLINE_MAX_BYTES + 1, CHUNK_BYTES, 2 * CHUNK_BYTES + 17] {
            let body = sample(len);
            for coding in [Coding::Gzip, Coding::Zstd] {
                let stream = ChunkStream::spawn(coding, Bytes::from(body.clone()));
                let compressed = axum::body::to_bytes(Body::from_stream(stream), usize::MAX)
                    .await
                    .unwrap();
                let decoded = match coding {
                    Coding::Gzip => gunzip(&compressed),
                    Coding::Zstd => zstd::decode_all(&compressed[..]).unwrap(),
                };
                assert!(decoded == body, "{coding:?} {len}");
            }
        }
    }
}

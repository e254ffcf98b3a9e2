//! Response compression off the async runtime: a body the client accepts compressed (zstd or
//! gzip, from `Accept-Encoding`) is compressed on tokio's blocking threads, in independent
//! chunks of [`CHUNK_BYTES`] of which at most [`window`] are compressed at once, and streamed
//! in order as they are done. The request threads only move finished chunks, so `/healthz`
//! answers while large results are compressed; a 369 MB JSON is sent as it is compressed
//! rather than after, and compressed while it is still being rendered
//! ([`super::result_stream`]): the body is read as it comes, of known size or not.
//!
//! Each gzip chunk is raw deflate ended by a sync flush (byte-aligned, no final bit) from a
//! fresh compressor, and the stream is one gzip member: a header, the chunks, an empty final
//! block, then the CRC-32 of the whole body (combined from the chunks') and its length, as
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
use std::io;
use std::pin::Pin;
use std::task::{Context, Poll};

use axum::body::{Body, BodyDataStream, Bytes, HttpBody};
use axum::extract::Request;
use axum::http::{HeaderMap, HeaderValue, header};
use axum::middleware::Next;
use axum::response::Response;
use bytes::BytesMut;
use futures_core::Stream as _;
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
/// or on the blocking threads as it streams (large, or of unknown size: a result streaming
/// from its render or from a durable store).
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
    let Some(coding) = coding else {
        return Response::from_parts(parts, body);
    };
    parts.headers.remove(header::CONTENT_LENGTH);
    parts.headers.remove(header::ACCEPT_RANGES);
    parts.headers.insert(
        header::CONTENT_ENCODING,
        HeaderValue::from_static(coding.name()),
    );
    let small = body
        .size_hint()
        .exact()
        .is_some_and(|n| n <= INLINE_MAX_BYTES as u64);
    let body = if small {
        let Ok(bytes) = axum::body::to_bytes(body, usize::MAX).await else {
            return Response::from_parts(parts, Body::empty());
        };
        Body::from(compress_whole(coding, &bytes))
    } else {
        Body::from_stream(ChunkStream::spawn(coding, body))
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

/// The end of a gzip stream whose chunks all ended with a sync flush: an empty final block
/// (fixed Huffman codes: `BFINAL` 1, `BTYPE` 01, the end-of-block code), as zlib writes it
/// when a stream is finished with no input left.
const DEFLATE_EMPTY_FINAL_BLOCK: [u8; 2] = [0x03, 0x00];

/// A compressed body arriving from a producer task, chunk by chunk in order.
struct ChunkStream {
    receiver: mpsc::Receiver<io::Result<Bytes>>,
}

impl ChunkStream {
    /// Starts the producer: it reads `body` as it comes (a whole buffer, a result streaming
    /// from its render, a stored result read from disk or the database), cuts it into
    /// [`CHUNK_BYTES`] chunks, and compresses up to [`window`] of them on blocking threads at
    /// once; each is sent when it and all before it are done. When the client goes away the
    /// receiver is dropped and the producer stops after the chunks in flight; an error in
    /// `body` ends the stream with that error.
    fn spawn(coding: Coding, body: Body) -> Self {
        let (sender, receiver) = mpsc::channel(window());
        tokio::spawn(produce(coding, body, sender));
        Self { receiver }
    }
}

/// A chunk compressed on a blocking thread: its bytes, and for gzip the chunk's CRC-32.
type Compressed = tokio::task::JoinHandle<(Vec<u8>, Option<flate2::Crc>)>;

async fn produce(coding: Coding, body: Body, sender: mpsc::Sender<io::Result<Bytes>>) {
    let mut input = Rechunk::new(body);
    let mut in_flight: VecDeque<Compressed> = VecDeque::new();
    let mut crc = flate2::Crc::new();
    if coding == Coding::Gzip
        && sender
            .send(Ok(Bytes::from_static(&GZIP_HEADER)))
            .await
            .is_err()
    {
        return;
    }
    loop {
        // Take input while there is room in the window; send finished chunks as they come.
        let room = in_flight.len() < window() && !input.done();
        tokio::select! {
            biased;
            done = async { in_flight.front_mut().expect("checked").await },
                if !in_flight.is_empty() =>
            {
                in_flight.pop_front();
                let Ok((compressed, chunk_crc)) = done else {
                    // A panic in a compressor: the body ends with an error.
                    let failed = io::Error::other("compressing the body failed");
                    let _ = sender.send(Err(failed)).await;
                    return;
                };
                if let Some(c) = chunk_crc {
                    crc.combine(&c);
                }
                if sender.send(Ok(Bytes::from(compressed))).await.is_err() {
                    return;
                }
            }
            chunk = input.next(), if room => match chunk {
                Some(Ok(chunk)) => in_flight.push_back(tokio::task::spawn_blocking(move || {
                    compress_chunk(coding, &chunk)
                })),
                Some(Err(e)) => {
                    let _ = sender.send(Err(e)).await;
                    return;
                }
                None => {}
            },
            else => break,
        }
    }
    let end = match coding {
        Coding::Gzip => {
            let mut end = DEFLATE_EMPTY_FINAL_BLOCK.to_vec();
            end.extend(gzip_trailer(&crc));
            end
        }
        // A zstd stream must hold one frame at least: an empty body is one empty frame.
        Coding::Zstd if !input.any() => zstd_chunk(&[]),
        Coding::Zstd => return,
    };
    let _ = sender.send(Ok(Bytes::from(end))).await;
}

/// One chunk compressed: a zstd frame, or raw deflate ended by a sync flush with the chunk's
/// CRC-32 (the stream's end, [`DEFLATE_EMPTY_FINAL_BLOCK`], follows the last chunk).
fn compress_chunk(coding: Coding, chunk: &[u8]) -> (Vec<u8>, Option<flate2::Crc>) {
    match coding {
        Coding::Zstd => (zstd_chunk(chunk), None),
        Coding::Gzip => {
            let mut chunk_crc = flate2::Crc::new();
            chunk_crc.update(chunk);
            (deflate_chunk(chunk, false, GZIP_LEVEL), Some(chunk_crc))
        }
    }
}

/// A body's data frames cut or gathered into chunks of [`CHUNK_BYTES`] (the last one shorter).
struct Rechunk {
    frames: BodyDataStream,
    gathered: BytesMut,
    ready: VecDeque<Bytes>,
    ended: bool,
    /// Whether a chunk was ever made (the body was not empty).
    made: bool,
}

impl Rechunk {
    fn new(body: Body) -> Self {
        Self {
            frames: body.into_data_stream(),
            gathered: BytesMut::new(),
            ready: VecDeque::new(),
            ended: false,
            made: false,
        }
    }

    /// Whether the body had any bytes.
    fn any(&self) -> bool {
        self.made
    }

    /// Whether every chunk has been taken.
    fn done(&self) -> bool {
        self.ended && self.ready.is_empty()
    }

    /// The next chunk, `None` once the body has ended and every chunk was taken.
    async fn next(&mut self) -> Option<io::Result<Bytes>> {
        while self.ready.is_empty() && !self.ended {
            let frame = std::future::poll_fn(|cx| Pin::new(&mut self.frames).poll_next(cx)).await;
            match frame {
                Some(Ok(frame)) => self.push(frame),
                Some(Err(e)) => {
                    self.ended = true;
                    return Some(Err(io::Error::other(e)));
                }
                None => {
                    self.ended = true;
                    if !self.gathered.is_empty() {
                        self.ready.push_back(self.gathered.split().freeze());
                    }
                }
            }
        }
        let chunk = self.ready.pop_front();
        self.made |= chunk.is_some();
        chunk.map(Ok)
    }

    fn push(&mut self, mut frame: Bytes) {
        while !frame.is_empty() {
            if self.gathered.is_empty() && frame.len() >= CHUNK_BYTES {
                self.ready.push_back(frame.split_to(CHUNK_BYTES)); // no copy
                continue;
            }
            let taken = frame.len().min(CHUNK_BYTES - self.gathered.len());
            self.gathered.extend_from_slice(&frame.split_to(taken));
            if self.gathered.len() == CHUNK_BYTES {
                self.ready.push_back(self.gathered.split().freeze());
            }
        }
    }
}

/// The chunks as a stream, for [`Body::from_stream`] (no size hint: the length is not known
/// before the last chunk).
impl futures_core::Stream for ChunkStream {
    type Item = io::Result<Bytes>;

    fn poll_next(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        self.receiver.poll_recv(cx)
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

    /// `body` as a stream of frames of `frame` bytes (a body of unknown size, as a result
    /// streaming from its render or its store comes), or whole (`frame` 0).
    fn framed(body: &[u8], frame: usize) -> Body {
        if frame == 0 {
            return Body::from(body.to_vec());
        }
        let frames: Vec<Result<Bytes, io::Error>> = body
            .chunks(frame)
            .map(|f| Ok(Bytes::copy_from_slice(f)))
            .collect();
        Body::from_stream(Frames(frames.into()))
    }

    struct Frames(VecDeque<Result<Bytes, io::Error>>);

    impl futures_core::Stream for Frames {
        type Item = Result<Bytes, io::Error>;

        fn poll_next(mut self: Pin<&mut Self>, _: &mut Context<'_>) -> Poll<Option<Self::Item>> {
            Poll::Ready(self.0.pop_front())
        }
    }

    #[tokio::test]
    async fn chunked_streams_are_one_gzip_member_and_a_sequence_of_zstd_frames() {
        for len in [
            0,
            100,
            INLINE_MAX_BYTES + 1,
            CHUNK_BYTES,
            2 * CHUNK_BYTES + 17,
        ] {
            let body = sample(len);
            // Whole, in frames smaller than a chunk (a stored result's 64 KiB), and in frames
            // that straddle chunks.
            for frame in [0, 1 << 16, CHUNK_BYTES / 3 + 1] {
                for coding in [Coding::Gzip, Coding::Zstd] {
                    let stream = ChunkStream::spawn(coding, framed(&body, frame));
                    let compressed = axum::body::to_bytes(Body::from_stream(stream), usize::MAX)
                        .await
                        .unwrap();
                    let decoded = match coding {
                        Coding::Gzip => gunzip(&compressed),
                        Coding::Zstd => zstd::decode_all(&compressed[..]).unwrap(),
                    };
                    assert!(decoded == body, "{coding:?} {len} in frames of {frame}");
                }
            }
        }
    }

    #[tokio::test]
    async fn an_error_in_the_body_ends_the_compressed_stream_with_an_error() {
        let mut frames: VecDeque<Result<Bytes, io::Error>> =
            vec![Ok(Bytes::from(sample(CHUNK_BYTES + 5)))].into();
        frames.push_back(Err(io::Error::other("the store failed")));
        for coding in [Coding::Gzip, Coding::Zstd] {
            let frames = frames
                .iter()
                .map(|f| match f {
                    Ok(b) => Ok(b.clone()),
                    Err(e) => Err(io::Error::other(e.to_string())),
                })
                .collect();
            let stream = ChunkStream::spawn(coding, Body::from_stream(Frames(frames)));
            let read = axum::body::to_bytes(Body::from_stream(stream), usize::MAX).await;
            assert!(
                read.is_err(),
                "{coding:?}: the stream must end with an error"
            );
        }
    }
}

//! A result rendered on the compute pool straight into its response: the render writes into
//! a [`ResultWriter`], which holds the first [`CHUNK_BYTES`]; a result that ends within them
//! is answered whole (with `Content-Length`), a larger one is answered as soon as its first
//! chunk is full and streams chunk by chunk while the rest is formatted. So the first byte of
//! a 369 MB JSON leaves after one chunk's formatting rather than all of it, and compression
//! ([`super::compression`]) works on the chunks while later ones are written.
//!
//! The render never waits for the client: chunks go into an unbounded channel, so a slow
//! client cannot hold a compute thread. What the channel holds is at most the whole result,
//! which is what the render into one buffer that this replaced held (and what admission
//! counts for the job).

use std::io::{self, Write};

use axum::body::{Body, Bytes};
use tokio::sync::{mpsc, oneshot};

use super::compression::CHUNK_BYTES;

/// How a render began: whole within the first chunk, streaming, or refused before any byte.
pub enum Start<E> {
    /// The render finished within the first chunk: the whole body.
    Whole(Vec<u8>),
    /// The first chunk filled: the body streams ([`Start::Streaming`]'s body yields it first).
    Streaming(Body),
    /// The render failed before a chunk was sent: its error (nothing was sent).
    Failed(E),
}

/// The `Write` a result is rendered into (see the module); [`ResultWriter::finish`] with the
/// render's outcome ends it.
pub struct ResultWriter<E> {
    buffer: Vec<u8>,
    /// Until the render has begun (answered whole, streaming or failed): where to say how, and
    /// the receiving end of [`Self::chunks`] that a streaming body takes.
    start: Option<(oneshot::Sender<Start<E>>, ChunkReceiver)>,
    chunks: mpsc::UnboundedSender<io::Result<Bytes>>,
}

type ChunkReceiver = mpsc::UnboundedReceiver<io::Result<Bytes>>;

impl<E> ResultWriter<E> {
    /// A writer, and the receiver of how its render begins.
    pub fn new() -> (Self, oneshot::Receiver<Start<E>>) {
        let (start, started) = oneshot::channel();
        let (chunks, receiver) = mpsc::unbounded_channel();
        let writer = Self {
            buffer: Vec::new(),
            start: Some((start, receiver)),
            chunks,
        };
        (writer, started)
    }

    /// Sends the buffer as the next chunk (answering the request with the stream first).
    fn send_chunk(&mut self) -> io::Result<()> {
        let chunk = Bytes::from(std::mem::take(&mut self.buffer));
        if let Some((start, receiver)) = self.start.take() {
            let body = Body::from_stream(Chunks(receiver));
            if start.send(Start::Streaming(body)).is_err() {
                return Err(client_gone());
            }
        }
        self.chunks.send(Ok(chunk)).map_err(|_| client_gone())
    }

    /// Ends the render with its outcome: `Ok(Ok(()))` sends what is left (or the whole body);
    /// an error before the first chunk is [`Start::Failed`], one after it ends the stream with
    /// an error (the client sees the connection close before the end of the body).
    pub fn finish(mut self, outcome: Result<io::Result<()>, E>) {
        match (outcome, self.start.take()) {
            (Ok(Ok(())), Some((start, _))) => {
                let _ = start.send(Start::Whole(std::mem::take(&mut self.buffer)));
            }
            (Ok(Ok(())), None) => {
                if !self.buffer.is_empty() {
                    let _ = self
                        .chunks
                        .send(Ok(Bytes::from(std::mem::take(&mut self.buffer))));
                }
            }
            (Err(e), Some((start, _))) => {
                let _ = start.send(Start::Failed(e));
            }
            // A write error before any chunk was sent (the buffer itself does not fail): the
            // start is dropped, which the route answers as a failed render.
            (Ok(Err(_)), Some(_)) => {}
            (Ok(Err(e)), None) => {
                let _ = self.chunks.send(Err(e));
            }
            (Err(_), None) => {
                let _ = self
                    .chunks
                    .send(Err(io::Error::other("rendering the result failed")));
            }
        }
    }
}

impl<E> Write for ResultWriter<E> {
    fn write(&mut self, data: &[u8]) -> io::Result<usize> {
        if self.buffer.capacity() == 0 {
            self.buffer.reserve_exact(CHUNK_BYTES);
        }
        let room = CHUNK_BYTES - self.buffer.len();
        let taken = data.len().min(room);
        self.buffer.extend_from_slice(&data[..taken]);
        if self.buffer.len() == CHUNK_BYTES {
            self.send_chunk()?;
        }
        Ok(taken)
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

fn client_gone() -> io::Error {
    io::Error::new(io::ErrorKind::BrokenPipe, "the client went away")
}

/// The chunks as a `Stream` (what `Body::from_stream` takes).
struct Chunks(ChunkReceiver);

impl futures_core::Stream for Chunks {
    type Item = io::Result<Bytes>;

    fn poll_next(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Option<Self::Item>> {
        self.0.poll_recv(cx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body_bytes(body: Body) -> Vec<u8> {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        runtime
            .block_on(axum::body::to_bytes(body, usize::MAX))
            .unwrap()
            .to_vec()
    }

    fn rendered(len: usize) -> Vec<u8> {
        (0..len).map(|i| (i * 7 % 251) as u8).collect()
    }

    /// Writes `data` in pieces of `piece` bytes and finishes.
    fn render(data: &[u8], piece: usize) -> Start<&'static str> {
        let (mut writer, started) = ResultWriter::new();
        for part in data.chunks(piece) {
            writer.write_all(part).unwrap();
        }
        writer.finish(Ok(Ok(())));
        started.blocking_recv().unwrap()
    }

    #[test]
    fn a_result_within_one_chunk_is_answered_whole() {
        for len in [0, 1, 1000, CHUNK_BYTES] {
            let data = rendered(len);
            match render(&data, 333) {
                // Exactly one chunk streams: the first is sent once full, before `finish`.
                Start::Streaming(body) if len == CHUNK_BYTES => assert_eq!(body_bytes(body), data),
                Start::Whole(bytes) if len < CHUNK_BYTES => assert_eq!(bytes, data, "{len}"),
                _ => panic!("{len}: unexpected start"),
            }
        }
    }

    #[test]
    fn a_larger_result_streams_every_byte_in_order() {
        for len in [CHUNK_BYTES + 1, 3 * CHUNK_BYTES - 5] {
            let data = rendered(len);
            let Start::Streaming(body) = render(&data, 1 << 20) else {
                panic!("{len}: not streamed");
            };
            assert!(body_bytes(body) == data, "{len}: the streamed bytes differ");
        }
    }

    #[test]
    fn a_refusal_before_the_first_chunk_is_failed_and_one_after_it_ends_the_stream_short() {
        let (writer, started) = ResultWriter::<&str>::new();
        writer.finish(Err("refused"));
        assert!(matches!(
            started.blocking_recv().unwrap(),
            Start::Failed("refused")
        ));

        let (mut writer, started) = ResultWriter::<&str>::new();
        writer.write_all(&rendered(CHUNK_BYTES + 10)).unwrap();
        writer.finish(Err("refused"));
        let Start::Streaming(body) = started.blocking_recv().unwrap() else {
            panic!("not streamed");
        };
        let runtime = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        let read = runtime.block_on(axum::body::to_bytes(body, usize::MAX));
        assert!(read.is_err(), "the stream must end with an error");
    }

    #[test]
    fn writing_stops_once_the_client_is_gone() {
        let (mut writer, started) = ResultWriter::<&str>::new();
        drop(started);
        let error = writer.write_all(&rendered(CHUNK_BYTES)).unwrap_err();
        assert_eq!(error.kind(), io::ErrorKind::BrokenPipe);
    }
}

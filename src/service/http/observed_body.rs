//! A body that forwards another body's frames and tells an observer how many bytes have passed
//! as each data frame does: the access log records the bytes a response sends
//! ([`super::middleware`]), the admission meter grows a request's memory permit as its bytes
//! arrive (`routes::admit`).

use std::pin::Pin;
use std::task::{Context, Poll, ready};

use axum::body::{Body, Bytes, HttpBody};
use hyper::body::{Frame, SizeHint};

/// What an [`ObservedBody`] tells of the bytes it forwards.
pub(crate) trait FrameObserver {
    /// Called as each data frame passes, before it is forwarded, with the bytes of all data
    /// frames so far, this one included; an error ends the body with that error instead of
    /// the frame.
    fn data(&mut self, total_bytes: u64) -> Result<(), axum::Error>;
}

/// `inner`'s frames, `observer` told of each data frame first. It forwards `size_hint` and
/// `is_end_stream`, so a `Content-Length` stays what it was; the observer is dropped with it
/// (when the body is sent, or when the client goes away first).
pub(crate) struct ObservedBody<O> {
    inner: Body,
    observer: O,
    /// Bytes of the data frames forwarded so far.
    total_bytes: u64,
}

impl<O> ObservedBody<O> {
    pub(crate) fn new(inner: Body, observer: O) -> Self {
        Self {
            inner,
            observer,
            total_bytes: 0,
        }
    }
}

impl<O: FrameObserver + Unpin> HttpBody for ObservedBody<O> {
    type Data = Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, axum::Error>>> {
        let frame = ready!(Pin::new(&mut self.inner).poll_frame(cx));
        if let Some(Ok(f)) = &frame
            && let Some(data) = f.data_ref()
        {
            self.total_bytes += data.len() as u64;
            let total_bytes = self.total_bytes;
            if let Err(e) = self.observer.data(total_bytes) {
                return Poll::Ready(Some(Err(e)));
            }
        }
        Poll::Ready(frame)
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}

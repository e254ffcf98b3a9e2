//! The admission step of the job routes (`service::admission` has the rules): the client's
//! slot and the memory permit before the body is read, the body metered as it arrives, and
//! the estimate refined once the body is known.

use std::net::SocketAddr;

use axum::body::Body;
use axum::extract::{ConnectInfo, Request};
use axum::http::header;

use crate::formats::MeshFormat;
use crate::pipeline::Task;
use crate::service::admission::estimate::{field_peak_bytes, peak_bytes};
use crate::service::admission::{JobHold, MemoryPermit, count_refusal};
use crate::service::http::observed_body::{FrameObserver, ObservedBody};
use crate::service::http::state::AppState;
use crate::service::problem::Problem;

/// The reservation grows in steps of at least this much while a body streams in, so that a
/// long body takes few atomic updates.
const GROWTH_STEP_BYTES: u64 = 1 << 20;

/// Admits a job request before its body is read: a slot among its client's jobs (429 beyond
/// `--max-queued-per-client`), then the memory of its declared body and its job's estimated
/// peak (`format`: the declared mesh format, `None` when it will be sniffed). The request comes
/// back with its body metered: a body longer than declared (or of no declared length) grows the
/// reservation as it arrives and fails the read once it no longer fits
/// ([`refused_or`] then gives the refusal's answer).
pub(super) fn admit(
    state: &AppState,
    request: Request,
    task: &Task,
    format: Option<MeshFormat>,
) -> Result<(Request, JobHold), Problem> {
    let client = client_of(state, &request);
    let client = state.admission.clients.enter(&client).inspect_err(|_| {
        count_refusal("client-queue-full");
    })?;
    let declared = request
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<u64>().ok())
        .unwrap_or(0);
    let per_byte = peak_bytes(task, format, 1 << 20) as f64 / (1 << 20) as f64;
    let memory = state
        .admission
        .memory
        .reserve(peak_bytes(task, format, declared))
        .map_err(|refusal| {
            count_refusal(refusal.reason());
            refusal.problem()
        })?;
    let (parts, body) = request.into_parts();
    let meter = Meter {
        permit: memory.clone(),
        per_byte,
    };
    let request = Request::from_parts(parts, Body::new(ObservedBody::new(body, meter)));
    Ok((request, JobHold { memory, client }))
}

/// The answer to a failed body read: the memory refusal that stopped it, if one did, else the
/// read's own problem.
pub(super) fn refused_or(hold: &JobHold, problem: Problem) -> Problem {
    match hold.memory.refusal() {
        Some(refusal) => {
            count_refusal(refusal.reason());
            refusal.problem()
        }
        None => problem,
    }
}

/// Refines a mesh job's reservation once its body is read and its format known (a sniffed
/// format's estimate is lower than the bound for any format).
pub(super) fn refine_mesh(hold: &JobHold, task: &Task, format: MeshFormat, body_bytes: usize) {
    hold.memory
        .shrink_to(peak_bytes(task, Some(format), body_bytes as u64));
}

/// Raises a field job's reservation to what its header declares; a refusal is the answer.
pub(super) fn refine_field(
    state: &AppState,
    hold: &JobHold,
    format: crate::pipeline::field::FieldFormat,
    body: &[u8],
) -> Result<(), Problem> {
    let max_values = state.config.max_field_values as u64;
    let Some(peak) = field_peak_bytes(format, body, max_values) else {
        return Ok(()); // an unreadable header: the job's reader refuses it
    };
    hold.memory.grow_to(peak).map_err(|refusal| {
        count_refusal(refusal.reason());
        refusal.problem()
    })
}

/// The client a request counts against: the configured `--client-header`'s value when the
/// request has it, else its source IP address (`unknown` without one, as in unit tests).
fn client_of(state: &AppState, request: &Request) -> String {
    if let Some(name) = &state.config.client_header
        && let Some(value) = request.headers().get(name.as_str())
    {
        return format!("header:{}", String::from_utf8_lossy(value.as_bytes()));
    }
    request
        .extensions()
        .get::<ConnectInfo<SocketAddr>>()
        .map_or_else(|| "unknown".into(), |c| c.0.ip().to_string())
}

/// What raises a request's permit as its body's bytes arrive (through an [`ObservedBody`]),
/// past what was reserved from the declared length; when the permit cannot grow, the read
/// fails (the permit remembers why).
struct Meter {
    permit: MemoryPermit,
    /// Estimated peak bytes per body byte (the body included).
    per_byte: f64,
}

impl FrameObserver for Meter {
    fn data(&mut self, arrived: u64) -> Result<(), axum::Error> {
        let needed = (arrived as f64 * self.per_byte).ceil() as u64;
        if needed > self.permit.bytes() {
            let step = (GROWTH_STEP_BYTES as f64 * self.per_byte) as u64;
            let wanted = needed.max(self.permit.bytes() + step);
            // Ask for a step ahead; when that does not fit, for exactly what is needed.
            let grown = self
                .permit
                .grow_to(wanted)
                .or_else(|_| self.permit.grow_to(needed));
            if let Err(refusal) = grown {
                self.permit.remember(refusal);
                return Err(axum::Error::new(
                    "the body no longer fits the server's memory budget",
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use std::collections::VecDeque;
    use std::pin::Pin;
    use std::task::{Context, Poll};

    use axum::body::Bytes;

    use super::*;
    use crate::service::admission::{MemoryBudget, Refusal};

    /// A body of these frames.
    struct Frames(VecDeque<Bytes>);

    impl futures_core::Stream for Frames {
        type Item = Result<Bytes, std::convert::Infallible>;

        fn poll_next(mut self: Pin<&mut Self>, _: &mut Context<'_>) -> Poll<Option<Self::Item>> {
            Poll::Ready(self.0.pop_front().map(Ok))
        }
    }

    fn metered(permit: &MemoryPermit, frames: usize) -> Body {
        let frames = Frames((0..frames).map(|_| Bytes::from(vec![0; 1000])).collect());
        let meter = Meter {
            permit: permit.clone(),
            per_byte: 2.0,
        };
        Body::new(ObservedBody::new(Body::from_stream(frames), meter))
    }

    /// Reads a metered body of `frames` frames, which has to fail, and says why the permit
    /// refused to grow.
    async fn refusal_reading(permit: &MemoryPermit, frames: usize) -> Option<Refusal> {
        let read = axum::body::to_bytes(metered(permit, frames), usize::MAX).await;
        assert!(read.is_err(), "{frames} frames were read");
        permit.refusal()
    }

    #[tokio::test]
    async fn a_body_grows_its_reservation_until_it_no_longer_fits() {
        let budget = MemoryBudget::new(10_000);
        // 5,000 bytes at 2 per byte fit exactly.
        let permit = budget.reserve(0).unwrap();
        let body = axum::body::to_bytes(metered(&permit, 5), usize::MAX).await;
        assert_eq!(body.unwrap().len(), 5000);
        assert_eq!((permit.bytes(), permit.refusal()), (10_000, None));
        drop(permit);
        // 6,000 could never fit: 413.
        let permit = budget.reserve(0).unwrap();
        assert!(matches!(
            refusal_reading(&permit, 6).await,
            Some(Refusal::NeverFits { needed: 12_000, .. })
        ));
        drop(permit);
        // With 5,000 held elsewhere, 3,000 do not fit now: 503.
        let other = budget.reserve(5000).unwrap();
        let permit = budget.reserve(0).unwrap();
        assert!(matches!(
            refusal_reading(&permit, 3).await,
            Some(Refusal::Busy { needed: 6000, .. })
        ));
        drop((other, permit));
        assert_eq!(budget.admitted(), 0);
    }
}

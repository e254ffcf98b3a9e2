//! The middleware of the router (`http::router` stacks them): request ids and
//! their trace spans, the access log, the declared-length body limit, the accepted
//! `Content-Encoding`s of a request body, `Connection: close` after errors, request metrics and
//! the panic answer.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use axum::body::Body;
use axum::extract::{MatchedPath, Request, State};
use axum::http::{HeaderValue, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use tower_http::request_id::{MakeRequestId, RequestId};

use super::observed_body::{FrameObserver, ObservedBody};
use crate::service::problem::Problem;

/// The trace span of a request: its method, URI and request id.
pub(super) fn request_span(request: &Request) -> tracing::Span {
    let id = request
        .headers()
        .get("x-request-id")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    tracing::info_span!(
        "request",
        method = %request.method(),
        uri = %request.uri(),
        request_id = %id
    )
}

/// Request ids: a process-wide counter, `<process start in hex>-<n>`.
#[derive(Clone, Default)]
pub(super) struct CounterId;

impl MakeRequestId for CounterId {
    fn make_request_id<B>(&mut self, _: &axum::http::Request<B>) -> Option<RequestId> {
        static NEXT: AtomicU64 = AtomicU64::new(1);
        static PREFIX: OnceLock<String> = OnceLock::new();
        let prefix = PREFIX.get_or_init(|| {
            let t = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            format!("{t:x}")
        });
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        HeaderValue::from_str(&format!("{prefix}-{n}"))
            .ok()
            .map(RequestId::new)
    }
}

/// Refuses a body whose declared `Content-Length` is above the limit before any of it is read
/// (and before `100 Continue` is sent); `DefaultBodyLimit` alone answers only once the limit's
/// worth of bytes has arrived.
pub(super) async fn refuse_declared_oversize(
    State(limit): State<usize>,
    request: Request,
    next: Next,
) -> Response {
    let declared = request
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<u64>().ok());
    match declared {
        Some(length) if length > limit as u64 => Problem::payload_too_large(limit).into_response(),
        _ => next.run(request).await,
    }
}

/// The request `Content-Encoding`s the router decodes (tower-http's request decompression,
/// under the same body limit as a plain body, counted in decoded bytes).
pub const REQUEST_CONTENT_ENCODINGS: [&str; 2] = ["gzip", "identity"];

/// A request body in another `Content-Encoding` than one gzip layer (or identity) is a 415
/// `unsupported-content-encoding` naming the accepted ones: never parsed as if plain. The
/// header is normalised for the decoder, which matches the exact value `gzip` only: names
/// compared without case, `identity` entries dropped.
pub(super) async fn refuse_unknown_content_encoding(mut request: Request, next: Next) -> Response {
    if !request.headers().contains_key(header::CONTENT_ENCODING) {
        return next.run(request).await;
    }
    let codings: Vec<String> = request
        .headers()
        .get_all(header::CONTENT_ENCODING)
        .iter()
        .flat_map(|v| v.to_str().unwrap_or("?").split(','))
        .map(|coding| coding.trim().to_ascii_lowercase())
        .filter(|coding| !coding.is_empty() && coding != "identity")
        .collect();
    match codings.as_slice() {
        [] => {
            request.headers_mut().remove(header::CONTENT_ENCODING);
        }
        [gzip] if gzip == "gzip" || gzip == "x-gzip" => {
            request
                .headers_mut()
                .insert(header::CONTENT_ENCODING, HeaderValue::from_static("gzip"));
        }
        _ => {
            let coding = codings.join(", ");
            return Problem::new(
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "unsupported-content-encoding",
                "Unsupported content encoding",
                format!(
                    "the request body's Content-Encoding `{coding}` is not decoded here; send \
                     it as one layer of gzip or uncompressed"
                ),
            )
            .with("content_encoding", coding)
            .with("supported", REQUEST_CONTENT_ENCODINGS)
            .into_response();
        }
    }
    next.run(request).await
}

/// An error answer to a request with a body says `Connection: close`: the handler may have
/// answered before reading the body (a 413 from the declared length, a bad parameter, an
/// unsupported type, a 408), and hyper then closes the connection rather than read the rest.
/// Without the header a client may already have sent its next request on the connection it
/// believes kept alive, and sees it fail (reqwest: `IncompleteMessage`).
pub(super) async fn close_after_errors(request: Request, next: Next) -> Response {
    let with_body = request
        .headers()
        .get(header::CONTENT_LENGTH)
        .is_some_and(|v| v.as_bytes() != b"0")
        || request.headers().contains_key(header::TRANSFER_ENCODING);
    let mut response = next.run(request).await;
    let status = response.status();
    if with_body && (status.is_client_error() || status.is_server_error()) {
        response
            .headers_mut()
            .insert(header::CONNECTION, HeaderValue::from_static("close"));
    }
    response
}

/// The route of a request for logs and metrics: the matched path pattern
/// (`/v1/jobs/{id}`), or `unmatched`.
fn route_of(request: &Request) -> String {
    request
        .extensions()
        .get::<MatchedPath>()
        .map(|p| p.as_str().to_string())
        .unwrap_or_else(|| "unmatched".into())
}

/// The access log: one `info` event per request, target `beltrami::access`, written once its
/// response body has been sent (or dropped, when the client goes away first) with the method,
/// route, status, body bytes sent (after compression), duration from arrival in milliseconds and
/// request id.
pub(super) async fn access_log(request: Request, next: Next) -> Response {
    let start = Instant::now();
    let method = request.method().clone();
    let route = route_of(&request);
    let request_id = request
        .headers()
        .get("x-request-id")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string();
    let response = next.run(request).await;
    let status = response.status();
    response.map(|inner| {
        let entry = AccessEntry {
            start,
            method,
            route,
            status,
            request_id,
            bytes: 0,
        };
        Body::new(ObservedBody::new(inner, entry))
    })
}

/// What the access log says of a request, written when the response body is dropped (sent,
/// or abandoned by the client): the body's [`ObservedBody`] counts `bytes`.
struct AccessEntry {
    start: Instant,
    method: Method,
    route: String,
    status: StatusCode,
    request_id: String,
    /// Body bytes sent so far (after compression).
    bytes: u64,
}

impl FrameObserver for AccessEntry {
    fn data(&mut self, total_bytes: u64) -> Result<(), axum::Error> {
        self.bytes = total_bytes;
        Ok(())
    }
}

impl Drop for AccessEntry {
    fn drop(&mut self) {
        tracing::info!(
            target: "beltrami::access",
            method = %self.method,
            route = %self.route,
            status = self.status.as_u16(),
            bytes = self.bytes,
            duration_ms = %format_args!("{:.3}", self.start.elapsed().as_secs_f64() * 1e3),
            request_id = %self.request_id,
            "request"
        );
    }
}

pub(super) async fn record_metrics(request: Request, next: Next) -> Response {
    let route = route_of(&request);
    let method = request.method().as_str().to_string();
    let start = Instant::now();
    let response = next.run(request).await;
    let status = response.status().as_u16().to_string();
    metrics::counter!(
        "beltrami_http_requests_total",
        "method" => method.clone(),
        "route" => route.clone(),
        "status" => status
    )
    .increment(1);
    metrics::histogram!(
        "beltrami_http_request_duration_seconds",
        "method" => method,
        "route" => route
    )
    .record(start.elapsed().as_secs_f64());
    response
}

pub(super) fn panic_response(_: Box<dyn std::any::Any + Send + 'static>) -> Response {
    Problem::internal("the server failed while handling this request").into_response()
}

//! The HTTP edge: axum router, middleware, handlers, wire types and the OpenAPI document.
//!
//! Middleware, outermost first: request id (`X-Request-Id`, a client's own is kept and echoed),
//! trace spans, CORS (exposing `Location`, `Retry-After`, `X-Request-Id`, `Content-Location`),
//! gzip compression, request metrics, panic -> problem 500, and `DefaultBodyLimit` set to the
//! configured limit (axum's extractors otherwise stop at 2 MB).

pub mod dto;
pub mod negotiate;
pub mod openapi;
pub mod routes;

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::Instant;

use axum::Router;
use axum::extract::{DefaultBodyLimit, MatchedPath, Request};
use axum::http::{HeaderName, HeaderValue, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use metrics_exporter_prometheus::{Matcher, PrometheusBuilder, PrometheusHandle};
use tower::ServiceBuilder;
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::compression::CompressionLayer;
use tower_http::cors::{Any, CorsLayer};
use tower_http::request_id::{
    MakeRequestId, PropagateRequestIdLayer, RequestId, SetRequestIdLayer,
};
use tower_http::trace::TraceLayer;

use crate::service::config::ServiceConfig;
use crate::service::jobs::JobManager;
use crate::service::problem::Problem;

/// Shared by every handler.
#[derive(Clone)]
pub struct AppState {
    pub config: Arc<ServiceConfig>,
    pub jobs: JobManager,
    pub metrics: PrometheusHandle,
}

/// The process-wide Prometheus recorder (metrics' recorder is global; servers started in one
/// process, as in the tests, share it).
pub fn metrics_handle() -> PrometheusHandle {
    static HANDLE: OnceLock<PrometheusHandle> = OnceLock::new();
    HANDLE
        .get_or_init(|| {
            let builder = PrometheusBuilder::new()
                .set_buckets_for_metric(
                    Matcher::Suffix("seconds".into()),
                    &[
                        0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0,
                        300.0,
                    ],
                )
                .expect("static buckets are valid");
            let recorder = builder.build_recorder();
            let handle = recorder.handle();
            // Fails only if another recorder was installed first; the handle then stays empty.
            let _ = metrics::set_global_recorder(recorder);
            handle
        })
        .clone()
}

/// Request ids: a process-wide counter, `<process start in hex>-<n>`.
#[derive(Clone, Default)]
struct CounterId;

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
async fn refuse_declared_oversize(
    axum::extract::State(limit): axum::extract::State<usize>,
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

/// An error answer to a request with a body says `Connection: close`: the handler may have
/// answered before reading the body (a 413 from the declared length, a bad parameter, an
/// unsupported type, a 408), and hyper then closes the connection rather than read the rest.
/// Without the header a client may already have sent its next request on the connection it
/// believes kept alive, and sees it fail (reqwest: `IncompleteMessage`).
async fn close_after_errors(request: Request, next: Next) -> Response {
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

async fn record_metrics(request: Request, next: Next) -> Response {
    let route = request
        .extensions()
        .get::<MatchedPath>()
        .map(|p| p.as_str().to_string())
        .unwrap_or_else(|| "unmatched".into());
    let method = request.method().as_str().to_string();
    let start = Instant::now();
    let response = next.run(request).await;
    let status = response.status().as_u16().to_string();
    metrics::counter!("beltrami_http_requests_total", "method" => method.clone(), "route" => route.clone(), "status" => status).increment(1);
    metrics::histogram!("beltrami_http_request_duration_seconds", "method" => method, "route" => route)
        .record(start.elapsed().as_secs_f64());
    response
}

fn panic_response(_: Box<dyn std::any::Any + Send + 'static>) -> Response {
    Problem::internal("the server failed while handling this request").into_response()
}

/// The whole application.
pub fn router(state: AppState) -> Router {
    let x_request_id = HeaderName::from_static("x-request-id");
    let cors = CorsLayer::new()
        .allow_origin(Any)
        .allow_methods(Any)
        .allow_headers(Any)
        .expose_headers([
            header::LOCATION,
            header::RETRY_AFTER,
            header::CONTENT_LOCATION,
            x_request_id.clone(),
            HeaderName::from_static("preference-applied"),
        ]);
    let body_limit = state.config.body_limit_bytes;
    Router::new()
        .route("/v1/curvature", post(routes::post_curvature))
        .route("/v1/smooth", post(routes::post_smooth))
        .route("/v1/fields/curvature", post(routes::post_field_curvature))
        .route("/v1/fields/smooth", post(routes::post_field_smooth))
        .route("/v1/jobs/{id}", get(routes::get_job).delete(routes::delete_job))
        .route("/v1/jobs/{id}/result", get(routes::get_result))
        .route("/healthz", get(routes::healthz))
        .route("/readyz", get(routes::readyz))
        .route("/metrics", get(routes::metrics_text))
        .route("/openapi.json", get(routes::openapi_json))
        .route("/docs", get(routes::docs_page))
        .fallback(routes::not_found_fallback)
        .method_not_allowed_fallback(routes::method_not_allowed)
        .layer(
            ServiceBuilder::new()
                .layer(SetRequestIdLayer::new(x_request_id.clone(), CounterId))
                .layer(TraceLayer::new_for_http().make_span_with(|request: &axum::http::Request<_>| {
                    let id = request
                        .headers()
                        .get("x-request-id")
                        .and_then(|v| v.to_str().ok())
                        .unwrap_or("");
                    tracing::info_span!("request", method = %request.method(), uri = %request.uri(), request_id = %id)
                }))
                .layer(PropagateRequestIdLayer::new(x_request_id))
                .layer(cors)
                .layer(CompressionLayer::new())
                .layer(middleware::from_fn(record_metrics))
                .layer(middleware::from_fn(close_after_errors))
                .layer(CatchPanicLayer::custom(panic_response))
                .layer(middleware::from_fn_with_state(body_limit, refuse_declared_oversize))
                .layer(DefaultBodyLimit::max(body_limit)),
        )
        .with_state(state)
}

//! The HTTP edge: the axum router ([`router`], here), middleware, handlers, wire types and the
//! OpenAPI document.
//!
//! - [`state`]: [`AppState`], what every handler shares;
//! - [`middleware`]: request ids, the access log, body limits, `Connection: close` after
//!   errors, metrics; [`observed_body`]: the body wrapper the access log and the admission
//!   meter observe frames through;
//! - [`routes`]: the handlers;
//! - [`negotiate`]: `Accept` and `Prefer`; [`content_type`]: the upload's format;
//!   [`mistakes`]: the hints for the classic upload mistakes (empty, `curl -d`, mismatch);
//! - [`query`]: the query parsers, one file per route;
//! - [`dto`]: the wire types; [`openapi`]: the document derived from the handlers;
//! - [`result_stream`]: a result rendered on the compute pool straight into its response.
//!
//! Middleware, outermost first: request id (`X-Request-Id`, a client's own is kept and echoed),
//! trace spans, the access log (one `info` line per request, target `beltrami::access`), CORS
//! (exposing `Location`, `Retry-After`, `X-Request-Id`, `Content-Location`,
//! `Preference-Applied` and the plot's `Beltrami-Plot-*`), response compression (zstd or gzip
//! on blocking threads, [`compression`]), request metrics, panic -> problem 500, the
//! declared-length 413, the request `Content-Encoding` check (gzip or identity, else 415),
//! gzip request decoding, and
//! `DefaultBodyLimit` set to the configured limit in decoded bytes (axum's extractors
//! otherwise stop at 2 MB).

pub mod compression;
pub mod content_type;
pub mod dto;
mod middleware;
pub mod mistakes;
pub mod negotiate;
mod observed_body;
pub mod openapi;
pub mod query;
mod result_stream;
pub mod routes;
mod state;

use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::http::{HeaderName, header};
use axum::routing::{get, post};
use tower::ServiceBuilder;
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::cors::{Any, CorsLayer};
use tower_http::decompression::RequestDecompressionLayer;
use tower_http::request_id::{PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::trace::TraceLayer;

use self::middleware::{
    CounterId, access_log, close_after_errors, panic_response, record_metrics,
    refuse_declared_oversize, refuse_unknown_content_encoding, request_span,
};
use self::openapi::root;
use self::routes::curvature::post_curvature;
use self::routes::fields::{post_field_curvature, post_field_smooth};
pub use self::routes::job_codec;
use self::routes::jobs::{delete_job, get_job, get_result};
use self::routes::meta::{
    docs_page, healthz, method_not_allowed, metrics_text, not_found_fallback, readyz,
};
use self::routes::operators::post_operators;
use self::routes::smooth::post_smooth;
use self::routes::viewer::{viewer_file, viewer_page, viewer_slash};
pub use self::state::{AppState, metrics_handle};

/// The whole application.
pub fn router(state: AppState) -> Router {
    let x_request_id = HeaderName::from_static("x-request-id");
    let cors = CorsLayer::new()
        .allow_origin(Any)
        .allow_methods(Any)
        .allow_headers(Any)
        .expose_headers(
            [
                header::LOCATION,
                header::RETRY_AFTER,
                header::CONTENT_LOCATION,
                x_request_id.clone(),
                HeaderName::from_static("preference-applied"),
            ]
            .into_iter()
            .chain(routes::PLOT_HEADERS.map(HeaderName::from_static))
            .chain([HeaderName::from_static(routes::MISSING_IMAGES_HEADER)])
            .collect::<Vec<_>>(),
        );
    let body_limit = state.config.body_limit_bytes;
    Router::new()
        .route("/v1/curvature", post(post_curvature))
        .route("/v1/smooth", post(post_smooth))
        .route("/v1/fields/curvature", post(post_field_curvature))
        .route("/v1/fields/smooth", post(post_field_smooth))
        .route("/v1/operators", post(post_operators))
        .route("/v1/jobs/{id}", get(get_job).delete(delete_job))
        .route("/v1/jobs/{id}/result", get(get_result))
        .route("/healthz", get(healthz))
        .route("/readyz", get(readyz))
        .route("/metrics", get(metrics_text))
        .route("/openapi.json", get(openapi::openapi_json))
        .route("/docs", get(docs_page))
        .route("/", get(root))
        .route("/viewer", get(viewer_page))
        .route("/viewer/", get(viewer_slash))
        .route("/viewer/{*file}", get(viewer_file))
        .fallback(not_found_fallback)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(
            ServiceBuilder::new()
                .layer(SetRequestIdLayer::new(x_request_id.clone(), CounterId))
                .layer(TraceLayer::new_for_http().make_span_with(request_span))
                .layer(PropagateRequestIdLayer::new(x_request_id))
                .layer(axum::middleware::from_fn(access_log))
                .layer(cors)
                .layer(axum::middleware::from_fn(compression::compress_responses))
                .layer(axum::middleware::from_fn(record_metrics))
                .layer(axum::middleware::from_fn(close_after_errors))
                .layer(CatchPanicLayer::custom(panic_response))
                .layer(axum::middleware::from_fn_with_state(
                    body_limit,
                    refuse_declared_oversize,
                ))
                .layer(axum::middleware::from_fn(refuse_unknown_content_encoding))
                // A gzip body is decoded as it is read; the body limit below counts the
                // decoded bytes, so a compression bomb is a 413 like any large body.
                .layer(RequestDecompressionLayer::new())
                .layer(DefaultBodyLimit::max(body_limit)),
        )
        .with_state(state)
}

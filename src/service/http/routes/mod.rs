//! The handlers, one file per resource, and the router that maps paths to them.
//!
//! - [`curvature`], [`smooth`], [`fields`]: the four job routes (`POST`), each a thin call of
//!   [`submit`]'s one flow with the route's query parser and representations;
//! - [`jobs`]: a job's state, result and cancellation;
//! - [`meta`]: health, readiness, metrics, the `/docs` page, unknown paths and methods (the
//!   `/openapi.json` route is [`super::openapi`]'s);
//! - [`upload`] reads bodies, [`answer`] writes a job's 202, result or problem.
//!
//! To add a route: its handler and `#[utoipa::path]` in the resource's file, a `.route` below,
//! and its path in [`super::openapi::ApiDoc`].

mod answer;
pub mod curvature;
pub mod fields;
pub mod jobs;
pub mod meta;
pub mod smooth;
mod submit;
mod upload;

use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::http::{HeaderName, header};
use axum::routing::{get, post};
use tower::ServiceBuilder;
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::compression::CompressionLayer;
use tower_http::cors::{Any, CorsLayer};
use tower_http::request_id::{PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::trace::TraceLayer;

use self::curvature::post_curvature;
use self::fields::{post_field_curvature, post_field_smooth};
use self::jobs::{delete_job, get_job, get_result};
use self::meta::{
    docs_page, healthz, method_not_allowed, metrics_text, not_found_fallback, readyz,
};
use self::smooth::post_smooth;
use super::middleware::{
    CounterId, close_after_errors, panic_response, record_metrics, refuse_declared_oversize,
    request_span,
};
use super::openapi;
use super::state::AppState;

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
        .route("/v1/curvature", post(post_curvature))
        .route("/v1/smooth", post(post_smooth))
        .route("/v1/fields/curvature", post(post_field_curvature))
        .route("/v1/fields/smooth", post(post_field_smooth))
        .route("/v1/jobs/{id}", get(get_job).delete(delete_job))
        .route("/v1/jobs/{id}/result", get(get_result))
        .route("/healthz", get(healthz))
        .route("/readyz", get(readyz))
        .route("/metrics", get(metrics_text))
        .route("/openapi.json", get(openapi::openapi_json))
        .route("/docs", get(docs_page))
        .fallback(not_found_fallback)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(
            ServiceBuilder::new()
                .layer(SetRequestIdLayer::new(x_request_id.clone(), CounterId))
                .layer(TraceLayer::new_for_http().make_span_with(request_span))
                .layer(PropagateRequestIdLayer::new(x_request_id))
                .layer(cors)
                .layer(CompressionLayer::new())
                .layer(axum::middleware::from_fn(record_metrics))
                .layer(axum::middleware::from_fn(close_after_errors))
                .layer(CatchPanicLayer::custom(panic_response))
                .layer(axum::middleware::from_fn_with_state(
                    body_limit,
                    refuse_declared_oversize,
                ))
                .layer(DefaultBodyLimit::max(body_limit)),
        )
        .with_state(state)
}

//! The service's own routes: `/healthz`, `/readyz`, `/metrics`, `/docs`, and the answers to
//! unknown paths and methods.

use axum::Json;
use axum::extract::{Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

use crate::service::http::dto::Health;
use crate::service::http::state::AppState;
use crate::service::jobs::{SHUTDOWN_RETRY_AFTER_S, STORE_RETRY_AFTER_S};
use crate::service::problem::Problem;

/// Liveness: 200 while the process serves requests.
#[utoipa::path(
    get,
    path = "/healthz",
    tag = "service",
    responses((status = 200, description = "Alive", body = Health))
)]
pub async fn healthz() -> Json<Health> {
    Json(Health {
        status: "ok".into(),
    })
}

/// Readiness: 200 when taking work, 503 while draining for shutdown (with the `Retry-After`
/// of the `shutting-down` problems) or while the job store's database is unreachable
/// (`--database-url`; status `store-unavailable`, with the `Retry-After` of the
/// `store-unavailable` problems).
#[utoipa::path(
    get,
    path = "/readyz",
    tag = "service",
    responses(
        (status = 200, description = "Ready", body = Health),
        (
            status = 503,
            description = "Draining (status `draining`), or the job store's database unreachable \
                           (status `store-unavailable`)",
            body = Health,
            headers(
                (
                    "Retry-After" = u64,
                    description = "Seconds, as on the `shutting-down` problems of the POST routes"
                ),
            )
        ),
    )
)]
pub async fn readyz(State(state): State<AppState>) -> Response {
    if state.jobs.is_draining() {
        (
            StatusCode::SERVICE_UNAVAILABLE,
            [(
                header::RETRY_AFTER,
                HeaderValue::from(SHUTDOWN_RETRY_AFTER_S),
            )],
            Json(Health {
                status: "draining".into(),
            }),
        )
            .into_response()
    } else if !state.jobs.store_reachable().await {
        (
            StatusCode::SERVICE_UNAVAILABLE,
            [(header::RETRY_AFTER, HeaderValue::from(STORE_RETRY_AFTER_S))],
            Json(Health {
                status: "store-unavailable".into(),
            }),
        )
            .into_response()
    } else {
        Json(Health {
            status: "ok".into(),
        })
        .into_response()
    }
}

/// Prometheus metrics: `beltrami_http_requests_total{method,route,status}`,
/// `beltrami_http_request_duration_seconds{method,route}`, `beltrami_job_duration_seconds{outcome}`,
/// `beltrami_queue_depth`, `beltrami_vertices_processed_total`.
#[utoipa::path(
    get,
    path = "/metrics",
    tag = "service",
    responses(
        (
            status = 200,
            description = "Prometheus text exposition format 0.0.4",
            body = String,
            content_type = "text/plain; version=0.0.4"
        ),
    )
)]
pub async fn metrics_text(State(state): State<AppState>) -> Response {
    metrics::gauge!("beltrami_queue_depth").set(state.jobs.queue_depth() as f64);
    metrics::gauge!("beltrami_result_bytes").set(state.jobs.result_bytes() as f64);
    metrics::gauge!("beltrami_promised_result_bytes")
        .set(state.jobs.promised_result_bytes() as f64);
    metrics::gauge!("beltrami_reserved_result_bytes")
        .set(state.jobs.reserved_result_bytes() as f64);
    state.metrics.run_upkeep();
    let mut response = state.metrics.render().into_response();
    response.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/plain; version=0.0.4; charset=utf-8"),
    );
    response
}

/// The page at `/docs`: this reference as self-contained HTML (see the file's header).
const DOCS_HTML: &str = include_str!("../docs.html");

/// This reference as a web page.
///
/// Self-contained HTML whose inline script fetches
/// `/openapi.json` and renders every route, parameter (type, default, example), request and
/// response media type, header, schema and problem type. It loads nothing from any other host;
/// its `Content-Security-Policy` allows only inline script and style and requests to this
/// server.
#[utoipa::path(
    get,
    path = "/docs",
    tag = "service",
    responses(
        (
            status = 200,
            description = "The HTML page",
            body = String,
            content_type = "text/html; charset=utf-8",
            headers(
                (
                    "Content-Security-Policy" = String,
                    description = "`default-src 'none'; script-src 'unsafe-inline'; style-src \
                                   'unsafe-inline'; connect-src 'self'; ...`"
                ),
            )
        ),
    )
)]
pub async fn docs_page() -> Response {
    let mut response = DOCS_HTML.into_response();
    let h = response.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/html; charset=utf-8"),
    );
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(
            "default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; \
             connect-src 'self'; img-src 'self' data:; base-uri 'none'; form-action 'none'; \
             frame-ancestors 'none'",
        ),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    response
}

pub(crate) async fn not_found_fallback(request: Request) -> Problem {
    Problem::not_found(format!(
        "no route for {} {}",
        request.method(),
        request.uri().path()
    ))
}

pub(crate) async fn method_not_allowed(request: Request) -> Problem {
    Problem::new(
        StatusCode::METHOD_NOT_ALLOWED,
        "method-not-allowed",
        "Method not allowed",
        format!(
            "{} is not allowed on {}",
            request.method(),
            request.uri().path()
        ),
    )
}

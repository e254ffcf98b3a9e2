//! The HTTP edge: axum router, middleware, handlers, wire types and the OpenAPI document.
//!
//! - [`state`]: [`AppState`], what every handler shares;
//! - [`middleware`]: request ids, body limits, `Connection: close` after errors, metrics;
//! - [`routes`]: the handlers;
//! - [`negotiate`]: `Accept` and `Prefer`; [`content_type`]: the upload's format;
//! - [`query`]: the query parsers, one file per route;
//! - [`dto`]: the wire types; [`openapi`]: the document derived from the handlers.
//!
//! Middleware, outermost first: request id (`X-Request-Id`, a client's own is kept and echoed),
//! trace spans, CORS (exposing `Location`, `Retry-After`, `X-Request-Id`, `Content-Location`),
//! gzip compression, request metrics, panic -> problem 500, and `DefaultBodyLimit` set to the
//! configured limit (axum's extractors otherwise stop at 2 MB).

pub mod content_type;
pub mod dto;
mod middleware;
pub mod negotiate;
pub mod openapi;
pub mod query;
pub mod routes;
mod state;

pub use self::routes::router;
pub use self::state::{AppState, metrics_handle};

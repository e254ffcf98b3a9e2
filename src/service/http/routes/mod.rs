//! The handlers, one file per resource (`http::router` maps the paths to them).
//!
//! - [`curvature`], [`smooth`], [`fields`], [`operators`]: the five job routes (`POST`), each a
//!   thin call of [`submit`]'s one flow with the route's query parser and representations;
//! - [`jobs`]: a job's state, result and cancellation;
//! - [`meta`]: health, readiness, metrics, the `/docs` page, unknown paths and methods (the
//!   `/openapi.json` route is `http::openapi`'s);
//! - [`viewer`]: the browser viewer at `/viewer` (its embedded files) and the root `/`;
//! - [`admit`] admits a job request (client bound, memory) before its body is read, [`upload`]
//!   reads bodies, [`answer`] writes a job's 202, result or problem; [`stored`] is a durable
//!   store's side: the codec that re-parses recorded jobs and renders their stored results
//!   ([`answer`] streams them); [`idempotency`] reads `Idempotency-Key` and fingerprints the
//!   request; [`problems`] declares the problem answers each job route documents.
//!
//! To add a route: its handler and `#[utoipa::path]` in the resource's file, a `.route` in
//! `http::router`, and its path in `http::openapi::ApiDoc` (a job route also a row in
//! `http::openapi::JOB_ROUTES`, which writes its request body from the route's `UPLOAD`
//! description).

mod admit;
mod answer;
pub mod curvature;
pub mod fields;
mod idempotency;
pub mod jobs;
pub mod meta;
pub mod operators;
mod problems;
pub mod smooth;
mod stored;
mod submit;
mod upload;
pub mod viewer;

pub(crate) use answer::{MISSING_IMAGES_HEADER, PLOT_HEADERS};
pub use stored::job_codec;

//! The real server, started in-process on 127.0.0.1:0 with `service::run`, driven with reqwest:
//! the harness in `support`, the tests one file per topic.

mod support;

mod complexes;
mod connections;
mod crash;
mod curvature;
mod docs_openapi;
mod durable;
mod encoding;
mod fields;
mod gltf;
mod idempotency;
mod jobs;
mod operating;
mod plots;
mod requests;
mod shutdown;
mod smooth;
mod uploads;
mod viewer;

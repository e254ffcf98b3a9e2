//! The real server, started in-process on 127.0.0.1:0 with `service::run`, driven with reqwest:
//! the harness in `support` (also what the CLI and client tests share with these), the tests
//! one file per topic.

pub(crate) mod support;

mod admission;
mod complexes;
mod compression;
mod connections;
mod crash;
mod curvature;
mod docs_openapi;
mod durable;
mod encoding;
mod estimators;
mod fields;
mod gltf;
mod idempotency;
mod jobs;
mod operating;
mod operators;
mod plots;
mod replicas;
mod requests;
mod shutdown;
mod smooth;
mod uploads;
mod viewer;

//! The integration-test binary: drives the real `beltrami` executable (and, with the service,
//! the real server) the way users do.

mod cli;
mod clients;
mod defaults;
mod service;
mod tidy;

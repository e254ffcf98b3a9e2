//! The integration-test binary: drives the real `beltrami` executable (and, with the service,
//! the real server) the way users do.

/// The binary's allocator, so that the in-process server of the service tests runs on it too.
#[cfg(target_os = "linux")]
#[global_allocator]
static ALLOCATOR: beltrami::large_pages::LargePageAlloc = beltrami::large_pages::LargePageAlloc;

mod cli;
mod service;

//! The integration-test binary: drives the real `beltrami` executable (and, with the service,
//! the real server) the way users do.

/// The binary's allocator, so that the in-process server of the service tests runs on it too
/// (the large-page path only where a test sets `BELTRAMI_LARGE_PAGES=1`).
#[cfg(target_os = "linux")]
#[global_allocator]
static ALLOCATOR: beltrami::large_pages::LargePageAlloc = beltrami::large_pages::LargePageAlloc;

mod cli;
mod defaults;
mod service;
mod tidy;

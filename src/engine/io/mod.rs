//! Mesh readers: bytes in, meshes out; the engine never opens a file or URL.
//!
//! Callers (the CLI, the HTTP service, tests) obtain the bytes themselves and hand them over
//! together with explicit size limits, so that a reader can reject oversized input before it
//! allocates for it.

pub mod obj;

//! Beltrami: the discrete differential-geometry operators of Meyer, Desbrun, Schröder and Barr
//! (2002) as a library, a command-line tool and an HTTP service.
//!
//! Layout: [`engine`] is pure geometry on plain arrays (no I/O, no serialisation, no HTTP);
//! [`formats`] reads and writes every file format; [`pipeline`] is the read -> compute ->
//! render step both front ends share; [`cli`] (the file subcommands) and [`service`] (the HTTP
//! service and its job pool) are the front ends, which never import each other. The engine
//! never imports the layers above it (ARCHITECTURE.md).

// The engine writes `!(x > 0.0)` on purpose: NaN must take the failure branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Index loops over parallel per-vertex arrays read more clearly in tests than zipped iterators.
#![cfg_attr(test, allow(clippy::needless_range_loop))]

pub mod cli;
pub mod engine;
pub mod formats;
pub mod pipeline;
pub mod service;

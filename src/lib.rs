//! Beltrami: the discrete differential-geometry operators of Meyer, Desbrun, Schröder and Barr
//! (2002) as a library, a command-line tool and an HTTP service.
//!
//! Layout: [`engine`] is pure geometry on plain arrays (no I/O beyond bytes-to-mesh parsing, no
//! HTTP); [`formats`] reads and writes client formats that need serialisation libraries (JSON,
//! NumPy, glTF output); [`service`] is the HTTP service and its job pool; [`cli`] is the
//! command-line front end. The engine never imports the layers above it.

// The engine writes `!(x > 0.0)` on purpose: NaN must take the failure branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Index loops over parallel per-vertex arrays read more clearly in tests than zipped iterators.
#![cfg_attr(test, allow(clippy::needless_range_loop))]

pub mod cli;
pub mod engine;
pub mod formats;
pub mod service;

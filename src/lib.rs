//! Beltrami: the discrete differential-geometry operators of Meyer, Desbrun, Schröder and Barr
//! (2002) as a library, a command-line tool and (later) an HTTP service.
//!
//! Layout: [`engine`] is pure geometry on plain arrays (no I/O beyond bytes-to-mesh parsing, no
//! HTTP); [`output`] writes engine results in client formats; [`cli`] is the command-line front
//! end. The engine never imports the layers above it.

pub mod cli;
pub mod engine;
pub mod output;

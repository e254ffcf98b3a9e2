//! STL: [`read`] (ASCII and binary) and [`write`] (binary).

pub mod read;
pub mod write;

pub use read::read_stl;
pub use write::*;

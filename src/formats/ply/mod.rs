//! PLY: [`read`] (ASCII, binary little and big endian) and [`write`].

pub mod read;
pub mod write;

pub use read::read_ply;
pub use write::*;

//! OFF: [`read`] and [`write`].

pub mod read;
pub mod write;

pub use read::read_off;
pub use write::*;

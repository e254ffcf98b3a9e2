//! PLY: [`read`] (ASCII, binary little and big endian), [`write`] (a mesh) and [`rewrite`] (an
//! input PLY with new positions and normals, every other byte kept).

pub mod read;
pub mod rewrite;
pub mod write;

pub use read::read_ply;
pub use rewrite::rewrite_ply_positions;
pub use write::*;

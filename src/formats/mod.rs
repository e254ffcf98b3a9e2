//! Every client format, read and written, above the engine: one module per format with its
//! reader and writer side by side ([`obj`], [`ply`], [`stl`], [`off`], [`json`], [`gltf`],
//! [`npy`], [`png`]), the one `.npz` writer ([`npz`]), the sparse operator matrices ([`sparse`]:
//! scipy's CSR `.npz`, COO JSON, MatrixMarket), and what they share: [`read`] (formats,
//! limits, the located [`ReadError`]), [`write`] (the writers' checks and [`MeshWriteError`]),
//! [`sniff`] (the format from the bytes) and [`dispatch`] ([`read_mesh`], [`read_document`] and
//! [`write_mesh`] for every format).
//!
//! Everything here reads or writes engine types; the mapping from welded to input vertices
//! happens here, so every array comes out in the client's own vertex order. Readers take bytes
//! and explicit limits, never a path or URL.

pub mod dispatch;
pub mod gltf;
pub mod json;
pub mod npy;
pub mod npz;
pub mod obj;
pub mod off;
pub mod ply;
pub mod png;
pub mod quantities;
pub mod read;
pub mod sniff;
pub mod sparse;
pub mod stl;
#[cfg(test)]
pub(crate) mod test_support;
pub(crate) mod text;
pub mod write;

pub use dispatch::{MeshDocument, read_document, read_mesh, write_mesh};
pub use quantities::Quantity;
pub use read::*;
pub use write::MeshWriteError;

//! Client formats above the engine: the JSON curvature result, the JSON mesh input, NumPy
//! `.npz` and glTF output. Everything here reads or writes engine types; the mapping from welded
//! to input vertices happens here, so every array comes out in the client's own vertex order.
//! (Pure binary/text mesh parsers that need no serialisation library live in `engine::io`.)

pub mod gltf;
pub mod json;
pub mod json_mesh;
pub mod npz;
pub mod obj;
pub mod quantities;

pub use quantities::Quantity;

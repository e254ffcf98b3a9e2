//! Client formats above the engine: the JSON curvature result, the JSON mesh input, NumPy
//! `.npz` and glTF output, and the mesh writers that give a smoothed mesh back in the client's
//! own format (`mesh_out`: OBJ, PLY, STL, OFF, JSON mesh, GLB; `gltf_positions`: a glTF
//! input with new positions). Everything here reads or writes engine types; the mapping from
//! welded to input vertices happens here, so every array comes out in the client's own vertex
//! order. (Pure binary/text mesh parsers that need no serialisation library live in
//! `engine::io`.)

pub mod gltf;
pub mod gltf_positions;
pub mod json;
pub mod json_mesh;
pub mod mesh_out;
pub mod npz;
pub mod obj;
pub mod off;
pub mod ply;
pub mod quantities;
pub mod stl;
#[cfg(test)]
mod validator_tests;

pub use quantities::Quantity;

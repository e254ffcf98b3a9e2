//! glTF 2.0: the bounded reader ([`read`]: GLB or `.gltf`, one triangle mesh per glTF mesh,
//! with its [`container`] and [`accessor`] decoding), the curvature plot ([`augment`]: the
//! input document with the values as vertex attributes and a false-colour `COLOR_0`, or a
//! minimal GLB of a mesh from another format) and the smoothing output ([`positions`]: the
//! input document with new positions and turned normals; [`prune`]: the old accessors dropped).

pub mod accessor;
pub mod augment;
pub mod builder;
pub mod colormap;
pub mod container;
pub mod minimal;
pub mod plot;
pub mod positions;
pub mod prune;
pub mod read;
#[cfg(test)]
pub(crate) mod test_docs;
#[cfg(test)]
mod validator_tests;

pub use crate::engine::operators::normal_transport::welded_vertex_normals;
pub use augment::*;
pub use colormap::*;
pub use minimal::*;
pub use plot::{Legend, PlotMaterial, PlotStyle};
pub use positions::{GltfPositionsParams, rewrite_gltf_positions};
pub use read::*;

//! JSON: the mesh input and output ([`mesh`]: `{"vertices": [...], "faces": [...]}`, rows of
//! any length or `tets` for a complex in R^n) and the streaming curvature result
//! ([`curvature`]).

pub mod curvature;
pub mod mesh;
pub mod summary;
pub mod values;

pub use curvature::*;
pub use mesh::{JsonComplex, read_json_complex, read_json_mesh, write_json_mesh};
pub use summary::ResultSummary;

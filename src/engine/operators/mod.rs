//! The operators of Meyer, Desbrun, Schröder and Barr 2002, one topic per file.
//!
//! - [`face_terms`]: each face's canonical cotangents and area, computed once per face;
//! - [`ring`]: the per-vertex 1-ring sums every operator starts from (area, `L x`, angles);
//! - [`laplacian`]: the cotangent stiffness matrix `L` and the mass matrix `M` as sparse arrays;
//! - [`curvature`]: per-vertex normals, mean, Gaussian and principal curvatures and directions
//!   on surfaces in R^3, in one parallel pass; its `lanes`: the same pass for four vertices at
//!   once, one per vector lane, in the lane arithmetic of [`curvature::lane_math`];
//! - [`normals`]: the normal rule; [`directions`]: the least-squares tensor fit (section 5.3)
//!   and the edge normal-curvature samples;
//! - [`normal_transport`]: normals (and tangents) that follow a moved surface;
//! - [`summary`]: per-mesh totals (area, Euler characteristic, Gauss-Bonnet residual).

pub mod curvature;
pub mod directions;
pub mod face_terms;
pub mod laplacian;
pub mod normal_transport;
pub mod normals;
pub mod ring;
pub mod summary;

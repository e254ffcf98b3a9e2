//! Writes a triangle mesh as Wavefront OBJ: `v` records in vertex order, then `f` records in
//! face order (1-based indices, each triangle's corners in order), positions in shortest
//! round-trip form so that reading back gives the same f64 values. Polygons that the reader
//! fan-triangulated come back as their triangles; texture coordinates, normals, groups and
//! materials are not written (the reader keeps none of them). A smoothed OBJ upload is not
//! written here but by [`super::rewrite`], which keeps all of them.

use std::io::Write;

use crate::engine::TriMesh;
use crate::formats::write::{MeshWriteError, TextRecords};

/// OBJ's records: `v x y z` and `f i j k` (1-based).
const OBJ_RECORDS: TextRecords = TextRecords {
    vertex_tag: b"v ",
    face_tag: b"f",
    index_base: 1,
};

/// Writes a validated mesh (used by `beltrami generate`).
pub fn write_obj<W: Write>(w: &mut W, mesh: &TriMesh) -> std::io::Result<()> {
    match write_obj_mesh(w, mesh.positions(), mesh.faces()) {
        Ok(()) => Ok(()),
        Err(MeshWriteError::Io(e)) => Err(e),
        // A TriMesh is finite with indices in range, so this does not happen.
        Err(e) => Err(std::io::Error::other(e.to_string())),
    }
}

/// Writes `positions` and `triangles` as OBJ; see the module docs and
/// [`crate::formats::write`] for the shared rules (nothing is written for a non-finite
/// coordinate or an index out of range).
pub fn write_obj_mesh<W: Write>(
    w: &mut W,
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
) -> Result<(), MeshWriteError> {
    OBJ_RECORDS.write(w, b"", positions, triangles)
}

//! Writes a triangle mesh as OFF: `OFF`, the counts `V F 0`, the vertex lines in vertex order
//! (shortest round-trip numbers), then `3 i j k` face lines in face order (0-based). Reads back
//! bit for bit with [`crate::formats::off::read_off`]. Polygons that the reader
//! fan-triangulated come back as their triangles; colours of a `COFF` input are not written.

use std::io::Write;

use crate::formats::write::{MeshWriteError, OFF_AND_PLY_RECORDS};

/// Writes `positions` and `triangles` as OFF; see the module docs and
/// [`crate::formats::write`] for the shared rules.
pub fn write_off<W: Write>(
    w: &mut W,
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
) -> Result<(), MeshWriteError> {
    let header = format!("OFF\n{} {} 0\n", positions.len(), triangles.len());
    OFF_AND_PLY_RECORDS.write(w, header.as_bytes(), positions, triangles)
}

//! Writes a triangle mesh as OFF: `OFF`, the counts `V F 0`, the vertex lines in vertex order
//! (shortest round-trip numbers), then `3 i j k` face lines in face order (0-based). Reads back
//! bit for bit with [`crate::formats::off::read_off`]. Polygons that the reader
//! fan-triangulated come back as their triangles; colours of a `COFF` input are not written.

use std::io::Write;

use crate::formats::write::{
    MeshWriteError, Precision, Records, check_mesh, push_f64s, push_indices,
};

/// Writes `positions` and `triangles` as OFF; see the module docs and
/// [`crate::formats::write`] for the shared rules.
pub fn write_off<W: Write>(
    w: &mut W,
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
) -> Result<(), MeshWriteError> {
    check_mesh(positions, triangles, Precision::F64, None)?;
    let header = format!("OFF\n{} {} 0\n", positions.len(), triangles.len());
    let mut file = Records::new(w, header.as_bytes());
    file.each(positions, |out, numbers, _, p| {
        push_f64s(out, numbers, p, b' ');
        out.push(b'\n');
    })?;
    file.each(triangles, |out, _, _, t| {
        out.push(b'3');
        push_indices(out, t, 0, b' ');
        out.push(b'\n');
    })?;
    file.finish()?;
    Ok(())
}

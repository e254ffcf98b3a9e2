//! Writes a triangle mesh as OFF: `OFF`, the counts `V F 0`, the vertex lines in vertex order
//! (shortest round-trip numbers), then `3 i j k` face lines in face order (0-based). Reads back
//! bit for bit with [`crate::formats::off::read_off`]. Polygons that the reader
//! fan-triangulated come back as their triangles; colours of a `COFF` input are not written.

use std::io::Write;

use crate::formats::write::{FLUSH_AT, MeshWriteError, Precision, check_mesh, push_f64, push_u64};

/// Writes `positions` and `triangles` as OFF; see the module docs and
/// [`crate::formats::mesh_out`] for the shared rules.
pub fn write_off<W: Write>(
    w: &mut W,
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
) -> Result<(), MeshWriteError> {
    check_mesh(positions, triangles, Precision::F64, None)?;
    let mut out = Vec::with_capacity(FLUSH_AT + 256);
    out.extend_from_slice(format!("OFF\n{} {} 0\n", positions.len(), triangles.len()).as_bytes());
    let mut buffer = ryu::Buffer::new();
    for p in positions {
        for (k, &c) in p.iter().enumerate() {
            if k > 0 {
                out.push(b' ');
            }
            push_f64(&mut out, &mut buffer, c);
        }
        out.push(b'\n');
        if out.len() >= FLUSH_AT {
            w.write_all(&out)?;
            out.clear();
        }
    }
    for t in triangles {
        out.push(b'3');
        for &v in t {
            out.push(b' ');
            push_u64(&mut out, v as u64);
        }
        out.push(b'\n');
        if out.len() >= FLUSH_AT {
            w.write_all(&out)?;
            out.clear();
        }
    }
    w.write_all(&out)?;
    w.flush()?;
    Ok(())
}

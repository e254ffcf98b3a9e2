//! Writes a triangle mesh as Wavefront OBJ (`v` and `f` records, 1-based indices, positions in
//! shortest round-trip form so that reading back gives the same f64 values).

use std::io::{self, Write};

use crate::engine::TriMesh;

pub fn write_obj<W: Write>(w: &mut W, mesh: &TriMesh) -> io::Result<()> {
    let mut buffer = ryu::Buffer::new();
    let mut line = Vec::with_capacity(96);
    for p in mesh.positions() {
        line.clear();
        line.push(b'v');
        for c in p {
            line.push(b' ');
            line.extend_from_slice(buffer.format_finite(*c).as_bytes());
        }
        line.push(b'\n');
        w.write_all(&line)?;
    }
    for f in mesh.faces() {
        writeln!(w, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1)?;
    }
    w.flush()
}

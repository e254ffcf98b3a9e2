//! Writes a triangle mesh as PLY: the `vertex` element (`double x, y, z`) in vertex order and
//! the `face` element (`list uchar uint vertex_indices`) in face order, binary little endian
//! or ASCII (shortest round-trip numbers). Both read back bit for bit with
//! [`crate::formats::ply::read_ply`]. Other vertex properties of a PLY input (normals,
//! colours) are not written: the reader keeps none of them.

use std::io::Write;

use crate::formats::write::{MeshWriteError, OFF_AND_PLY_RECORDS, Precision, Records, check_mesh};

/// The PLY payload encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlyEncoding {
    #[default]
    BinaryLittleEndian,
    Ascii,
}

/// Writes `positions` and `triangles` as PLY; see the module docs and
/// [`crate::formats::write`] for the shared rules.
pub fn write_ply<W: Write>(
    w: &mut W,
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
    encoding: PlyEncoding,
) -> Result<(), MeshWriteError> {
    let format = match encoding {
        PlyEncoding::BinaryLittleEndian => "binary_little_endian",
        PlyEncoding::Ascii => "ascii",
    };
    let header = format!(
        "ply\nformat {format} 1.0\ncomment written by beltrami {}\nelement vertex {}\n\
         property double x\nproperty double y\nproperty double z\nelement face {}\n\
         property list uchar uint vertex_indices\nend_header\n",
        env!("CARGO_PKG_VERSION"),
        positions.len(),
        triangles.len()
    );
    if encoding == PlyEncoding::Ascii {
        return OFF_AND_PLY_RECORDS.write(w, header.as_bytes(), positions, triangles);
    }
    check_mesh(positions, triangles, Precision::F64, None)?;
    let mut file = Records::new(w, header.as_bytes());
    file.each(positions, |out, _, _, p| {
        p.iter()
            .for_each(|c| out.extend_from_slice(&c.to_le_bytes()));
    })?;
    file.each(triangles, |out, _, _, t| {
        out.push(3);
        t.iter()
            .for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
    })?;
    file.finish()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::ReadLimits;
    use crate::formats::ply::read_ply;

    #[test]
    fn ascii_and_binary_read_back_bit_for_bit() {
        let positions = vec![
            [0.1, -0.0, 1e-300],
            [1.0 / 3.0, 2.0, 5e-324],
            [-7.25, 1e300, 0.0],
            [9.0, 9.0, 9.0],
        ];
        let triangles = vec![[0, 1, 2], [2, 1, 3]];
        for encoding in [PlyEncoding::Ascii, PlyEncoding::BinaryLittleEndian] {
            let mut out = Vec::new();
            write_ply(&mut out, &positions, &triangles, encoding).unwrap();
            let back = read_ply(&out, &ReadLimits::default()).unwrap();
            assert_eq!(back.triangles, triangles, "{encoding:?}");
            for (a, b) in back.positions.iter().zip(&positions) {
                assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "{encoding:?}");
            }
        }
        let mut ascii = Vec::new();
        write_ply(&mut ascii, &positions, &triangles, PlyEncoding::Ascii).unwrap();
        let text = String::from_utf8(ascii).unwrap();
        assert!(text.contains("end_header\n0.1 -0.0 1e-300\n"), "{text}");
        assert!(text.ends_with("3 0 1 2\n3 2 1 3\n"), "{text}");
    }

    #[test]
    fn an_independent_reader_reads_it() {
        // ply-rs-bw (test-only dependency) reads what this writer writes.
        use ply_rs_bw::parser::Parser;
        use ply_rs_bw::ply::DefaultElement;
        let positions = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.5]];
        for encoding in [PlyEncoding::Ascii, PlyEncoding::BinaryLittleEndian] {
            let mut out = Vec::new();
            write_ply(&mut out, &positions, &[[0, 1, 2]], encoding).unwrap();
            let ply = Parser::<DefaultElement>::new()
                .read_ply(&mut std::io::Cursor::new(&out))
                .unwrap();
            assert_eq!(ply.payload["vertex"].len(), 3, "{encoding:?}");
            assert_eq!(ply.payload["face"].len(), 1, "{encoding:?}");
        }
    }
}

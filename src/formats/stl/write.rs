//! Writes a triangle mesh as binary STL: an 80-byte header, the facet count, then one 50-byte
//! facet per triangle in face order, its corners in the triangle's order (so an STL input,
//! whose facet `i` is vertices `3i..3i+3`, comes back facet for facet), coordinates as `f32`.
//! The facet normal is the unit normal of the `f32` corners by the right-hand rule (zero for a
//! degenerate facet): readers, ours included, orient facets by their winding anyway.

use std::io::Write;

use crate::formats::write::{MeshWriteError, Precision, Records, check_mesh};

/// The header: not starting with `solid`, so that no reader takes the file for ASCII STL.
const HEADER: &[u8; 80] =
    b"binary STL written by beltrami                                                  ";

/// Writes `triangles` over `positions` as binary STL; see the module docs and
/// [`crate::formats::write`] for the shared rules (coordinates must fit in `f32`; more than
/// `u32::MAX` facets is [`MeshWriteError::TooLarge`]).
pub fn write_stl<W: Write>(
    w: &mut W,
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
) -> Result<(), MeshWriteError> {
    check_mesh(positions, triangles, Precision::F32, None)?;
    let count = u32::try_from(triangles.len()).map_err(|_| {
        MeshWriteError::TooLarge(format!(
            "{} triangles; a binary STL holds at most {}",
            triangles.len(),
            u32::MAX
        ))
    })?;
    let mut header = HEADER.to_vec();
    header.extend_from_slice(&count.to_le_bytes());
    let mut file = Records::new(w, &header);
    file.each(triangles, |out, _, _, t| {
        let corners = t.map(|v| positions[v as usize].map(|c| c as f32));
        let normal = facet_normal(&corners);
        for c in normal.iter().chain(corners.iter().flatten()) {
            out.extend_from_slice(&c.to_le_bytes());
        }
        out.extend_from_slice(&[0, 0]);
    })?;
    file.finish()?;
    Ok(())
}

/// The unit normal of a facet (computed in f64), or zero if it is degenerate.
fn facet_normal(corners: &[[f32; 3]; 3]) -> [f32; 3] {
    let [a, b, c] = corners.map(|p| p.map(f64::from));
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let n = [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ];
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if len > 0.0 && len.is_finite() {
        n.map(|c| (c / len) as f32)
    } else {
        [0.0; 3]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_and_normals() {
        let positions = [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0]];
        let mut out = Vec::new();
        write_stl(&mut out, &positions, &[[0, 1, 2], [0, 2, 1], [0, 1, 1]]).unwrap();
        assert_eq!(out.len(), 84 + 3 * 50);
        assert!(!out.starts_with(b"solid"));
        assert_eq!(&out[80..84], &3u32.to_le_bytes());
        let normal = |i: usize| -> [f32; 3] {
            let f = &out[84 + 50 * i..];
            [0, 1, 2].map(|k| f32::from_le_bytes(f[4 * k..4 * k + 4].try_into().unwrap()))
        };
        assert_eq!(normal(0), [0.0, 0.0, 1.0]);
        assert_eq!(normal(1), [0.0, 0.0, -1.0]);
        assert_eq!(normal(2), [0.0, 0.0, 0.0], "degenerate");
    }
}

//! The smoothed result of an OBJ upload: the user's file with new positions. Every byte but the
//! coordinates of the `v` and `vn` records is kept as it came: `vt`, groups, objects, smoothing
//! groups, `usemtl`/`mtllib`, comments, blank lines, line endings, and the face records with
//! their `v/vt/vn` references, in their order.
//!
//! - `v` lines: the first three numbers become the new position (shortest round-trip form);
//!   whatever follows them on the line (`w`, vertex colours, a comment) is kept verbatim.
//! - `vn` lines: each normal is recomputed from the smoothed surface as the normalised sum of
//!   the (area-weighted, fan-triangulated) normals of the faces whose corners refer to it. A
//!   normal shared around a vertex thus becomes the smoothed vertex normal, and a per-face
//!   normal (flat shading) the smoothed face normal. A normal that no face refers to, or whose
//!   faces have zero area, is kept as it came.
//!
//! The source is the bytes [`super::read_obj`] accepted, so its `v` lines are the vertices of
//! `positions`, in order.

use crate::formats::write::{MeshWriteError, Precision, check_mesh, push_f64};

/// The content of a record: the line without its comment (`#` starts one anywhere).
fn content(line: &[u8]) -> &[u8] {
    match line.iter().position(|&b| b == b'#') {
        Some(i) => &line[..i],
        None => line,
    }
}

fn is_space(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\r' | b'\n')
}

/// The byte spans of the whitespace-separated fields of `content`.
fn fields(content: &[u8]) -> impl Iterator<Item = (usize, usize)> + '_ {
    let mut at = 0;
    std::iter::from_fn(move || {
        while at < content.len() && is_space(content[at]) {
            at += 1;
        }
        if at == content.len() {
            return None;
        }
        let start = at;
        while at < content.len() && !is_space(content[at]) {
            at += 1;
        }
        Some((start, at))
    })
}

/// The lines of `source`, each with its line ending.
fn lines(source: &[u8]) -> impl Iterator<Item = &[u8]> {
    source.split_inclusive(|&b| b == b'\n')
}

/// An OBJ reference (1-based, or negative: relative to `count` records so far) as a 0-based
/// index, when it is one.
fn resolve(field: &[u8], count: usize) -> Option<usize> {
    let i: i64 = std::str::from_utf8(field).ok()?.parse().ok()?;
    let index = if i < 0 { count as i64 + i } else { i - 1 };
    usize::try_from(index).ok().filter(|&k| k < count)
}

/// The smoothed normal of every `vn` record (in order), `None` where it is kept as it came.
fn smoothed_normals(source: &[u8], positions: &[[f64; 3]]) -> Vec<Option<[f64; 3]>> {
    let mut sums: Vec<[f64; 3]> = Vec::new();
    let (mut vertices, mut corners) = (0usize, Vec::new());
    for line in lines(source) {
        let record = content(line);
        let mut spans = fields(record);
        let Some((s, e)) = spans.next() else { continue };
        match &record[s..e] {
            b"v" => vertices += 1,
            b"vn" => sums.push([0.0; 3]),
            b"f" => {
                // Each corner: its position and, if it names one, its normal.
                corners.clear();
                for (s, e) in spans {
                    let mut refs = record[s..e].split(|&b| b == b'/');
                    let Some(v) = refs.next().and_then(|v| resolve(v, vertices)) else {
                        continue;
                    };
                    let n = refs.nth(1).and_then(|n| resolve(n, sums.len()));
                    corners.push((v, n));
                }
                let normal = polygon_normal(&corners, positions);
                for &(_, n) in &corners {
                    if let Some(n) = n {
                        for axis in 0..3 {
                            sums[n][axis] += normal[axis];
                        }
                    }
                }
            }
            _ => {}
        }
    }
    sums.into_iter()
        .map(|n| {
            let length = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            (length > 0.0 && length.is_finite()).then(|| n.map(|x| x / length))
        })
        .collect()
}

/// Twice the area times the unit normal of a polygon, fan-triangulated from its first corner
/// as the reader does.
fn polygon_normal(corners: &[(usize, Option<usize>)], positions: &[[f64; 3]]) -> [f64; 3] {
    let mut normal = [0.0; 3];
    let Some(&(first, _)) = corners.first() else {
        return normal;
    };
    let p0 = positions[first];
    for pair in corners[1..].windows(2) {
        let (a, b) = (positions[pair[0].0], positions[pair[1].0]);
        let u = [a[0] - p0[0], a[1] - p0[1], a[2] - p0[2]];
        let w = [b[0] - p0[0], b[1] - p0[1], b[2] - p0[2]];
        normal[0] += u[1] * w[2] - u[2] * w[1];
        normal[1] += u[2] * w[0] - u[0] * w[2];
        normal[2] += u[0] * w[1] - u[1] * w[0];
    }
    normal
}

/// Appends `line` (a `v` or `vn` record) with its first three numbers replaced by `xyz`,
/// keeping the keyword, everything after the third number and the line ending.
fn push_rewritten(out: &mut Vec<u8>, numbers: &mut ryu::Buffer, line: &[u8], xyz: [f64; 3]) {
    let mut spans = fields(content(line));
    let keyword = spans.next();
    let third = spans.nth(2);
    let (Some((_, keyword_end)), Some((_, rest))) = (keyword, third) else {
        out.extend_from_slice(line);
        return;
    };
    out.extend_from_slice(&line[..keyword_end]);
    for x in xyz {
        out.push(b' ');
        push_f64(out, numbers, x);
    }
    out.extend_from_slice(&line[rest..]);
}

/// `source` (an OBJ that [`super::read_obj`] accepted) with the `k`-th `v` record at
/// `positions[k]` and its normals recomputed; see the module docs. Nothing is written for a
/// non-finite coordinate, or when `positions` does not have one entry per `v` record.
pub fn rewrite_obj_positions(
    source: &[u8],
    positions: &[[f64; 3]],
) -> Result<Vec<u8>, MeshWriteError> {
    check_mesh(positions, &[], Precision::F64, None)?;
    let vertex_records = lines(source)
        .filter(|line| fields(content(line)).next().map(|(s, e)| &line[s..e]) == Some(b"v"))
        .count();
    if vertex_records != positions.len() {
        // The positions come from reading this very source, so this is a bug, not bad input.
        return Err(MeshWriteError::Io(std::io::Error::other(format!(
            "{} new positions for {vertex_records} `v` records",
            positions.len()
        ))));
    }
    let normals = smoothed_normals(source, positions);
    let mut out = Vec::with_capacity(source.len() + source.len() / 4);
    let mut numbers = ryu::Buffer::new();
    let (mut vertex, mut normal) = (0, 0);
    for line in lines(source) {
        let keyword = fields(content(line)).next().map(|(s, e)| &line[s..e]);
        match keyword {
            Some(b"v") => {
                push_rewritten(&mut out, &mut numbers, line, positions[vertex]);
                vertex += 1;
            }
            Some(b"vn") => {
                match normals[normal] {
                    Some(n) => push_rewritten(&mut out, &mut numbers, line, n),
                    None => out.extend_from_slice(line),
                }
                normal += 1;
            }
            _ => out.extend_from_slice(line),
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::obj::{ObjLimits, read_obj};

    /// A quad (one `v` line ending in `\n`, the others in `\r\n`) with texture coordinates, a shared normal, colours, groups and materials.
    const SOURCE: &str = "# exported by hand\r\n\
        mtllib quad.mtl\r\n\
        o quad\r\n\
        v 0 0 0.5 1 0 0 # red corner\r\n\
        v 1 0 0 0 1 0\r\n\
        v 1 1 0\r\n\
        v 0 1 0\n\
        vt 0 0\r\n\
        vt 1 0\r\n\
        vt 1 1\r\n\
        vt 0 1\r\n\
        vn 0 0 -1\r\n\
        vn 1 0 0\r\n\
        g front\r\n\
        usemtl paper\r\n\
        s 1\r\n\
        f 1/1/1 2/2/1 3/3/1 4/4/-2\r\n\
        l 1 3\r\n";

    fn rewritten(positions: &[[f64; 3]]) -> String {
        String::from_utf8(rewrite_obj_positions(SOURCE.as_bytes(), positions).unwrap()).unwrap()
    }

    #[test]
    fn only_the_coordinates_change() {
        let flat = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ];
        let out = rewritten(&flat);
        let expected = SOURCE
            .replace("v 0 0 0.5 1 0 0 #", "v 0.0 0.0 0.0 1 0 0 #")
            .replace("v 1 0 0 0 1 0", "v 1.0 0.0 0.0 0 1 0")
            .replace("v 1 1 0\r", "v 1.0 1.0 0.0\r")
            .replace("v 0 1 0\n", "v 0.0 1.0 0.0\n")
            .replace("vn 0 0 -1", "vn 0.0 0.0 1.0");
        // The unreferenced `vn 1 0 0` stays as it came; every other record is byte for byte.
        assert_eq!(out, expected);
        let back = read_obj(out.as_bytes(), &ObjLimits::default()).unwrap();
        assert_eq!(back.positions, flat);
    }

    #[test]
    fn a_normal_follows_its_faces_and_positions_round_trip_exactly() {
        let tilted = [
            [0.1, -0.2, 0.3],
            [1.0 / 3.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 1e-300],
        ];
        let out = rewritten(&tilted);
        let back = read_obj(out.as_bytes(), &ObjLimits::default()).unwrap();
        assert_eq!(back.positions, tilted);
        let vn: Vec<f64> = out
            .lines()
            .find(|l| l.starts_with("vn "))
            .unwrap()
            .split_whitespace()
            .skip(1)
            .map(|x| x.parse().unwrap())
            .collect();
        let length = vn.iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!((length - 1.0).abs() < 1e-12 && vn[2] > 0.9, "{vn:?}");
        assert_eq!(out.matches("vt ").count(), 4);
    }

    #[test]
    fn bad_positions_write_nothing() {
        let short = [[0.0; 3]; 3];
        assert!(rewrite_obj_positions(SOURCE.as_bytes(), &short).is_err());
        let nan = [[0.0; 3], [0.0; 3], [f64::NAN, 0.0, 0.0], [0.0; 3]];
        assert!(matches!(
            rewrite_obj_positions(SOURCE.as_bytes(), &nan),
            Err(MeshWriteError::BadCoordinate { vertex: 2, .. })
        ));
    }
}

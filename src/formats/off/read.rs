//! A strict, bounded OFF (Object File Format) reader: bytes in, triangle arrays out.
//!
//! Output conventions: `positions` follows the vertex lines exactly (unreferenced vertices
//! included); `triangles` come from the face lines, polygons fan-triangulated from their first
//! vertex, `(v0, v1, v2), (v0, v2, v3), ...`, which keeps their winding.
//!
//! Accepted syntax:
//! - A header keyword `OFF`, optionally prefixed by `ST` (texture coordinates), `C` (colours)
//!   and `N` (normals), in any order: `OFF`, `COFF`, `NOFF`, `CNOFF`, `STOFF`, ... The extra
//!   vertex columns these announce are ignored. `4OFF` (points in R^4), `nOFF` (dimension in the
//!   file) and `OFF BINARY` are valid OFF but rejected as [`ReadErrorKind::Unsupported`].
//! - The counts `V F [E]` on the rest of the keyword line or on the next line; `E` is ignored.
//! - `V` vertex lines of at least three numbers (further columns ignored), then `F` face lines
//!   `n i0 i1 ... i(n-1)` with 0-based indices, further columns (a face colour) ignored.
//!   Anything after the last face is ignored.
//! - `#` starts a comment anywhere; blank and comment-only lines are skipped; lines end with
//!   `\n` or `\r\n`; a UTF-8 byte-order mark at the start is skipped.
//!
//! Errors carry the 1-based line (`Location::Line`) and name the vertex or face (0-based).
//! Declared counts are checked against [`ReadLimits`] before anything is allocated, and the
//! capacities are capped by what the remaining bytes can hold (a vertex line takes at least 6
//! bytes, `0 0 0\n`; a triangle line 8, `3 0 1 2\n`).

use crate::formats::read::{
    FormatErrors, Location, MeshFormat, ReadError, ReadErrorKind, ReadLimits, ReadMesh,
};
use crate::formats::text::{Records, first_repeat, parse_f64, parse_int, quote, tokens};

const OFF: FormatErrors = FormatErrors(MeshFormat::Off);

/// Reads an OFF file held in memory; see the module docs.
pub fn read_off(bytes: &[u8], limits: &ReadLimits) -> Result<ReadMesh, ReadError> {
    let bytes = bytes.strip_prefix(b"\xef\xbb\xbf").unwrap_or(bytes);
    let mut lines = Records::new(bytes, 1, Some(b'#'));
    let Some((header, line)) = lines.next_record() else {
        return Err(OFF.syntax(
            Location::Line(1),
            "the file is empty: an OFF file starts with `OFF`".into(),
        ));
    };
    let mut fields = tokens(header);
    let keyword = fields.next().unwrap_or_default();
    match parse_keyword(keyword) {
        Some(Keyword::Accepted) => {}
        Some(Keyword::Unsupported(what)) => {
            return Err(OFF.at(
                ReadErrorKind::Unsupported,
                Location::Line(line),
                format!("{} files ({what}) are not supported", quote(keyword)),
            ));
        }
        None => {
            return Err(OFF.syntax(
                Location::Line(line),
                format!("not an OFF file: expected `OFF`, found {}", quote(keyword)),
            ));
        }
    }
    let mut counts: Vec<&[u8]> = fields.collect();
    let mut counts_line = line;
    if counts.first() == Some(&&b"BINARY"[..]) {
        return Err(OFF.at(
            ReadErrorKind::Unsupported,
            Location::Line(line),
            "binary OFF files are not supported".into(),
        ));
    }
    if counts.is_empty() {
        let Some((text, line)) = lines.next_record() else {
            return Err(OFF.syntax(
                Location::Line(lines.line().max(1)),
                "the file ends before the `V F E` counts line".into(),
            ));
        };
        counts = tokens(text).collect();
        counts_line = line;
    }
    let at = Location::Line(counts_line);
    if !(2..=3).contains(&counts.len()) {
        return Err(OFF.syntax(
            at,
            format!("expected the counts `V F E`, found {} values", counts.len()),
        ));
    }
    let count = |token: &[u8], what: &str| {
        std::str::from_utf8(token)
            .ok()
            .and_then(|t| t.parse::<usize>().ok())
            .ok_or_else(|| OFF.syntax(at, format!("{} is not a {what} count", quote(token))))
    };
    let vertex_count = count(counts[0], "vertex")?;
    let face_count = count(counts[1], "face")?;
    if let Some(edges) = counts.get(2) {
        count(edges, "edge")?;
    }
    let max_vertices = limits.max_vertices.min(u32::MAX as usize);
    OFF.check_limit(vertex_count, max_vertices, at, || {
        format!("the file declares {vertex_count} vertices; the limit is {max_vertices}")
    })?;
    OFF.check_limit(face_count, limits.max_triangles, at, || {
        format!(
            "the file declares {face_count} faces; the limit is {} triangles",
            limits.max_triangles
        )
    })?;

    let remaining = bytes.len() - lines.position();
    let mut positions = Vec::with_capacity(vertex_count.min(remaining / 6));
    for i in 0..vertex_count {
        let Some((text, line)) = lines.next_record() else {
            return Err(ended(
                &lines,
                format!("after {i} of {vertex_count} vertices"),
            ));
        };
        positions.push(parse_vertex(text, line, i)?);
    }

    let remaining = bytes.len() - lines.position();
    let mut triangles = Vec::with_capacity(face_count.min(remaining / 8));
    let mut polygon: Vec<u32> = Vec::with_capacity(16);
    for i in 0..face_count {
        let Some((text, line)) = lines.next_record() else {
            return Err(ended(&lines, format!("after {i} of {face_count} faces")));
        };
        parse_face(text, line, i, vertex_count, &mut polygon)?;
        let n = polygon.len() - 2;
        if triangles.len() + n > limits.max_triangles {
            return Err(OFF.too_large(
                limits.max_triangles,
                Location::Line(line),
                format!(
                    "face {i} takes the mesh past the limit of {} triangles",
                    limits.max_triangles
                ),
            ));
        }
        let v0 = polygon[0];
        triangles.extend(polygon[1..].windows(2).map(|w| [v0, w[0], w[1]]));
    }

    if positions.is_empty() || triangles.is_empty() {
        return Err(ReadError {
            format: MeshFormat::Off,
            kind: ReadErrorKind::Empty,
            location: None,
            message: format!("the file declares {vertex_count} vertices and {face_count} faces"),
        });
    }
    Ok(ReadMesh {
        positions,
        triangles,
    })
}

/// What an `OFF`-family header keyword means to this reader.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Keyword {
    Accepted,
    /// A valid keyword for a variant the reader does not read, with why.
    Unsupported(&'static str),
}

/// Classifies a header keyword: `[ST][C][N][4][n]OFF`, prefixes in any order, each once.
pub(crate) fn parse_keyword(token: &[u8]) -> Option<Keyword> {
    let prefix = token.strip_suffix(b"OFF")?;
    let mut seen = [false; 256];
    for &b in prefix {
        if !b"STCN4n".contains(&b) || seen[usize::from(b)] {
            return None;
        }
        seen[usize::from(b)] = true;
    }
    Some(if seen[usize::from(b'4')] {
        Keyword::Unsupported("points in R^4")
    } else if seen[usize::from(b'n')] {
        Keyword::Unsupported("dimension given in the file")
    } else {
        Keyword::Accepted
    })
}

/// The first token of the first non-blank, non-comment line (after a byte-order mark).
pub(crate) fn first_token(bytes: &[u8]) -> Option<&[u8]> {
    let bytes = bytes.strip_prefix(b"\xef\xbb\xbf").unwrap_or(bytes);
    let mut lines = Records::new(bytes, 1, Some(b'#'));
    let (text, _) = lines.next_record()?;
    tokens(text).next()
}

/// The file ended early: located at its last line.
fn ended(lines: &Records<'_>, what: String) -> ReadError {
    OFF.syntax(
        Location::Line(lines.line().max(1)),
        format!("the file ends {what}"),
    )
}

fn parse_vertex(text: &[u8], line: usize, i: usize) -> Result<[f64; 3], ReadError> {
    let mut fields = tokens(text);
    let mut p = [0.0; 3];
    for (k, c) in p.iter_mut().enumerate() {
        let Some(token) = fields.next() else {
            return Err(OFF.syntax(
                Location::Line(line),
                format!("vertex {i} has {k} coordinates; at least 3 are needed"),
            ));
        };
        *c = parse_f64(token).ok_or_else(|| {
            OFF.syntax(
                Location::Line(line),
                format!("vertex {i}: {} is not a number", quote(token)),
            )
        })?;
    }
    if let Some(axis) = p.iter().position(|c| !c.is_finite()) {
        return Err(OFF.at(
            ReadErrorKind::NonFinite,
            Location::Line(line),
            format!(
                "vertex {i} has a non-finite coordinate ({} = {})",
                ["x", "y", "z"][axis],
                p[axis]
            ),
        ));
    }
    Ok(p)
}

/// Parses face `i` into `polygon` (at least 3 distinct vertices, all in range).
fn parse_face(
    text: &[u8],
    line: usize,
    i: usize,
    vertex_count: usize,
    polygon: &mut Vec<u32>,
) -> Result<(), ReadError> {
    let at = Location::Line(line);
    let mut fields = tokens(text);
    let first = fields.next().unwrap_or_default();
    let n = parse_int(first).filter(|&n| n >= 0).ok_or_else(|| {
        OFF.syntax(
            at,
            format!("face {i}: {} is not a vertex count", quote(first)),
        )
    })?;
    if n < 3 {
        return Err(OFF.syntax(
            at,
            format!("face {i} has {n} vertices; at least 3 are needed"),
        ));
    }
    polygon.clear();
    for k in 0..n {
        let Some(token) = fields.next() else {
            return Err(OFF.syntax(at, format!("face {i} declares {n} vertices but lists {k}")));
        };
        let index = parse_int(token).ok_or_else(|| {
            OFF.syntax(
                at,
                format!("face {i}: {} is not a vertex index", quote(token)),
            )
        })?;
        if index < 0 || index as u64 >= vertex_count as u64 {
            return Err(OFF.at(
                ReadErrorKind::IndexOutOfRange,
                at,
                format!(
                    "face {i} refers to vertex {index} but the file declares {vertex_count} vertices"
                ),
            ));
        }
        polygon.push(index as u32);
    }
    if let Some(v) = first_repeat(polygon) {
        return Err(OFF.at(
            ReadErrorKind::RepeatedVertex,
            at,
            format!("face {i} uses vertex {v} more than once"),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::test_support::{
        Cap, assert_indices_in_range, assert_too_large, read_limits, read_mutations,
    };

    fn read(text: &str) -> Result<ReadMesh, ReadError> {
        read_off(text.as_bytes(), &ReadLimits::default())
    }

    fn located(text: &str) -> (ReadErrorKind, Option<Location>, String) {
        let e = read(text).unwrap_err();
        (e.kind, e.location, e.message)
    }

    const SQUARE: &str =
        "OFF\n# a unit square\n4 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n3 0 2 3\n";

    #[test]
    fn triangles() {
        let mesh = read(SQUARE).unwrap();
        assert_eq!(mesh.positions[2], [1.0, 1.0, 0.0]);
        assert_eq!(mesh.positions.len(), 4);
        assert_eq!(mesh.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn variants_colours_comments_polygons() {
        let text = "\u{feff}# exported\r\n\r\nCOFF 5 2 8 # counts on the keyword line\r\n\
            0 0 0 255 0 0 255\r\n1 0 0 0 255 0 255\r\n2 1 0 1 1 1 1\r\n1 2 0 0 0 0 1\r\n\
            0 1 0 0.5 0.5 0.5 1 # last vertex\r\n\r\n4 0 1 2 3 255 0 0\r\n5 4 3 2 1 0\r\ntrailing";
        let mesh = read(text).unwrap();
        assert_eq!(mesh.positions[4], [0.0, 1.0, 0.0]);
        assert_eq!(
            mesh.triangles,
            vec![[0, 1, 2], [0, 2, 3], [4, 3, 2], [4, 2, 1], [4, 1, 0]]
        );
        for keyword in ["NOFF", "CNOFF", "NCOFF", "STOFF", "STCNOFF"] {
            let text = SQUARE.replace("OFF", keyword);
            assert!(read(&text).is_ok(), "{keyword}");
        }
        let mesh = read("OFF\n3 1\n0 0 0\n1 0 0\n0 1 0\n3 2 1 0").unwrap();
        assert_eq!(mesh.triangles, vec![[2, 1, 0]]);
    }

    #[test]
    fn unsupported_and_bad_headers() {
        for (text, kind, line) in [
            ("4OFF\n1 1 0\n0 0 0 0\n", ReadErrorKind::Unsupported, 1),
            ("nOFF\n4\n1 1 0\n", ReadErrorKind::Unsupported, 1),
            ("# c\nOFF BINARY\n", ReadErrorKind::Unsupported, 2),
            ("OFX\n", ReadErrorKind::Syntax, 1),
            ("CCOFF\n", ReadErrorKind::Syntax, 1),
            ("ply\n", ReadErrorKind::Syntax, 1),
            ("OFF\n4\n", ReadErrorKind::Syntax, 2),
            ("OFF\n4 -2 0\n", ReadErrorKind::Syntax, 2),
            ("OFF\n4 2 0 9\n", ReadErrorKind::Syntax, 2),
            ("OFF\n\n# only a comment\n", ReadErrorKind::Syntax, 3),
        ] {
            let (k, location, _) = located(text);
            assert_eq!(
                (k, location),
                (kind, Some(Location::Line(line))),
                "{text:?}"
            );
        }
        assert_eq!(located("").1, Some(Location::Line(1)));
    }

    #[test]
    fn value_errors_name_line_and_element() {
        let cases = [
            (
                "1 1 0\n",
                "1 1\n",
                ReadErrorKind::Syntax,
                6,
                "vertex 2 has 2 coordinates; at least 3 are needed",
            ),
            (
                "1 1 0\n",
                "1 x 0\n",
                ReadErrorKind::Syntax,
                6,
                "vertex 2: `x` is not a number",
            ),
            (
                "1 1 0\n",
                "1 nan 0\n",
                ReadErrorKind::NonFinite,
                6,
                "vertex 2 has a non-finite coordinate (y = NaN)",
            ),
            (
                "3 0 2 3\n",
                "3 0 2 9\n",
                ReadErrorKind::IndexOutOfRange,
                9,
                "face 1 refers to vertex 9 but the file declares 4 vertices",
            ),
            (
                "3 0 2 3\n",
                "3 0 -1 3\n",
                ReadErrorKind::IndexOutOfRange,
                9,
                "face 1 refers to vertex -1 but the file declares 4 vertices",
            ),
            (
                "3 0 2 3\n",
                "3 0 2 2\n",
                ReadErrorKind::RepeatedVertex,
                9,
                "face 1 uses vertex 2 more than once",
            ),
            (
                "3 0 2 3\n",
                "2 0 2\n",
                ReadErrorKind::Syntax,
                9,
                "face 1 has 2 vertices; at least 3 are needed",
            ),
            (
                "3 0 2 3\n",
                "4 0 2 3\n",
                ReadErrorKind::Syntax,
                9,
                "face 1 declares 4 vertices but lists 3",
            ),
            (
                "3 0 2 3\n",
                "3 0 2.0 3\n",
                ReadErrorKind::Syntax,
                9,
                "face 1: `2.0` is not a vertex index",
            ),
            (
                "3 0 2 3\n",
                "",
                ReadErrorKind::Syntax,
                8,
                "the file ends after 1 of 2 faces",
            ),
            (
                "0 1 0\n3 0 1 2\n3 0 2 3\n",
                "",
                ReadErrorKind::Syntax,
                6,
                "the file ends after 3 of 4 vertices",
            ),
        ];
        for (from, to, kind, line, message) in cases {
            let text = SQUARE.replace(from, to);
            assert_eq!(
                located(&text),
                (kind, Some(Location::Line(line)), message.to_string()),
                "{to:?}"
            );
        }
    }

    #[test]
    fn empty_and_limits() {
        assert_eq!(located("OFF\n0 0 0\n").0, ReadErrorKind::Empty);
        assert_eq!(
            located("OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n").0,
            ReadErrorKind::Empty
        );
        let text = SQUARE.replace("3 0 2 3", "4 0 1 2 3");
        let exact = ReadLimits {
            max_vertices: 4,
            max_triangles: 3,
        };
        assert_eq!(
            read_off(text.as_bytes(), &exact).unwrap().triangles.len(),
            3
        );
        assert_too_large(
            |limits| read_off(text.as_bytes(), limits),
            exact,
            &[
                (Cap::Vertices(3), Location::Line(3)),
                (Cap::Triangles(2), Location::Line(9)),
                (Cap::Triangles(1), Location::Line(3)),
            ],
        );
        // Huge declared counts with a tiny body allocate nothing and fail where the file ends.
        let unlimited = ReadLimits {
            max_vertices: usize::MAX,
            max_triangles: usize::MAX,
        };
        let e = read_off(
            b"OFF\n4294967295 18446744073709551615 0\n0 0 0\n",
            &unlimited,
        )
        .unwrap_err();
        assert_eq!(
            (e.kind, e.location),
            (ReadErrorKind::Syntax, Some(Location::Line(3)))
        );
    }

    #[test]
    fn keywords() {
        assert_eq!(parse_keyword(b"OFF"), Some(Keyword::Accepted));
        assert_eq!(parse_keyword(b"CNOFF"), Some(Keyword::Accepted));
        assert!(matches!(
            parse_keyword(b"4OFF"),
            Some(Keyword::Unsupported(_))
        ));
        assert!(matches!(
            parse_keyword(b"nOFF"),
            Some(Keyword::Unsupported(_))
        ));
        assert_eq!(parse_keyword(b"off"), None);
        assert_eq!(parse_keyword(b"OFFX"), None);
        assert_eq!(parse_keyword(b"XOFF"), None);
        assert_eq!(first_token(b"\n# hi\n  NOFF 1 2\n"), Some(&b"NOFF"[..]));
    }

    #[test]
    fn mutated_bytes_never_panic() {
        let limits = read_limits(20, 20);
        let seed = SQUARE.replace("3 0 2 3", "4 0 1 2 3 255 0 0");
        let alphabet = b" \n\r#-.0123456789eanfOFCN4\x00\xff";
        read_mutations(
            0x9e37_79b9_7f4a_7c15,
            &[seed.into_bytes()],
            alphabet,
            |bytes| {
                if let Ok(mesh) = read_off(bytes, &limits) {
                    assert_indices_in_range(&mesh);
                }
            },
        );
    }
}

//! A strict, bounded STL reader (binary and ASCII): bytes in, triangle soup out.
//!
//! Output conventions: STL has no shared vertices, so facet `i` yields positions `3i`, `3i + 1`
//! and `3i + 2` (its corners in file order) and the triangle `[3i, 3i + 1, 3i + 2]`. Nothing is
//! welded here: the engine welds later, and the per-vertex results line up with the facet
//! corners. Facet normals are read (they must be numbers) but ignored: the corner order (the
//! winding) defines the orientation. Hand-written because the format is tiny and general-purpose
//! readers (`stl_io`) weld bit-identical positions and so lose the corner order promised above.
//!
//! Which encoding: a file whose length is exactly `84 + 50 n`, with `n` the little-endian `u32`
//! at byte 80, is binary, even when its 80-byte header starts with `solid` (many exporters write
//! that). Otherwise a file starting with `solid` (after optional whitespace, any case) and
//! holding no NUL byte is ASCII; anything else is a binary file whose facet count does not match
//! its length, which is reported with both numbers.
//!
//! Binary: an 80-byte header (ignored), the facet count, then 50-byte facets: normal and three
//! corners as little-endian `f32`, and a 2-byte attribute (ignored). Errors name the facet
//! (`Location::Element("facet", i)`) or, for a length mismatch, the count's offset.
//!
//! ASCII: `solid [name]`, facets `facet normal nx ny nz` / `outer loop` / three
//! `vertex x y z` / `endloop` / `endfacet`, then `endsolid [name]`; several solids may follow
//! one another. Keywords are case-insensitive; tokens are separated by any whitespace, so the
//! line layout is free. Errors carry the 1-based line (`Location::Line`) and name the facet.

use crate::formats::read::{
    FormatErrors, Location, MeshFormat, ReadError, ReadErrorKind, ReadLimits, ReadMesh,
};
use crate::formats::text::quote;

const STL: FormatErrors = FormatErrors(MeshFormat::Stl);

/// Reads a binary or ASCII STL file held in memory; see the module docs.
pub fn read_stl(bytes: &[u8], limits: &ReadLimits) -> Result<ReadMesh, ReadError> {
    if let Some(facets) = binary_facet_count(bytes) {
        return read_binary(bytes, facets, limits);
    }
    if starts_with_solid(bytes) && memchr::memchr(0, bytes).is_none() {
        return read_ascii(bytes, limits);
    }
    if bytes.len() < HEADER {
        return Err(STL.syntax(
            Location::Offset(bytes.len() as u64),
            format!(
                "the file has {} bytes: too short for a binary STL (at least {HEADER}) and it \
                 does not start with `solid`",
                bytes.len()
            ),
        ));
    }
    let declared = u64::from(declared_count(bytes));
    Err(STL.syntax(
        Location::Offset(80),
        format!(
            "the binary STL header declares {declared} facets, which take 84 + 50 x {declared} = \
             {} bytes, but the file has {} bytes",
            84 + 50 * declared,
            bytes.len()
        ),
    ))
}

/// Bytes before the first binary facet: the 80-byte header and the `u32` count.
const HEADER: usize = 84;

/// Bytes per binary facet.
const FACET: usize = 50;

/// The shortest possible ASCII facet with its separator:
/// `facet normal 0 0 0 outer loop vertex 0 0 0 vertex 0 0 0 vertex 0 0 0 endloop endfacet `.
const MIN_ASCII_FACET: usize = 86;

fn declared_count(bytes: &[u8]) -> u32 {
    u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]])
}

/// The facet count of a binary STL whose length matches it exactly (`84 + 50 n`), else `None`.
pub(crate) fn binary_facet_count(bytes: &[u8]) -> Option<usize> {
    if bytes.len() < HEADER {
        return None;
    }
    let n = declared_count(bytes) as usize;
    (n.checked_mul(FACET)?.checked_add(HEADER)? == bytes.len()).then_some(n)
}

/// Whether the first token is `solid`, in any case.
pub(crate) fn starts_with_solid(bytes: &[u8]) -> bool {
    let start = bytes
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(bytes.len());
    let rest = &bytes[start..];
    rest.len() >= 5
        && rest[..5].eq_ignore_ascii_case(b"solid")
        && rest.get(5).is_none_or(|b| b.is_ascii_whitespace())
}

/// Checks that `facets` facets (3 corners each) fit the limits.
fn check_limits(facets: usize, limits: &ReadLimits, at: Location) -> Result<(), ReadError> {
    let max_vertices = limits.max_vertices.min(u32::MAX as usize);
    STL.check_limit(facets, limits.max_triangles, at, || {
        format!(
            "{facets} facets exceed the limit of {} triangles",
            limits.max_triangles
        )
    })?;
    let corners = facets.saturating_mul(3);
    STL.check_limit(corners, max_vertices, at, || {
        format!(
            "{facets} facets have {corners} corners, more than the limit of {max_vertices} vertices"
        )
    })
}

fn non_finite(facet: usize, corner: usize, p: &[f64; 3], at: Location) -> Option<ReadError> {
    let axis = p.iter().position(|c| !c.is_finite())?;
    Some(STL.at(
        ReadErrorKind::NonFinite,
        at,
        format!(
            "facet {facet} corner {corner} (vertex {}) has a non-finite coordinate ({} = {})",
            3 * facet + corner,
            ["x", "y", "z"][axis],
            p[axis]
        ),
    ))
}

fn read_binary(bytes: &[u8], facets: usize, limits: &ReadLimits) -> Result<ReadMesh, ReadError> {
    if facets == 0 {
        return Err(STL.empty("the file has no facets"));
    }
    check_limits(facets, limits, Location::Offset(80))?;
    // The length matched the count exactly, so the count is trusted for the capacity.
    let mut positions = Vec::with_capacity(3 * facets);
    for (i, facet) in bytes[HEADER..].chunks_exact(FACET).enumerate() {
        for corner in 0..3 {
            let at = 12 + 12 * corner;
            let mut p = [0.0; 3];
            for (k, c) in p.iter_mut().enumerate() {
                let b = &facet[at + 4 * k..at + 4 * k + 4];
                *c = f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]]));
            }
            if let Some(e) = non_finite(i, corner, &p, Location::Element("facet", i)) {
                return Err(e);
            }
            positions.push(p);
        }
    }
    Ok(soup(positions))
}

/// The triangles of a soup: `[3i, 3i + 1, 3i + 2]`.
fn soup(positions: Vec<[f64; 3]>) -> ReadMesh {
    let triangles = (0..positions.len() as u32 / 3)
        .map(|i| [3 * i, 3 * i + 1, 3 * i + 2])
        .collect();
    ReadMesh {
        positions,
        triangles,
    }
}

/// Whitespace-separated tokens with their 1-based line numbers.
struct Tokens<'a> {
    text: &'a [u8],
    pos: usize,
    line: usize,
}

impl<'a> Tokens<'a> {
    fn next(&mut self) -> Option<(&'a [u8], usize)> {
        let text = self.text;
        while self.pos < text.len() && text[self.pos].is_ascii_whitespace() {
            self.line += usize::from(text[self.pos] == b'\n');
            self.pos += 1;
        }
        let start = self.pos;
        while self.pos < text.len() && !text[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        (self.pos > start).then(|| (&text[start..self.pos], self.line))
    }

    /// Skips the rest of the current line (a solid's name), not its newline.
    fn skip_line(&mut self) {
        let rest = &self.text[self.pos..];
        self.pos += memchr::memchr(b'\n', rest).unwrap_or(rest.len());
    }
}

fn read_ascii(bytes: &[u8], limits: &ReadLimits) -> Result<ReadMesh, ReadError> {
    let mut tokens = Tokens {
        text: bytes,
        pos: 0,
        line: 1,
    };
    let capacity = (bytes.len() / MIN_ASCII_FACET)
        .min(limits.max_triangles)
        .min(limits.max_vertices / 3);
    let mut positions: Vec<[f64; 3]> = Vec::with_capacity(3 * capacity);
    let mut solids = 0usize;
    // `solid [name]`, or the end of the file after at least one solid.
    while let Some((token, line)) = tokens.next() {
        if !token.eq_ignore_ascii_case(b"solid") {
            let message = if solids == 0 {
                "an ASCII STL must start with `solid`".to_string()
            } else {
                format!(
                    "expected `solid` or the end of the file, found {}",
                    quote(token)
                )
            };
            return Err(STL.syntax(Location::Line(line), message));
        }
        tokens.skip_line();
        solids += 1;
        loop {
            let facet = positions.len() / 3;
            // `facet` or `endsolid`.
            let (token, line) = tokens.next().ok_or_else(|| {
                STL.syntax(
                    Location::Line(tokens.line),
                    format!("the file ends inside solid {solids} (missing `endsolid`)"),
                )
            })?;
            if token.eq_ignore_ascii_case(b"endsolid") {
                tokens.skip_line();
                break;
            }
            let what = format!("facet {facet}");
            if !token.eq_ignore_ascii_case(b"facet") {
                return Err(STL.syntax(
                    Location::Line(line),
                    format!("expected `facet` or `endsolid`, found {}", quote(token)),
                ));
            }
            check_limits(facet + 1, limits, Location::Line(line))?;
            expect(&mut tokens, "normal", &what)?;
            read_numbers(&mut tokens, &what, "normal")?;
            expect(&mut tokens, "outer", &what)?;
            expect(&mut tokens, "loop", &what)?;
            for corner in 0..3 {
                let line = expect(&mut tokens, "vertex", &what)?;
                let p = read_numbers(&mut tokens, &what, "vertex")?;
                if let Some(e) = non_finite(facet, corner, &p, Location::Line(line)) {
                    return Err(e);
                }
                positions.push(p);
            }
            expect(&mut tokens, "endloop", &what)?;
            expect(&mut tokens, "endfacet", &what)?;
        }
    }
    if positions.is_empty() {
        return Err(STL.empty("the file has no facets"));
    }
    Ok(soup(positions))
}

/// The next token, which must be `keyword` (any case); returns its line.
fn expect(tokens: &mut Tokens<'_>, keyword: &str, what: &str) -> Result<usize, ReadError> {
    match tokens.next() {
        Some((t, line)) if t.eq_ignore_ascii_case(keyword.as_bytes()) => Ok(line),
        Some((t, line)) => Err(STL.syntax(
            Location::Line(line),
            format!("{what}: expected `{keyword}`, found {}", quote(t)),
        )),
        None => Err(STL.syntax(
            Location::Line(tokens.line),
            format!("the file ends inside {what} (expected `{keyword}`)"),
        )),
    }
}

/// Three numbers after `normal` or `vertex`.
fn read_numbers(tokens: &mut Tokens<'_>, what: &str, after: &str) -> Result<[f64; 3], ReadError> {
    let mut p = [0.0; 3];
    for c in &mut p {
        let Some((token, line)) = tokens.next() else {
            return Err(STL.syntax(
                Location::Line(tokens.line),
                format!("the file ends inside {what} (expected a `{after}` coordinate)"),
            ));
        };
        *c = std::str::from_utf8(token)
            .ok()
            .and_then(|t| t.parse().ok())
            .ok_or_else(|| {
                STL.syntax(
                    Location::Line(line),
                    format!(
                        "{what}: {} is not a number (`{after}` coordinate)",
                        quote(token)
                    ),
                )
            })?;
    }
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::test_support::{Cap, assert_too_large, read_limits, read_mutations};

    const LIMITS: ReadLimits = ReadLimits {
        max_vertices: 50_000_000,
        max_triangles: 100_000_000,
    };

    fn read(bytes: &[u8]) -> Result<ReadMesh, ReadError> {
        read_stl(bytes, &LIMITS)
    }

    /// A binary STL with the given header text and facets (corners only; normals are junk).
    fn binary(header: &[u8], facets: &[[[f32; 3]; 3]]) -> Vec<u8> {
        let mut out = vec![0u8; 80];
        out[..header.len()].copy_from_slice(header);
        out.extend_from_slice(&(facets.len() as u32).to_le_bytes());
        for facet in facets {
            for c in [f32::NAN, 0.0, 1.0] {
                out.extend_from_slice(&c.to_le_bytes());
            }
            for corner in facet {
                for c in corner {
                    out.extend_from_slice(&c.to_le_bytes());
                }
            }
            out.extend_from_slice(&[0x12, 0x34]);
        }
        out
    }

    const TWO: [[[f32; 3]; 3]; 2] = [
        [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        [[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
    ];

    fn expected_positions() -> Vec<[f64; 3]> {
        TWO.iter()
            .flatten()
            .map(|p| p.map(f64::from))
            .collect::<Vec<_>>()
    }

    #[test]
    fn binary_soup_in_facet_order() {
        let mesh = read(&binary(b"exported by something", &TWO)).unwrap();
        assert_eq!(mesh.positions, expected_positions());
        assert_eq!(mesh.triangles, vec![[0, 1, 2], [3, 4, 5]]);
    }

    #[test]
    fn binary_whose_header_says_solid() {
        let bytes = binary(b"solid cube exported as binary", &TWO);
        assert!(starts_with_solid(&bytes));
        let mesh = read(&bytes).unwrap();
        assert_eq!(mesh.positions, expected_positions());
    }

    #[test]
    fn binary_length_mismatch() {
        let mut bytes = binary(b"", &TWO);
        bytes.pop();
        let e = read(&bytes).unwrap_err();
        assert_eq!(e.kind, ReadErrorKind::Syntax);
        assert_eq!(e.location, Some(Location::Offset(80)));
        assert_eq!(
            e.message,
            "the binary STL header declares 2 facets, which take 84 + 50 x 2 = 184 bytes, \
             but the file has 183 bytes"
        );
        // Same with a "solid" header: the NUL bytes show it is not text.
        let mut bytes = binary(b"solid x", &TWO);
        bytes.push(0);
        assert_eq!(
            read(&bytes).unwrap_err().location,
            Some(Location::Offset(80))
        );
        let e = read(b"nothing").unwrap_err();
        assert_eq!(
            (e.kind, e.location),
            (ReadErrorKind::Syntax, Some(Location::Offset(7)))
        );
    }

    #[test]
    fn binary_errors() {
        assert_eq!(
            read(&binary(b"", &[])).unwrap_err().kind,
            ReadErrorKind::Empty
        );
        let mut bad = TWO;
        bad[1][2][1] = f32::INFINITY;
        let e = read(&binary(b"", &bad)).unwrap_err();
        assert_eq!(e.kind, ReadErrorKind::NonFinite);
        assert_eq!(e.location, Some(Location::Element("facet", 1)));
        assert_eq!(
            e.message,
            "facet 1 corner 2 (vertex 5) has a non-finite coordinate (y = inf)"
        );
        let limits = ReadLimits {
            max_vertices: 6,
            max_triangles: 2,
        };
        assert!(read_stl(&binary(b"", &TWO), &limits).is_ok());
        assert_too_large(
            |limits| read_stl(&binary(b"", &TWO), limits),
            limits,
            &[
                (Cap::Vertices(5), Location::Offset(80)),
                (Cap::Triangles(1), Location::Offset(80)),
            ],
        );
    }

    const ASCII: &str = "solid square\n\
        facet normal 0 0 1\n  outer loop\n    vertex 0 0 0\n    vertex 1 0 0\n    vertex 0 1 0\n  endloop\nendfacet\n\
        FACET NORMAL nan nan nan\n  OUTER LOOP\n    VERTEX 1 0 0\n    Vertex 1e0 1.0 +0\n    vertex 0 1 0\n  ENDLOOP\nENDFACET\n\
        endsolid square\n";

    #[test]
    fn ascii_soup_case_insensitive() {
        let mesh = read(ASCII.as_bytes()).unwrap();
        assert_eq!(mesh.positions, expected_positions());
        assert_eq!(mesh.triangles, vec![[0, 1, 2], [3, 4, 5]]);
    }

    #[test]
    fn ascii_several_solids_free_layout() {
        let text = format!(
            "  {ASCII}solid second part\r\nfacet normal 0 0 1 outer loop vertex 5 5 5 vertex 6 5 5 \
             vertex 5 6 5 endloop endfacet endsolid\r\nsolid\nendsolid"
        );
        let mesh = read(text.as_bytes()).unwrap();
        assert_eq!(mesh.positions.len(), 9);
        assert_eq!(mesh.positions[7], [6.0, 5.0, 5.0]);
        assert_eq!(mesh.triangles[2], [6, 7, 8]);
    }

    #[test]
    fn ascii_errors() {
        let cases = [
            (
                "vertex 1 0 0\n    vertex 0 1 0\n  endloop",
                "vertex 1 0 0\n  endloop",
                Some(6),
                ReadErrorKind::Syntax,
                "facet 0: expected `vertex`, found `endloop`",
            ),
            (
                "Vertex 1e0 1.0 +0",
                "Vertex 1e0 one +0",
                Some(12),
                ReadErrorKind::Syntax,
                "facet 1: `one` is not a number (`vertex` coordinate)",
            ),
            (
                "Vertex 1e0 1.0 +0",
                "Vertex 1e0 inf +0",
                Some(12),
                ReadErrorKind::NonFinite,
                "facet 1 corner 1 (vertex 4) has a non-finite coordinate (y = inf)",
            ),
            (
                "endsolid square\n",
                "",
                Some(16),
                ReadErrorKind::Syntax,
                "the file ends inside solid 1 (missing `endsolid`)",
            ),
            (
                "ENDFACET\nendsolid square\n",
                "",
                Some(15),
                ReadErrorKind::Syntax,
                "the file ends inside facet 1 (expected `endfacet`)",
            ),
            (
                "endsolid square\n",
                "endsolid square\nfacet",
                Some(17),
                ReadErrorKind::Syntax,
                "expected `solid` or the end of the file, found `facet`",
            ),
            (
                "FACET NORMAL",
                "FACE NORMAL",
                Some(9),
                ReadErrorKind::Syntax,
                "expected `facet` or `endsolid`, found `FACE`",
            ),
            (
                "normal 0 0 1",
                "normal 0 0",
                Some(3),
                ReadErrorKind::Syntax,
                "facet 0: `outer` is not a number (`normal` coordinate)",
            ),
        ];
        for (from, to, line, kind, message) in cases {
            let text = ASCII.replacen(from, to, 1);
            let e = read(text.as_bytes()).unwrap_err();
            assert_eq!(
                (e.kind, e.location),
                (kind, line.map(Location::Line)),
                "{to:?}"
            );
            assert_eq!(e.message, message);
        }
        assert_eq!(
            read(b"solid empty\nendsolid empty\n").unwrap_err().kind,
            ReadErrorKind::Empty
        );
        let limits = ReadLimits {
            max_vertices: 100,
            max_triangles: 1,
        };
        let e = read_stl(ASCII.as_bytes(), &limits).unwrap_err();
        assert_eq!(e.kind, ReadErrorKind::TooLarge { limit: 1 });
        assert_eq!(e.location, Some(Location::Line(9)));
    }

    #[test]
    fn mutated_bytes_never_panic() {
        let limits = read_limits(30, 10);
        let seeds = [
            ASCII.as_bytes().to_vec(),
            binary(b"solid", &TWO),
            binary(b"", &TWO),
        ];
        let alphabet = b" \n\r-.0123456789eanfxsolidvrtEX\x00\xff";
        read_mutations(0x2545_f491_4f6c_dd1d, &seeds, alphabet, |bytes| {
            if let Ok(mesh) = read_stl(bytes, &limits) {
                assert_eq!(mesh.positions.len(), 3 * mesh.triangles.len());
            }
        });
    }
}

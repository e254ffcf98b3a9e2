//! Format detection from the bytes alone.
//!
//! [`sniff`] looks only at signatures and leading tokens, never parses the whole file, and
//! answers `None` rather than guess. Rules 1 to 4 are the formats' own signatures
//! ([`sniff_signature`]: a magic number, an exact length or a JSON key, which text in another
//! format never has); rules 5 to 7 read leading tokens. In order:
//! 1. GLB: the magic `glTF`.
//! 2. Binary STL: the length is exactly `84 + 50 n` for the `u32` count `n` at byte 80, whatever
//!    the 80-byte header says (many binary exporters start it with `solid`). A text file cannot
//!    pass by accident: four text bytes read as a count give `n > 5 * 10^8`, a 25 GB file.
//! 3. JSON (`{` first, after whitespace and a UTF-8 byte-order mark): glTF if it contains the
//!    key `"asset"` (required in every glTF), else a JSON mesh if it contains `"vertices"`.
//! 4. PLY: the first line is `ply` (`ply\n` or `ply\r\n`).
//! 5. OFF: the first token of the first non-comment line is an `OFF`-family keyword (`OFF`,
//!    `COFF`, `NOFF`, `4OFF`, ...; the reader rejects the unsupported ones with a clear error).
//! 6. ASCII STL: the first token is `solid` (any case) and `facet` or `endsolid` follows within
//!    the first 4 KiB.
//! 7. OBJ: the first non-blank, non-comment line starts with one of the keywords `v`, `vn`,
//!    `vt`, `f`, `o`, `g`, `mtllib`, `usemtl`, `s`.

use crate::formats::off::read as off;
use crate::formats::read::MeshFormat;
use crate::formats::stl::read as stl;

/// Guesses the format of `bytes`; see the module docs for the rules.
pub fn sniff(bytes: &[u8]) -> Option<MeshFormat> {
    sniff_signature(bytes).or_else(|| sniff_leading_tokens(bytes))
}

/// The format named by a signature of `bytes` (rules 1 to 4 of the module docs: GLB, binary
/// STL, a glTF or JSON mesh object, PLY), or `None`. A body declared as one format whose
/// signature names another is certainly not the declared one.
pub fn sniff_signature(bytes: &[u8]) -> Option<MeshFormat> {
    if bytes.starts_with(b"glTF") {
        return Some(MeshFormat::Glb);
    }
    if stl::binary_facet_count(bytes).is_some() {
        return Some(MeshFormat::Stl);
    }
    let text = bytes.strip_prefix(b"\xef\xbb\xbf").unwrap_or(bytes);
    let start = text
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(text.len());
    if text[start..].starts_with(b"{") {
        return if memchr::memmem::find(text, b"\"asset\"").is_some() {
            Some(MeshFormat::Gltf)
        } else if memchr::memmem::find(text, b"\"vertices\"").is_some() {
            Some(MeshFormat::Json)
        } else {
            None
        };
    }
    if bytes.starts_with(b"ply\n") || bytes.starts_with(b"ply\r\n") {
        return Some(MeshFormat::Ply);
    }
    None
}

/// Rules 5 to 7 of the module docs: OFF, ASCII STL and OBJ by their leading tokens.
fn sniff_leading_tokens(bytes: &[u8]) -> Option<MeshFormat> {
    let text = bytes.strip_prefix(b"\xef\xbb\xbf").unwrap_or(bytes);
    if off::first_token(bytes).is_some_and(|t| off::parse_keyword(t).is_some()) {
        return Some(MeshFormat::Off);
    }
    if stl::starts_with_solid(bytes) {
        let head = bytes[..bytes.len().min(4096)].to_ascii_lowercase();
        let after_solid = &head[head.windows(5).position(|w| w == b"solid").unwrap_or(0) + 5..];
        if memchr::memmem::find(after_solid, b"facet").is_some()
            || memchr::memmem::find(after_solid, b"endsolid").is_some()
        {
            return Some(MeshFormat::Stl);
        }
    }
    if looks_like_obj(text) {
        return Some(MeshFormat::Obj);
    }
    None
}

/// Whether the first line that is neither blank nor a `#` comment starts with an OBJ keyword.
fn looks_like_obj(text: &[u8]) -> bool {
    const KEYWORDS: [&[u8]; 9] = [
        b"v", b"vn", b"vt", b"f", b"o", b"g", b"mtllib", b"usemtl", b"s",
    ];
    for line in text.split(|&b| b == b'\n') {
        let line = &line[..memchr::memchr(b'#', line).unwrap_or(line.len())];
        let Some(token) = line
            .split(|b| b.is_ascii_whitespace())
            .find(|t| !t.is_empty())
        else {
            continue;
        };
        // A keyword alone on its line (`v` with nothing after it) is not OBJ data.
        let has_more =
            line.len() > token.len() + (token.as_ptr() as usize - line.as_ptr() as usize);
        return KEYWORDS.contains(&token) && has_more;
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::test_support::binary_stl;

    #[test]
    fn each_format() {
        let cases: [(&[u8], Option<MeshFormat>); 20] = [
            (b"glTF\x02\x00\x00\x00", Some(MeshFormat::Glb)),
            (
                b"  {\"asset\": {\"version\": \"2.0\"}}",
                Some(MeshFormat::Gltf),
            ),
            (
                b"\xef\xbb\xbf\n{\"vertices\": [[0,0,0]], \"faces\": []}",
                Some(MeshFormat::Json),
            ),
            (b"{\"something\": 1}", None),
            (b"ply\nformat ascii 1.0\n", Some(MeshFormat::Ply)),
            (b"ply\r\nformat ascii 1.0\r\n", Some(MeshFormat::Ply)),
            (b"plyx\n", None),
            (b"OFF\n3 1 0\n", Some(MeshFormat::Off)),
            (b"# comment\n\nCOFF 3 1 0\n", Some(MeshFormat::Off)),
            (b"4OFF\n", Some(MeshFormat::Off)),
            (b"solid cube\n  facet normal 0 0 1\n", Some(MeshFormat::Stl)),
            (b"SOLID\nFACET NORMAL 0 0 1\n", Some(MeshFormat::Stl)),
            (b"solid empty\nendsolid empty\n", Some(MeshFormat::Stl)),
            (b"solid but nothing else\n", None),
            (b"# made by hand\nv 0 0 0\nv 1 0 0\n", Some(MeshFormat::Obj)),
            (b"mtllib a.mtl\no cube\n", Some(MeshFormat::Obj)),
            (b"\n\tvn 0 0 1\n", Some(MeshFormat::Obj)),
            (b"s off\n", Some(MeshFormat::Obj)),
            (b"vertex 0 0 0\n", None),
            (b"", None),
        ];
        for (bytes, expected) in cases {
            assert_eq!(
                sniff(bytes),
                expected,
                "{:?}",
                String::from_utf8_lossy(bytes)
            );
        }
        assert_eq!(sniff(b"v\n"), None);
        // Signatures only: text formats are left to the leading-token rules.
        assert_eq!(sniff_signature(b"glTF\x02\x00"), Some(MeshFormat::Glb));
        assert_eq!(sniff_signature(b"ply\n"), Some(MeshFormat::Ply));
        assert_eq!(
            sniff_signature(b"{\"vertices\": []}"),
            Some(MeshFormat::Json)
        );
        assert_eq!(sniff_signature(&binary_stl(b"", 1)), Some(MeshFormat::Stl));
        for text in [&b"v 0 0 0\n"[..], b"OFF\n", b"solid x\nfacet\n", b"{}"] {
            assert_eq!(sniff_signature(text), None, "{text:?}");
        }
        assert_eq!(sniff(b"\x00\x01\x02"), None);
    }

    #[test]
    fn binary_stl_by_length_even_with_a_solid_header() {
        for header in [
            &b""[..],
            b"solid exported binary",
            b"SOLID",
            b"ply\n",
            b"OFF\n",
        ] {
            for n in [0, 1, 3] {
                let bytes = binary_stl(header, n);
                assert_eq!(sniff(&bytes), Some(MeshFormat::Stl), "{header:?} {n}");
            }
        }
        // One byte off: a binary header without `solid` is no known format...
        let mut bytes = binary_stl(b"", 2);
        bytes.pop();
        assert_eq!(sniff(&bytes), None);
        // ... and with `solid` but no `facet` either.
        let mut bytes = binary_stl(b"solid x", 2);
        bytes.push(0);
        assert_eq!(sniff(&bytes), None);
    }
}

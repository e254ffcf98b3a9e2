//! A fast, strict, bounded Wavefront OBJ reader: bytes in, triangle arrays out.
//!
//! Output conventions:
//! - `positions` is `#V x 3` and follows the `v` lines of the file exactly: the k-th `v` line is
//!   vertex k (0-based), including vertices no face refers to. General-purpose readers (tobj)
//!   re-index per object and drop unreferenced vertices; the engine promises that per-vertex
//!   results line up with the `v` lines, hence this reader.
//! - `triangles` is `#T x 3` of 0-based indices into `positions`. Polygons are fan-triangulated
//!   from their first vertex, `(v0, v1, v2), (v0, v2, v3), ...`, which keeps their winding.
//!
//! Accepted syntax:
//! - Lines end with `\n` or `\r\n`; the last line may lack its newline. Line numbers in errors
//!   are 1-based. Fields are separated by spaces or tabs (a stray `\r` counts as a space);
//!   `#` starts a comment anywhere.
//!   Line continuations (`\` at the end of a line) are not supported.
//! - `v x y z [w]`: at least three numbers; further numbers (`w`, vertex colours `r g b`) must be
//!   numbers too but are ignored. NaN and infinite coordinates are rejected.
//! - `f` entries `i`, `i/t`, `i//n`, `i/t/n`, with `t` or `n` possibly empty (`i//`, as some
//!   exporters write): only the position index `i` is used. Positive
//!   indices are 1-based and global over the whole file (objects and groups just concatenate;
//!   a face may refer to a `v` line further down). Negative indices are relative: `-1` is the
//!   last `v` line before the `f` line. Index 0 is an error.
//! - `vt`, `vn`, `vp`, `o`, `g`, `s`, `usemtl` and `mtllib` are skipped (no material file is ever
//!   opened); `l`, `p` and unknown keywords are skipped and counted in
//!   [`ObjMesh::ignored_records`]. Non-UTF-8 bytes are an error inside `v` and `f` records only.
//!
//! Errors are deterministic: the one reported is the first a line-by-line reader would meet,
//! whatever the number of threads.
//!
//! How it is fast: the buffer is split into chunks at line boundaries. Phase 1 counts, per chunk
//! and in parallel, its lines, its `v` records and the triangles its `f` records will yield.
//! Prefix sums give every chunk its first line number, the number of vertices before it (needed
//! to resolve negative indices) and the exact place of its vertices and triangles in the output
//! arrays. Phase 2 then parses all chunks in parallel, straight into disjoint slices of the
//! output arrays, which are allocated once, with exact sizes capped by the limits.

use crate::formats::text::{first_repeat, quote};
use rayon::prelude::*;

/// Limits checked while parsing, before allocation grows past them.
#[derive(Debug, Clone, Copy)]
pub struct ObjLimits {
    /// Most `v` records accepted (further capped at `u32::MAX`, the index type).
    pub max_vertices: usize,
    /// Most triangles accepted, after fan triangulation of polygons.
    pub max_triangles: usize,
}

impl Default for ObjLimits {
    fn default() -> Self {
        Self {
            max_vertices: 50_000_000,
            max_triangles: 100_000_000,
        }
    }
}

/// Positions (in `v` line order, all `v` lines kept, even unreferenced) and triangles.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjMesh {
    /// `#V x 3`, one row per `v` line, in file order.
    pub positions: Vec<[f64; 3]>,
    /// `#T x 3`, 0-based position indices, polygons fan-triangulated with their winding kept.
    pub triangles: Vec<[u32; 3]>,
    /// `f` records read.
    pub polygon_count: usize,
    /// Of those, how many had more than 3 vertices.
    pub triangulated_polygons: usize,
    /// `l`, `p` records and unknown keywords (counted, not an error).
    pub ignored_records: usize,
}

/// Why an OBJ file was rejected; line numbers are 1-based.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ObjError {
    /// Malformed record: bad number, missing coordinate, face with fewer than 3 vertices,
    /// index 0, non-UTF-8 bytes in a `v` or `f` record, ...
    #[error("line {line}: {message}")]
    Syntax { line: usize, message: String },
    /// A face index (as written, possibly negative) points outside the `v` records: all of them
    /// for a positive index, those before the face for a negative one.
    #[error("line {line}: face refers to vertex {index} but only {vertex_count} `v` records exist")]
    IndexOutOfRange {
        line: usize,
        index: i64,
        vertex_count: usize,
    },
    /// A coordinate is NaN or infinite; `vertex` is 0-based.
    #[error("line {line}: vertex {vertex} has a non-finite coordinate")]
    NonFiniteCoordinate { line: usize, vertex: usize },
    /// A polygon lists the same vertex twice; `vertex` is 0-based.
    #[error("line {line}: face uses vertex {vertex} more than once")]
    RepeatedVertex { line: usize, vertex: u32 },
    /// More vertices or triangles than [`ObjLimits`] allows.
    #[error("the file has more than {limit} {what}")]
    TooLarge { what: &'static str, limit: usize },
    /// No `v` records at all.
    #[error("the file has no `v` records")]
    NoVertices,
    /// No `f` records at all.
    #[error("the file has no `f` records")]
    NoFaces,
}

/// Chunks are at least this large: below it, thread hand-off costs more than it saves.
const MIN_CHUNK_BYTES: usize = 1 << 20;

/// Chunks per rayon thread, so that an unlucky slow chunk does not idle the other threads.
const CHUNKS_PER_THREAD: usize = 4;

/// Parses an OBJ file held in memory; see the module docs for the accepted syntax.
pub fn read_obj(bytes: &[u8], limits: &ObjLimits) -> Result<ObjMesh, ObjError> {
    let chunks = CHUNKS_PER_THREAD * rayon::current_num_threads().max(1);
    let chunk_size = bytes.len().div_ceil(chunks).max(MIN_CHUNK_BYTES);
    read_obj_with_chunk_size(bytes, limits, chunk_size)
}

/// [`read_obj`] with an explicit chunk size (bytes, rounded up to the next line end), so that
/// tests can exercise chunk boundaries with small inputs.
fn read_obj_with_chunk_size(
    bytes: &[u8],
    limits: &ObjLimits,
    chunk_size: usize,
) -> Result<ObjMesh, ObjError> {
    let chunks = split_chunks(bytes, chunk_size);

    // Phase 1: exact counts per chunk.
    let counts: Vec<ChunkCounts> = chunks.par_iter().map(|c| count_chunk(c)).collect();
    let total_vertices: usize = counts.iter().map(|c| c.vertices).sum();
    let total_triangles: usize = counts.iter().map(|c| c.triangles).sum();

    // Allocate once, never past the limits: a file over a limit fails at the exact record
    // that crosses it, before anything is written beyond the capped length.
    let max_vertices = limits.max_vertices.min(u32::MAX as usize);
    let max_triangles = limits.max_triangles;
    let mut positions = vec![[0.0f64; 3]; total_vertices.min(max_vertices)];
    let mut triangles = vec![[0u32; 3]; total_triangles.min(max_triangles)];

    // Prefix sums: each chunk's first line, vertices and triangles before it, output slices.
    let mut jobs = Vec::with_capacity(chunks.len());
    let (mut positions_rest, mut triangles_rest) = (&mut positions[..], &mut triangles[..]);
    let (mut first_line, mut vertices_before, mut triangles_before) = (1, 0, 0);
    for (&text, counts) in chunks.iter().zip(&counts) {
        let vertices_end = vertices_before + counts.vertices;
        let n = vertices_end.min(max_vertices) - vertices_before.min(max_vertices);
        let (positions, rest) = std::mem::take(&mut positions_rest).split_at_mut(n);
        positions_rest = rest;
        let triangles_end = triangles_before + counts.triangles;
        let n = triangles_end.min(max_triangles) - triangles_before.min(max_triangles);
        let (triangles, rest) = std::mem::take(&mut triangles_rest).split_at_mut(n);
        triangles_rest = rest;
        jobs.push(ChunkJob {
            text,
            first_line,
            vertices_before,
            triangles_before,
            positions,
            triangles,
        });
        first_line += counts.lines;
        vertices_before = vertices_end;
        triangles_before = triangles_end;
    }

    // Phase 2: parse in parallel. Chunks stop at their first error and are line-disjoint and in
    // file order, so the first failed chunk holds the file's first error.
    let context = Context {
        total_vertices,
        max_vertices,
        max_triangles,
    };
    let results: Vec<Result<ChunkStats, ObjError>> = jobs
        .into_par_iter()
        .map(|job| parse_chunk(job, &context))
        .collect();
    let mut stats = ChunkStats::default();
    for result in results {
        let chunk = result?;
        stats.polygons += chunk.polygons;
        stats.triangulated += chunk.triangulated;
        stats.ignored += chunk.ignored;
    }

    if positions.is_empty() {
        return Err(ObjError::NoVertices);
    }
    if stats.polygons == 0 {
        return Err(ObjError::NoFaces);
    }
    Ok(ObjMesh {
        positions,
        triangles,
        polygon_count: stats.polygons,
        triangulated_polygons: stats.triangulated,
        ignored_records: stats.ignored,
    })
}

/// Splits `bytes` into consecutive chunks of about `chunk_size` bytes, each ending right after
/// a `\n` (the last one at the end of the input).
fn split_chunks(bytes: &[u8], chunk_size: usize) -> Vec<&[u8]> {
    let chunk_size = chunk_size.max(1);
    let mut chunks = Vec::with_capacity(bytes.len() / chunk_size + 1);
    let mut rest = bytes;
    while !rest.is_empty() {
        let end = match memchr::memchr(b'\n', rest.get(chunk_size - 1..).unwrap_or_default()) {
            Some(p) => chunk_size + p,
            None => rest.len(),
        };
        let (chunk, tail) = rest.split_at(end);
        chunks.push(chunk);
        rest = tail;
    }
    chunks
}

/// Byte classes for [`Scanner`]: field bytes, separators, and bytes ending a line's data.
const FIELD: u8 = 0;
const BLANK: u8 = 1;
const STOP: u8 = 2;

/// Space and tab separate fields; `\r` counts as a separator so that `\r\n` needs no special
/// case; `#` (a comment) and `\n` end the data of a line. Everything else, non-ASCII included,
/// belongs to a field, so that malformed bytes reach the number parsers and fail there.
static CLASS: [u8; 256] = {
    let mut class = [FIELD; 256];
    class[b' ' as usize] = BLANK;
    class[b'\t' as usize] = BLANK;
    class[b'\r' as usize] = BLANK;
    class[b'#' as usize] = STOP;
    class[b'\n' as usize] = STOP;
    class
};

/// Walks a chunk line by line in one pass: [`Scanner::field`] yields the fields of the current
/// line, [`Scanner::next_line`] moves past its newline. Phases 1 and 2 both read through it, so
/// their counts agree.
struct Scanner<'a> {
    text: &'a [u8],
    pos: usize,
}

impl<'a> Scanner<'a> {
    fn new(text: &'a [u8]) -> Self {
        Self { text, pos: 0 }
    }

    fn at_end(&self) -> bool {
        self.pos >= self.text.len()
    }

    /// The next field of the current line; `None` once its data ends (at `#` or the newline),
    /// and again on every further call until [`Scanner::next_line`].
    #[inline]
    fn field(&mut self) -> Option<&'a [u8]> {
        let text = self.text;
        let mut i = self.pos;
        while i < text.len() && CLASS[usize::from(text[i])] == BLANK {
            i += 1;
        }
        let start = i;
        while i < text.len() && CLASS[usize::from(text[i])] == FIELD {
            i += 1;
        }
        self.pos = i;
        (i > start).then(|| &text[start..i])
    }

    /// Skips the rest of the current line (a comment, or a record that is not parsed) and its
    /// newline.
    #[inline]
    fn next_line(&mut self) {
        let rest = &self.text[self.pos..];
        self.pos += match rest.first() {
            Some(b'\n') => 1, // the usual case after a fully parsed record
            _ => memchr::memchr(b'\n', rest).map_or(rest.len(), |p| p + 1),
        };
    }
}

/// Phase 1 result for one chunk. `triangles` assumes every `f` record is valid; if one is not,
/// phase 2 fails at or before it, so the counts are exact wherever they matter.
#[derive(Debug, Clone, Copy, Default)]
struct ChunkCounts {
    lines: usize,
    vertices: usize,
    triangles: usize,
}

fn count_chunk(text: &[u8]) -> ChunkCounts {
    let mut counts = ChunkCounts::default();
    let mut scanner = Scanner::new(text);
    while !scanner.at_end() {
        counts.lines += 1;
        match scanner.field() {
            Some(b"v") => counts.vertices += 1,
            Some(b"f") => {
                let fields = std::iter::from_fn(|| scanner.field()).count();
                counts.triangles += fields.saturating_sub(2);
            }
            _ => {}
        }
        scanner.next_line();
    }
    counts
}

/// Everything phase 2 needs about one chunk: its text, where it sits in the file and in the
/// output, and the output slices it fills (exactly its phase 1 counts, capped by the limits).
struct ChunkJob<'a> {
    text: &'a [u8],
    first_line: usize,
    vertices_before: usize,
    triangles_before: usize,
    positions: &'a mut [[f64; 3]],
    triangles: &'a mut [[u32; 3]],
}

/// Whole-file facts shared by all chunks.
struct Context {
    total_vertices: usize,
    max_vertices: usize,
    max_triangles: usize,
}

#[derive(Debug, Clone, Copy, Default)]
struct ChunkStats {
    polygons: usize,
    triangulated: usize,
    ignored: usize,
}

fn parse_chunk(job: ChunkJob<'_>, context: &Context) -> Result<ChunkStats, ObjError> {
    let mut stats = ChunkStats::default();
    let (mut vertices, mut triangles) = (0usize, 0usize); // written so far by this chunk
    let mut polygon: Vec<u32> = Vec::with_capacity(16);
    let mut scanner = Scanner::new(job.text);
    let mut line = job.first_line;
    while !scanner.at_end() {
        match scanner.field().unwrap_or_default() {
            b"v" => {
                let vertex = job.vertices_before + vertices;
                if vertex >= context.max_vertices {
                    return Err(ObjError::TooLarge {
                        what: "vertices",
                        limit: context.max_vertices,
                    });
                }
                let fields = std::iter::from_fn(|| scanner.field());
                job.positions[vertices] = parse_vertex(fields, line, vertex)?;
                vertices += 1;
            }
            b"f" => {
                polygon.clear();
                let vertices_before = job.vertices_before + vertices;
                while let Some(field) = scanner.field() {
                    polygon.push(parse_face_vertex(field, line, vertices_before, context)?);
                }
                if polygon.len() < 3 {
                    return Err(syntax(
                        line,
                        format!("face has {} vertices; at least 3 are needed", polygon.len()),
                    ));
                }
                if let Some(vertex) = first_repeat(&polygon) {
                    return Err(ObjError::RepeatedVertex { line, vertex });
                }
                let n = polygon.len() - 2;
                if job.triangles_before + triangles + n > context.max_triangles {
                    return Err(ObjError::TooLarge {
                        what: "triangles",
                        limit: context.max_triangles,
                    });
                }
                // Fan from the first vertex: (v0, v1, v2), (v0, v2, v3), ...
                let v0 = polygon[0];
                let out = &mut job.triangles[triangles..triangles + n];
                for (t, pair) in out.iter_mut().zip(polygon[1..].windows(2)) {
                    *t = [v0, pair[0], pair[1]];
                }
                triangles += n;
                stats.polygons += 1;
                stats.triangulated += usize::from(polygon.len() > 3);
            }
            b"vt" | b"vn" | b"vp" | b"o" | b"g" | b"s" | b"usemtl" | b"mtllib" => {}
            b"" => {}                // blank or comment line
            _ => stats.ignored += 1, // `l`, `p` and unknown keywords
        }
        scanner.next_line();
        line += 1;
    }
    // A chunk that parsed cleanly filled exactly the slices phase 1 sized for it.
    debug_assert_eq!(
        (vertices, triangles),
        (job.positions.len(), job.triangles.len())
    );
    Ok(stats)
}

fn syntax(line: usize, message: String) -> ObjError {
    ObjError::Syntax { line, message }
}

/// The fields after `v`: `x y z` and optional further numbers (validated, then ignored).
/// `vertex` is the 0-based index of this vertex, for the error.
fn parse_vertex<'a>(
    mut fields: impl Iterator<Item = &'a [u8]>,
    line: usize,
    vertex: usize,
) -> Result<[f64; 3], ObjError> {
    let mut xyz = [0.0; 3];
    for (k, c) in xyz.iter_mut().enumerate() {
        let Some(field) = fields.next() else {
            return Err(syntax(
                line,
                format!("vertex has {k} coordinates; at least 3 are needed"),
            ));
        };
        *c = parse_number(field, line)?;
    }
    for field in fields {
        parse_number(field, line)?;
    }
    if !xyz.iter().all(|c| c.is_finite()) {
        return Err(ObjError::NonFiniteCoordinate { line, vertex });
    }
    Ok(xyz)
}

fn parse_number(field: &[u8], line: usize) -> Result<f64, ObjError> {
    let Ok(text) = std::str::from_utf8(field) else {
        return Err(syntax(line, "non-UTF-8 bytes in a `v` record".into()));
    };
    // std's parser is correctly rounded and fast; it also accepts "nan" and "inf", which the
    // caller rejects as non-finite.
    text.parse()
        .map_err(|_| syntax(line, format!("{} is not a number", quote(field))))
}

/// One `f` field (`i`, `i/t`, `i//n` or `i/t/n`) resolved to a 0-based position index.
/// `vertices_before` counts the `v` records above this line (for negative indices).
fn parse_face_vertex(
    field: &[u8],
    line: usize,
    vertices_before: usize,
    context: &Context,
) -> Result<u32, ObjError> {
    let malformed = || {
        if field.is_ascii() {
            syntax(
                line,
                format!(
                    "{} is not a face vertex (expected i, i/t, i//n or i/t/n)",
                    quote(field)
                ),
            )
        } else {
            syntax(line, "non-UTF-8 bytes in an `f` record".into())
        }
    };
    // The position index, then optionally `/t`, `//n` or `/t/n`: texture and normal indices
    // are not used, but must be integers where present (some exporters leave them empty:
    // `1//`, `1/`, `1/2/`).
    let (index, tail) = parse_int_prefix(field).ok_or_else(malformed)?;
    if let Some(tail) = tail.strip_prefix(b"/") {
        let optional_int = |f: &[u8]| f.is_empty() || parse_int(f).is_some();
        let well_formed = match tail.iter().position(|&b| b == b'/') {
            Some(p) => optional_int(&tail[..p]) && optional_int(&tail[p + 1..]),
            None => optional_int(tail),
        };
        if !well_formed {
            return Err(malformed());
        }
    } else if !tail.is_empty() {
        return Err(malformed());
    }
    let resolved = if index > 0 {
        let i = index.unsigned_abs();
        if i > context.total_vertices as u64 {
            return Err(ObjError::IndexOutOfRange {
                line,
                index,
                vertex_count: context.total_vertices,
            });
        }
        i - 1
    } else if index < 0 {
        let back = index.unsigned_abs();
        if back > vertices_before as u64 {
            return Err(ObjError::IndexOutOfRange {
                line,
                index,
                vertex_count: vertices_before,
            });
        }
        vertices_before as u64 - back
    } else {
        return Err(syntax(
            line,
            "vertex index 0 (OBJ indices start at 1; negative ones count back)".into(),
        ));
    };
    // Only reachable with more than u32::MAX `v` records, which fail the vertex limit anyway.
    u32::try_from(resolved).map_err(|_| ObjError::TooLarge {
        what: "vertices",
        limit: context.max_vertices,
    })
}

/// A decimal integer with an optional sign; `None` if malformed or beyond `i64`.
fn parse_int(field: &[u8]) -> Option<i64> {
    match parse_int_prefix(field)? {
        (value, []) => Some(value),
        _ => None,
    }
}

/// The decimal integer (optional sign, at least one digit) at the start of `field` and the
/// bytes after it; `None` if there is none or it is beyond `i64`. Hand-written because face
/// indices are the bulk of a mesh file and need no float machinery.
#[inline]
fn parse_int_prefix(field: &[u8]) -> Option<(i64, &[u8])> {
    let (negative, rest) = match field.split_first() {
        Some((b'-', rest)) => (true, rest),
        Some((b'+', rest)) => (false, rest),
        _ => (false, field),
    };
    let digits = rest.iter().take_while(|b| b.is_ascii_digit()).count();
    if digits == 0 {
        return None;
    }
    let mut value: i64 = 0;
    for &b in &rest[..digits] {
        value = value.checked_mul(10)?.checked_add(i64::from(b - b'0'))?;
    }
    Some((if negative { -value } else { value }, &rest[digits..]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::shapes::SplitMix64;

    /// Reads with one chunk and with tiny chunks, checks they agree, returns the result.
    fn read_all_ways(bytes: &[u8], limits: &ObjLimits) -> Result<ObjMesh, ObjError> {
        let single = read_obj_with_chunk_size(bytes, limits, usize::MAX);
        for chunk_size in [1, 7, 64] {
            assert_eq!(
                read_obj_with_chunk_size(bytes, limits, chunk_size),
                single,
                "chunk size {chunk_size}"
            );
        }
        assert_eq!(read_obj(bytes, limits), single);
        single
    }

    fn check(text: &str) -> Result<ObjMesh, ObjError> {
        read_all_ways(text.as_bytes(), &ObjLimits::default())
    }

    fn syntax_line(result: Result<ObjMesh, ObjError>) -> usize {
        match result {
            Err(ObjError::Syntax { line, .. }) => line,
            other => panic!("expected a syntax error, got {other:?}"),
        }
    }

    const SQUARE: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n";

    #[test]
    fn single_triangle() {
        let mesh = check("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
        assert_eq!(
            mesh.positions,
            vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
        );
        assert_eq!(mesh.triangles, vec![[0, 1, 2]]);
        assert_eq!(mesh.polygon_count, 1);
        assert_eq!(mesh.triangulated_polygons, 0);
        assert_eq!(mesh.ignored_records, 0);
    }

    #[test]
    fn index_forms() {
        let text = format!(
            "{SQUARE}vt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\n\
             f 1/1 2/2 3/3\nf 1//1 3//1 4//1\nf 1/1/1 2/2/1 4/3/1\nf -4 -3 -1\nf -2/1/1 -1//1 -4/2\n\
             f 1// 2// 3//\nf 1/ 2/1/ 3/1\n"
        );
        let mesh = check(&text).unwrap();
        assert_eq!(
            mesh.triangles,
            vec![
                [0, 1, 2],
                [0, 2, 3],
                [0, 1, 3],
                [0, 1, 3],
                [2, 3, 0],
                [0, 1, 2],
                [0, 1, 2]
            ]
        );
        for bad in [
            "f 1/x 2 3\n",
            "f 1//x 2 3\n",
            "f 1/// 2 3\n",
            "f 1/1/1/1 2 3\n",
        ] {
            assert!(check(&format!("{SQUARE}{bad}")).is_err(), "{bad}");
        }
    }

    #[test]
    fn negative_indices_are_relative_to_the_line() {
        // -1 means the latest `v` above the `f` line, not the last of the file.
        let mesh = check("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\nv 5 5 5\nf -4 -3 -1\n").unwrap();
        assert_eq!(mesh.triangles, vec![[0, 1, 2], [0, 1, 3]]);
    }

    #[test]
    fn polygons_are_fan_triangulated_keeping_winding() {
        let text = "v 0 0 0\nv 1 0 0\nv 2 1 0\nv 1 2 0\nv 0 1 0\nf 1 2 3 4\nf 5 4 3 2 1\n";
        let mesh = check(text).unwrap();
        assert_eq!(
            mesh.triangles,
            vec![[0, 1, 2], [0, 2, 3], [4, 3, 2], [4, 2, 1], [4, 1, 0]]
        );
        assert_eq!(mesh.polygon_count, 2);
        assert_eq!(mesh.triangulated_polygons, 2);
    }

    #[test]
    fn objects_and_groups_use_global_indices() {
        let text = "mtllib scene.mtl\no first\ng a\nusemtl red\ns 1\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n\
                    o second\ng b\nusemtl blue\ns off\nv 0 0 1\nv 1 0 1\nv 0 1 1\nf 4 5 6\nf -3 -2 -1\n";
        let mesh = check(text).unwrap();
        assert_eq!(mesh.positions.len(), 6);
        assert_eq!(mesh.triangles, vec![[0, 1, 2], [3, 4, 5], [3, 4, 5]]);
        assert_eq!(mesh.ignored_records, 0);
    }

    #[test]
    fn unreferenced_vertices_are_kept_in_order() {
        let text = "v 9 9 9\nv 0 0 0\nv 8 8 8\nv 1 0 0\nv 0 1 0\nv 7 7 7\nf 2 4 5\n";
        let mesh = check(text).unwrap();
        let xs: Vec<f64> = mesh.positions.iter().map(|p| p[0]).collect();
        assert_eq!(xs, vec![9.0, 0.0, 8.0, 1.0, 0.0, 7.0]);
        assert_eq!(mesh.triangles, vec![[1, 3, 4]]);
    }

    #[test]
    fn forward_references_are_allowed() {
        let mesh = check("f 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n").unwrap();
        assert_eq!(mesh.triangles, vec![[0, 1, 2]]);
    }

    #[test]
    fn crlf_comments_blanks_and_missing_final_newline() {
        let text = "# header\r\n\r\n  v 0 0 0 # origin\r\nv\t1 0 0\r\nv 0 1 0#tight\r\n\t\r\n\
                    f 1 2 3 # face\r\nf 3 2 1";
        let mesh = check(text).unwrap();
        assert_eq!(mesh.positions[1], [1.0, 0.0, 0.0]);
        assert_eq!(mesh.triangles, vec![[0, 1, 2], [2, 1, 0]]);
        assert_eq!(mesh.ignored_records, 0);
        // Line numbers still count CRLF lines and the unterminated last one.
        let err = check("v 0 0 0\r\nv 1 0 0\r\nv 0 1 0\r\nf 1 2 x").unwrap_err();
        assert_eq!(syntax_line(Err(err)), 4);
    }

    #[test]
    fn extra_vertex_numbers_are_ignored() {
        let text = "v 0 0 0 1\nv 1 0 0 0.5 0.2 0.3\nv 0 1 0 1 0 0 1\nf 1 2 3\n";
        let mesh = check(text).unwrap();
        assert_eq!(mesh.positions[1], [1.0, 0.0, 0.0]);
        assert_eq!(mesh.positions[2], [0.0, 1.0, 0.0]);
    }

    #[test]
    fn number_formats() {
        let mesh = check("v 1e-3 -2.5E+2 +.5\nv 1. 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
        assert_eq!(mesh.positions[0], [1e-3, -250.0, 0.5]);
        assert_eq!(mesh.positions[1], [1.0, 0.0, 0.0]);
    }

    #[test]
    fn ignored_records_are_counted() {
        let text = format!(
            "{SQUARE}l 1 2\np 3\ncstype bezier\nvp 0.5\nf 1 2 3\nfoo bar\nmtllib /etc/passwd\n"
        );
        let mesh = check(&text).unwrap();
        assert_eq!(mesh.ignored_records, 4);
        assert_eq!(mesh.polygon_count, 1);
    }

    #[test]
    fn non_utf8_is_tolerated_outside_v_and_f() {
        let mut bytes = b"# caf\xe9\nv 0 0 0\nv 1 0 0\nv 0 1 0\n".to_vec();
        bytes.extend_from_slice(b"o obj\xff\xfe\ng \x80\nf 1 2 3 # \xc3\n");
        let mesh = read_all_ways(&bytes, &ObjLimits::default()).unwrap();
        assert_eq!(mesh.triangles.len(), 1);
    }

    #[test]
    fn non_utf8_in_v_or_f_is_a_syntax_error() {
        let limits = ObjLimits::default();
        let v = b"v 0 0 0\nv 1 \xe9 0\nv 0 1 0\nf 1 2 3\n";
        assert_eq!(syntax_line(read_all_ways(v, &limits)), 2);
        let f = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\xff\n";
        assert_eq!(syntax_line(read_all_ways(f, &limits)), 4);
    }

    #[test]
    fn syntax_errors_name_the_line() {
        let cases: [(&str, usize); 12] = [
            ("v 0 0 0\nv 1 0\n", 2),                         // missing coordinate
            ("v 0 0 0\nv\n", 2),                             // no coordinates
            ("v 0 0 0\nv 1 0 zero\n", 2),                    // bad number
            ("v 0 0 0\nv 1 0 0 w\n", 2),                     // bad extra number
            ("v 0 0 0\nv 1 0 0\nf 1 2\n", 3),                // too few face vertices
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", 4),     // index 0
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3x\n", 4),    // trailing junk
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2//1/ 3\n", 4), // a fourth field
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2/a 3\n", 4),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2/1/1/1 3\n", 4),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999\n", 4),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 - 3\n", 4),
        ];
        for (text, line) in cases {
            assert_eq!(syntax_line(check(text)), line, "{text:?}");
        }
    }

    #[test]
    fn index_out_of_range_keeps_the_written_index() {
        let err = check("v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 1 2 4\n").unwrap_err();
        assert_eq!(
            err,
            ObjError::IndexOutOfRange {
                line: 5,
                index: 4,
                vertex_count: 3
            }
        );
        // Negative indices only see the `v` lines above.
        let err = check("v 0 0 0\nv 1 0 0\nf -1 -2 -3\nv 0 1 0\n").unwrap_err();
        assert_eq!(
            err,
            ObjError::IndexOutOfRange {
                line: 3,
                index: -3,
                vertex_count: 2
            }
        );
        assert_eq!(
            err.to_string(),
            "line 3: face refers to vertex -3 but only 2 `v` records exist"
        );
    }

    #[test]
    fn non_finite_coordinates() {
        for bad in ["nan", "inf", "-inf", "NaN", "infinity", "1e999"] {
            let text = format!("v 0 0 0\nv 1 {bad} 0\nv 0 1 0\nf 1 2 3\n");
            assert_eq!(
                check(&text),
                Err(ObjError::NonFiniteCoordinate { line: 2, vertex: 1 }),
                "{bad}"
            );
        }
    }

    #[test]
    fn repeated_vertex() {
        let text = format!("{SQUARE}f 1 2 3\nf 1 2 3 -3\n");
        assert_eq!(
            check(&text),
            Err(ObjError::RepeatedVertex { line: 6, vertex: 1 })
        );
        // Large polygons take the hashing path; same answer: the first repeat in order.
        let mut big = String::new();
        for i in 0..40 {
            big.push_str(&format!("v {i} 0 0\n"));
        }
        let face: Vec<String> = (1..=40).chain([7, 3]).map(|i| i.to_string()).collect();
        big.push_str(&format!("f {}\n", face.join(" ")));
        assert_eq!(
            check(&big),
            Err(ObjError::RepeatedVertex {
                line: 41,
                vertex: 6
            })
        );
    }

    #[test]
    fn empty_inputs() {
        assert_eq!(check(""), Err(ObjError::NoVertices));
        assert_eq!(check("# nothing\n\n"), Err(ObjError::NoVertices));
        assert_eq!(check("v 0 0 0\nv 1 0 0\n"), Err(ObjError::NoFaces));
        assert_eq!(
            check("f 1 2 3\n"),
            Err(ObjError::IndexOutOfRange {
                line: 1,
                index: 1,
                vertex_count: 0
            })
        );
    }

    #[test]
    fn limits() {
        let text = format!("{SQUARE}f 1 2 3 4\nf 1 2 3\n").into_bytes();
        let exact = ObjLimits {
            max_vertices: 4,
            max_triangles: 3,
        };
        assert_eq!(read_all_ways(&text, &exact).unwrap().triangles.len(), 3);
        let few_vertices = ObjLimits {
            max_vertices: 3,
            ..exact
        };
        assert_eq!(
            read_all_ways(&text, &few_vertices),
            Err(ObjError::TooLarge {
                what: "vertices",
                limit: 3
            })
        );
        let few_triangles = ObjLimits {
            max_triangles: 2,
            ..exact
        };
        assert_eq!(
            read_all_ways(&text, &few_triangles),
            Err(ObjError::TooLarge {
                what: "triangles",
                limit: 2
            })
        );
        // An error before the record crossing a limit wins, as in a line-by-line reader.
        let text = format!("{SQUARE}f 1 2 x\nf 1 2 3 4\nf 1 2 3\n").into_bytes();
        assert_eq!(syntax_line(read_all_ways(&text, &few_triangles)), 5);
        assert_eq!(
            ObjError::TooLarge {
                what: "vertices",
                limit: 3
            }
            .to_string(),
            "the file has more than 3 vertices"
        );
    }

    /// A valid OBJ of `n` lines, then `bad` inserted as line `at` (1-based).
    fn long_file_with(bad: &str, at: usize, n: usize) -> String {
        let mut lines = vec!["v 0 0 0", "v 1 0 0", "v 0 1 0"];
        while lines.len() < n {
            lines.push("f 1 2 3");
        }
        lines.insert(at - 1, bad);
        lines.join("\n") + "\n"
    }

    #[test]
    fn errors_in_later_chunks_name_the_right_line() {
        let limits = ObjLimits::default();
        let cases = [
            (
                "f 1 2 9",
                ObjError::IndexOutOfRange {
                    line: 157,
                    index: 9,
                    vertex_count: 3,
                },
            ),
            (
                "f 1 2 -9",
                ObjError::IndexOutOfRange {
                    line: 157,
                    index: -9,
                    vertex_count: 3,
                },
            ),
            (
                "v 1 nan 2",
                ObjError::NonFiniteCoordinate {
                    line: 157,
                    vertex: 3,
                },
            ),
            (
                "f 1 2 1",
                ObjError::RepeatedVertex {
                    line: 157,
                    vertex: 0,
                },
            ),
        ];
        for (bad, expected) in cases {
            let text = long_file_with(bad, 157, 300);
            for chunk_size in [1, 16, 100, 1000] {
                let got = read_obj_with_chunk_size(text.as_bytes(), &limits, chunk_size);
                assert_eq!(got, Err(expected.clone()), "{bad} / {chunk_size}");
            }
        }
        let text = long_file_with("f 1 2", 157, 300);
        for chunk_size in [1, 16, 100, 1000] {
            let got = read_obj_with_chunk_size(text.as_bytes(), &limits, chunk_size);
            assert_eq!(syntax_line(got), 157);
        }
        // Two errors in different chunks: the earlier one is reported.
        let text = long_file_with("f 1 2 9", 250, 300);
        let text = text.replacen("f 1 2 3\n", "f 0 1 2\n", 100);
        for chunk_size in [1, 16, 100, 1000] {
            let got = read_obj_with_chunk_size(text.as_bytes(), &limits, chunk_size);
            assert_eq!(syntax_line(got), 4, "{chunk_size}");
        }
    }

    #[test]
    fn chunk_splitting() {
        let text = b"a\nbb\nccc\n\nd";
        for size in 1..text.len() + 2 {
            let chunks = split_chunks(text, size);
            assert_eq!(chunks.concat(), text.to_vec());
            for c in &chunks[..chunks.len() - 1] {
                assert!(c.ends_with(b"\n") && c.len() >= size.min(text.len()));
            }
        }
        assert!(split_chunks(b"", 4).is_empty());
    }

    /// A random valid OBJ mixing every supported form; with `vertices` vertices up front
    /// plus more interleaved.
    fn random_obj(rng: &mut SplitMix64, vertices: usize, faces: usize) -> String {
        let mut out = String::new();
        let mut count = 0usize;
        let vertex = |out: &mut String, rng: &mut SplitMix64, count: &mut usize| {
            let x = (rng.next_u64() as f64 / u64::MAX as f64 - 0.5) * 1e3;
            let sep = if rng.below(4) == 0 { "\t" } else { " " };
            out.push_str(&format!("v {x}{sep}{} {:e}", rng.below(100), x / 7.0));
            if rng.below(5) == 0 {
                out.push_str(" 1.0 0.5 0.25");
            }
            *count += 1;
        };
        for _ in 0..vertices {
            vertex(&mut out, rng, &mut count);
            out.push_str(if rng.below(3) == 0 { "\r\n" } else { "\n" });
        }
        for _ in 0..faces {
            match rng.below(12) {
                0 => vertex(&mut out, rng, &mut count),
                1 => out.push_str("# a comment"),
                2 => out.push_str(&format!("o part{}", rng.below(9))),
                3 => out.push_str("vt 0.5 0.5"),
                4 => out.push_str("l 1 2"),
                _ => {
                    let n = (3 + rng.below(4) as usize).min(count);
                    let mut picked: Vec<usize> = Vec::new();
                    while picked.len() < n {
                        let v = rng.below(count as u64) as usize;
                        if !picked.contains(&v) {
                            picked.push(v);
                        }
                    }
                    out.push('f');
                    for v in picked {
                        let i = if rng.below(2) == 0 {
                            (v + 1).to_string()
                        } else {
                            format!("-{}", count - v)
                        };
                        let form = match rng.below(4) {
                            0 => i,
                            1 => format!("{i}/1"),
                            2 => format!("{i}//2"),
                            _ => format!("{i}/3/-1"),
                        };
                        out.push(' ');
                        out.push_str(&form);
                    }
                }
            }
            out.push_str(if rng.below(3) == 0 { "\r\n" } else { "\n" });
        }
        out
    }

    #[test]
    fn parity_between_chunkings() {
        let mut rng = SplitMix64::new(0x9e37_79b9_7f4a_7c15);
        let limits = ObjLimits::default();
        for round in 0..20 {
            let text = random_obj(&mut rng, 5 + round * 3, 200);
            let single = read_obj_with_chunk_size(text.as_bytes(), &limits, usize::MAX).unwrap();
            let chunked = read_obj_with_chunk_size(text.as_bytes(), &limits, 64).unwrap();
            assert_eq!(chunked, single);
            assert!(single.polygon_count > 0 && single.triangles.len() >= single.polygon_count);

            // With one line corrupted, every chunking still reports the same first error.
            let mut lines: Vec<&str> = text.lines().collect();
            let at = rng.below(lines.len() as u64) as usize;
            let bad = ["f 1 2", "v 1 2", "f 0 1 2", "v nan 0 0", "f 1 1 2"][round % 5];
            lines[at] = bad;
            let corrupt = lines.join("\n");
            let single = read_obj_with_chunk_size(corrupt.as_bytes(), &limits, usize::MAX);
            assert!(single.is_err());
            for chunk_size in [1, 64, 300] {
                let got = read_obj_with_chunk_size(corrupt.as_bytes(), &limits, chunk_size);
                assert_eq!(got, single, "round {round}, chunk size {chunk_size}");
            }
        }
    }

    #[test]
    fn mutated_bytes_never_panic_and_chunkings_agree() {
        let mut rng = SplitMix64::new(0x2545_f491_4f6c_dd1d);
        let limits = ObjLimits {
            max_vertices: 40,
            max_triangles: 60,
        };
        let alphabet = b" \t\r\n#/-+.0123456789eEnafvlpx\xff\xc3";
        for _ in 0..300 {
            let mut bytes = random_obj(&mut rng, 6, 30).into_bytes();
            for _ in 0..1 + rng.below(4) {
                let at = rng.below(bytes.len() as u64) as usize;
                bytes[at] = alphabet[rng.below(alphabet.len() as u64) as usize];
            }
            let single = read_obj_with_chunk_size(&bytes, &limits, usize::MAX);
            for chunk_size in [1, 13, 64] {
                assert_eq!(
                    read_obj_with_chunk_size(&bytes, &limits, chunk_size),
                    single
                );
            }
        }
    }

    /// Timing on a generated 1M-vertex / 2M-face mesh, in the style of the benchmark file.
    /// Run with `cargo test --release --lib formats::obj -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn time_large_mesh() {
        let side = 1024usize;
        let mut text = String::with_capacity(120 << 20);
        // Points on the unit sphere printed like `%.17g`, as the benchmark file is.
        for i in 0..side * side + 2 {
            let (theta, phi) = (
                i as f64 * 2.399_963,
                (1.0 - 2.0 * i as f64 / (side * side + 1) as f64).acos(),
            );
            let (x, y, z) = (phi.sin() * theta.cos(), phi.sin() * theta.sin(), phi.cos());
            text.push_str(&format!("v {x:.17} {y:.17} {z:.17}\n"));
        }
        // 2^21 faces over the 2^20 + 2 vertices, wrapping around like a torus.
        let n = side * side + 2;
        for cell in 0..side * side {
            let [a, b, c, d] = [0, 1, side, side + 1].map(|o| (cell + o) % n + 1);
            text.push_str(&format!("f {a} {b} {d}\nf {a} {d} {c}\n"));
        }
        let bytes = text.into_bytes();
        let start = std::time::Instant::now();
        let mesh = read_obj(&bytes, &ObjLimits::default()).unwrap();
        let elapsed = start.elapsed();
        eprintln!(
            "{} MB, {} vertices, {} triangles, {} threads: {:?}",
            bytes.len() >> 20,
            mesh.positions.len(),
            mesh.triangles.len(),
            rayon::current_num_threads(),
            elapsed
        );
    }
}

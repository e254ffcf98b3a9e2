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
mod tests;

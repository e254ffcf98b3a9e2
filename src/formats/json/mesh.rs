//! The JSON mesh input (docs/api.md, "JSON mesh"): `{"vertices": [[x, y, z], ...], "faces": [[i, j, k], ...]}`,
//! or `"tets": [[i, j, k, l], ...]` instead of `faces`, with 0-based indices.
//!
//! - `vertices` rows may have any length `n >= 2` (a complex in R^n), all the same length; their
//!   order is the vertex order of every result.
//! - `faces` rows have at least 3 indices; longer rows (polygons) are fan-triangulated from their
//!   first vertex, `(v0, v1, v2), (v0, v2, v3), ...`, which keeps their winding. `tets` rows have
//!   exactly 4. Exactly one of `faces` and `tets` must be present; other keys are ignored.
//! - Indices are non-negative integers (`2.0` is accepted as 2; `2.5` and `-1` are not).
//!
//! Errors (format [`MeshFormat::Json`]): a problem inside a row names it with
//! `Location::Element("vertex" | "face" | "tet", row)` (0-based); malformed JSON carries
//! serde_json's line (`Location::Line`) with the column in the message. JSON has no NaN, but a
//! number too large for `f64` (`1e999`) is reported as [`ReadErrorKind::NonFinite`] for its
//! vertex. Counts are checked against [`ReadLimits`] as rows are read (tetrahedra count against
//! `max_triangles`); the arrays only grow as rows arrive, so memory is bounded by the input.
//!
//! Output: [`write_json_mesh`] writes `{"vertices": [...], "faces": [...]}` back (any
//! dimension), numbers in shortest round-trip form, rows in the given order.
//!
//! How it is fast: a streaming serde visitor (no `serde_json::Value` tree) pushes every row
//! straight into flat arrays, checking it as it goes.

use std::fmt;
use std::io::Write;

use serde::de::{self, DeserializeSeed, Deserializer, IgnoredAny, MapAccess, SeqAccess, Visitor};

use crate::formats::write::{
    MeshWriteError, Precision, Records, check_mesh, push_f64s, push_indices, push_u64,
};
use crate::formats::{
    FormatErrors, Location, MeshFormat, ReadError, ReadErrorKind, ReadLimits, ReadMesh,
};

/// A simplicial complex read from a JSON mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct JsonComplex {
    /// Length of every `vertices` row (the ambient dimension n).
    pub dimension: usize,
    /// `#V * dimension` coordinates, row-major, in the file's vertex order.
    pub coordinates: Vec<f64>,
    pub cells: Cells,
}

impl JsonComplex {
    pub fn vertex_count(&self) -> usize {
        self.coordinates.len() / self.dimension.max(1)
    }
}

/// The cells of a [`JsonComplex`] (`faces`, polygons fan-triangulated, or `tets`): the
/// engine's type, so that `engine::nd::AnyComplex::new` takes them as they are.
pub use crate::engine::nd::Cells;

/// Reads a JSON mesh into a [`JsonComplex`] (any dimension, triangles or tetrahedra).
pub fn read_json_complex(bytes: &[u8], limits: &ReadLimits) -> Result<JsonComplex, ReadError> {
    let bytes = bytes.strip_prefix(b"\xef\xbb\xbf").unwrap_or(bytes);
    let mut state = State::new(limits);
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let parsed = Top(&mut state).deserialize(&mut de).and_then(|()| de.end());
    if let Err(e) = parsed {
        return Err(state.error.take().unwrap_or_else(|| state.map_serde(&e)));
    }
    state.finish()
}

/// Reads a JSON mesh of triangles in R^3 into a [`ReadMesh`]; other complexes are
/// [`ReadErrorKind::Unsupported`] here (callers that take them read [`read_json_complex`] and
/// split with [`JsonComplex::into_surface_mesh`], as the service's mesh routes do).
pub fn read_json_mesh(bytes: &[u8], limits: &ReadLimits) -> Result<ReadMesh, ReadError> {
    read_json_complex(bytes, limits)?
        .into_surface_mesh()
        .map_err(|complex| ReadError {
            format: MeshFormat::Json,
            kind: ReadErrorKind::Unsupported,
            location: None,
            message: match complex.cells {
                Cells::Tetrahedra(_) => {
                    "a tetrahedral complex (`tets`) is not a surface mesh in R^3".into()
                }
                Cells::Triangles(_) => format!(
                    "the vertices are points in R^{}; a surface mesh here is in R^3",
                    complex.dimension
                ),
            },
        })
}

impl JsonComplex {
    /// The complex as a triangle mesh in R^3 (`ReadMesh`), or itself back when it is
    /// something else: triangles in R^n with `n != 3`, or tetrahedra.
    pub fn into_surface_mesh(self) -> Result<ReadMesh, JsonComplex> {
        match self.cells {
            Cells::Triangles(triangles) if self.dimension == 3 => Ok(ReadMesh {
                positions: self
                    .coordinates
                    .chunks_exact(3)
                    .map(|c| [c[0], c[1], c[2]])
                    .collect(),
                triangles,
            }),
            cells => Err(JsonComplex { cells, ..self }),
        }
    }
}

/// Everything the visitors share: the output so far, where the parser is, the first error.
struct State<'l> {
    limits: &'l ReadLimits,
    dimension: Option<usize>,
    coordinates: Vec<f64>,
    vertex_rows: usize,
    /// Set once the `vertices` array has been read completely.
    vertex_count: Option<usize>,
    triangles: Vec<[u32; 3]>,
    face_rows: usize,
    /// `(first triangle, triangles, row)` for every `faces` row longer than 3, to name the row of
    /// a triangle found out of range after the fact (when `faces` came before `vertices`).
    polygons: Vec<(usize, usize, usize)>,
    tets: Vec<[u32; 4]>,
    seen: Seen,
    /// The row being read, for error locations.
    context: Option<(&'static str, usize)>,
    /// A structured error raised inside a visitor (serde only carries a message).
    error: Option<ReadError>,
    /// Scratch for the indices of one cell row.
    row: Vec<u64>,
}

#[derive(Default)]
struct Seen {
    vertices: bool,
    faces: bool,
    tets: bool,
}

impl<'l> State<'l> {
    fn new(limits: &'l ReadLimits) -> Self {
        Self {
            limits,
            dimension: None,
            coordinates: Vec::new(),
            vertex_rows: 0,
            vertex_count: None,
            triangles: Vec::new(),
            face_rows: 0,
            polygons: Vec::new(),
            tets: Vec::new(),
            seen: Seen::default(),
            context: None,
            error: None,
            row: Vec::with_capacity(8),
        }
    }

    /// Records a structured error at the current row and returns the serde error that aborts
    /// the parse.
    fn fail<E: de::Error>(&mut self, kind: ReadErrorKind, message: String) -> E {
        self.error = Some(ReadError {
            format: MeshFormat::Json,
            kind,
            location: self.context.map(|(what, i)| Location::Element(what, i)),
            message,
        });
        E::custom("invalid JSON mesh")
    }

    /// A serde_json error as a [`ReadError`]: inside a row, type and value errors name the row;
    /// malformed JSON names the line.
    fn map_serde(&self, e: &serde_json::Error) -> ReadError {
        let full = e.to_string();
        let position = format!(" at line {} column {}", e.line(), e.column());
        let message = full.strip_suffix(&position).unwrap_or(&full);
        let out_of_range = message.starts_with("number out of range");
        let (kind, location, message) = match self.context {
            Some(("vertex", i)) if out_of_range => (
                ReadErrorKind::NonFinite,
                Location::Element("vertex", i),
                format!(
                    "vertex {i} has a coordinate beyond the range of f64 (line {}, column {})",
                    e.line(),
                    e.column()
                ),
            ),
            Some((what, i))
                if out_of_range || e.classify() == serde_json::error::Category::Data =>
            {
                (
                    ReadErrorKind::Syntax,
                    Location::Element(what, i),
                    format!(
                        "{what} {i}: {message} (line {}, column {})",
                        e.line(),
                        e.column()
                    ),
                )
            }
            _ => (
                ReadErrorKind::Syntax,
                Location::Line(e.line()),
                format!("{message} (column {})", e.column()),
            ),
        };
        FormatErrors(MeshFormat::Json).at(kind, location, message)
    }

    /// Checks a finished cell row (`what` is "face" or "tet") and returns its indices.
    fn check_cell<E: de::Error>(&mut self, what: &'static str, i: usize) -> Result<(), E> {
        let n = self.row.len();
        if what == "tet" && n != 4 {
            let m = format!("tet {i} has {n} vertices; a tetrahedron has 4");
            return Err(self.fail(ReadErrorKind::Syntax, m));
        }
        if n < 3 {
            let m = format!("face {i} has {n} vertices; at least 3 are needed");
            return Err(self.fail(ReadErrorKind::Syntax, m));
        }
        if let Some(v) = first_repeat(&self.row) {
            let m = format!("{what} {i} uses vertex {v} more than once");
            return Err(self.fail(ReadErrorKind::RepeatedVertex, m));
        }
        let bound = self.vertex_count.map_or(u64::from(u32::MAX), |n| n as u64);
        if let Some(&v) = self.row.iter().find(|&&v| v >= bound) {
            let m = out_of_range_message(what, i, v, self.vertex_count);
            return Err(self.fail(ReadErrorKind::IndexOutOfRange, m));
        }
        Ok(())
    }

    /// Final checks once the whole document is read.
    fn finish(mut self) -> Result<JsonComplex, ReadError> {
        let plain = |kind, message: &str| ReadError {
            format: MeshFormat::Json,
            kind,
            location: None,
            message: message.into(),
        };
        if !self.seen.vertices {
            return Err(plain(
                ReadErrorKind::Syntax,
                "the JSON mesh has no `vertices` field",
            ));
        }
        if !self.seen.faces && !self.seen.tets {
            return Err(plain(
                ReadErrorKind::Syntax,
                "the JSON mesh has neither a `faces` nor a `tets` field",
            ));
        }
        let Some(dimension) = self.dimension else {
            return Err(plain(ReadErrorKind::Empty, "`vertices` is empty"));
        };
        let (what, rows) = if self.seen.faces {
            ("faces", self.face_rows)
        } else {
            ("tets", self.tets.len())
        };
        if rows == 0 {
            return Err(plain(ReadErrorKind::Empty, &format!("`{what}` is empty")));
        }
        // Cells read before `vertices` were only checked against u32; check them now.
        let n = self.vertex_rows;
        let bad_triangle = self
            .triangles
            .iter()
            .enumerate()
            .find_map(|(t, tri)| tri.iter().find(|&&v| v as usize >= n).map(|&v| (t, v)));
        if let Some((t, v)) = bad_triangle {
            let row = face_row_of(&self.polygons, t);
            self.context = Some(("face", row));
            let m = out_of_range_message("face", row, u64::from(v), Some(n));
            return Err(self.located(ReadErrorKind::IndexOutOfRange, m));
        }
        let bad_tet = self
            .tets
            .iter()
            .enumerate()
            .find_map(|(r, tet)| tet.iter().find(|&&v| v as usize >= n).map(|&v| (r, v)));
        if let Some((row, v)) = bad_tet {
            self.context = Some(("tet", row));
            let m = out_of_range_message("tet", row, u64::from(v), Some(n));
            return Err(self.located(ReadErrorKind::IndexOutOfRange, m));
        }
        let cells = if self.seen.faces {
            Cells::Triangles(self.triangles)
        } else {
            Cells::Tetrahedra(self.tets)
        };
        Ok(JsonComplex {
            dimension,
            coordinates: self.coordinates,
            cells,
        })
    }

    fn located(&self, kind: ReadErrorKind, message: String) -> ReadError {
        ReadError {
            format: MeshFormat::Json,
            kind,
            location: self.context.map(|(what, i)| Location::Element(what, i)),
            message,
        }
    }
}

fn out_of_range_message(what: &str, i: usize, v: u64, vertex_count: Option<usize>) -> String {
    match vertex_count {
        Some(n) => format!("{what} {i} refers to vertex {v} but the file declares {n} vertices"),
        None => format!("{what} {i} refers to vertex {v}, beyond the largest possible index"),
    }
}

/// The `faces` row that produced triangle `t`, given the rows longer than 3.
fn face_row_of(polygons: &[(usize, usize, usize)], t: usize) -> usize {
    let k = polygons.partition_point(|p| p.0 <= t);
    if k == 0 {
        return t;
    }
    let (start, count, row) = polygons[k - 1];
    if t < start + count {
        row
    } else {
        row + 1 + (t - start - count)
    }
}

/// The first vertex of `row` that repeats an earlier one.
fn first_repeat(row: &[u64]) -> Option<u64> {
    if row.len() <= 32 {
        (1..row.len())
            .find(|&j| row[..j].contains(&row[j]))
            .map(|j| row[j])
    } else {
        let mut seen = std::collections::HashSet::with_capacity(row.len());
        row.iter().copied().find(|&v| !seen.insert(v))
    }
}

// ---------------------------------------------------------------------------------------------
// Visitors
// ---------------------------------------------------------------------------------------------

/// The top-level object.
struct Top<'s, 'l>(&'s mut State<'l>);

impl<'de> DeserializeSeed<'de> for Top<'_, '_> {
    type Value = ();

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_map(self)
    }
}

enum Key {
    Vertices,
    Faces,
    Tets,
    Other,
}

impl<'de> de::Deserialize<'de> for Key {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct KeyVisitor;
        impl Visitor<'_> for KeyVisitor {
            type Value = Key;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a field name")
            }
            fn visit_str<E: de::Error>(self, s: &str) -> Result<Key, E> {
                Ok(match s {
                    "vertices" => Key::Vertices,
                    "faces" => Key::Faces,
                    "tets" => Key::Tets,
                    _ => Key::Other,
                })
            }
        }
        d.deserialize_identifier(KeyVisitor)
    }
}

impl<'de> Visitor<'de> for Top<'_, '_> {
    type Value = ();

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str(r#"a JSON mesh object {"vertices": [...], "faces": [...]}"#)
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
        let state = self.0;
        while let Some(key) = map.next_key::<Key>()? {
            let kind = match key {
                Key::Vertices => {
                    if std::mem::replace(&mut state.seen.vertices, true) {
                        return Err(de::Error::custom("the field `vertices` appears twice"));
                    }
                    RowKind::Vertex
                }
                Key::Faces | Key::Tets => {
                    let (seen, other, name) = match key {
                        Key::Faces => (&mut state.seen.faces, state.seen.tets, "faces"),
                        _ => (&mut state.seen.tets, state.seen.faces, "tets"),
                    };
                    if std::mem::replace(seen, true) {
                        return Err(de::Error::custom(format!(
                            "the field `{name}` appears twice"
                        )));
                    }
                    if other {
                        return Err(de::Error::custom(
                            "both `faces` and `tets` are given; a JSON mesh has one of them",
                        ));
                    }
                    if matches!(key, Key::Faces) {
                        RowKind::Face
                    } else {
                        RowKind::Tet
                    }
                }
                Key::Other => {
                    map.next_value::<IgnoredAny>()?;
                    continue;
                }
            };
            map.next_value_seed(Rows { state, kind })?;
            if kind == RowKind::Vertex {
                state.vertex_count = Some(state.vertex_rows);
            }
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RowKind {
    Vertex,
    Face,
    Tet,
}

impl RowKind {
    fn name(self) -> &'static str {
        match self {
            RowKind::Vertex => "vertex",
            RowKind::Face => "face",
            RowKind::Tet => "tet",
        }
    }
}

/// The array of `vertices`, `faces` or `tets`.
struct Rows<'s, 'l> {
    state: &'s mut State<'l>,
    kind: RowKind,
}

impl<'de> DeserializeSeed<'de> for Rows<'_, '_> {
    type Value = ();

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for Rows<'_, '_> {
    type Value = ();

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "an array of {} rows", self.kind.name())
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        let kind = self.kind;
        let mut index = 0;
        while seq
            .next_element_seed(Row {
                state: &mut *self.state,
                kind,
                index,
            })?
            .is_some()
        {
            index += 1;
        }
        Ok(())
    }
}

/// One row: `index`-th of its array.
struct Row<'s, 'l> {
    state: &'s mut State<'l>,
    kind: RowKind,
    index: usize,
}

impl<'de> DeserializeSeed<'de> for Row<'_, '_> {
    type Value = ();

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        let (state, kind, i) = (self.state, self.kind, self.index);
        state.context = Some((kind.name(), i));
        let limits = state.limits;
        match kind {
            RowKind::Vertex => {
                let max = limits.max_vertices.min(u32::MAX as usize);
                if i >= max {
                    let m = format!("the file has more than {max} vertices");
                    return Err(state.fail(ReadErrorKind::TooLarge { limit: max }, m));
                }
            }
            RowKind::Tet => {
                if i >= limits.max_triangles {
                    let max = limits.max_triangles;
                    let m = format!("the file has more than {max} tetrahedra (the triangle limit)");
                    return Err(state.fail(ReadErrorKind::TooLarge { limit: max }, m));
                }
            }
            RowKind::Face => {}
        }
        d.deserialize_seq(RowVisitor {
            state: &mut *state,
            kind,
            index: i,
        })?;
        state.context = None;
        Ok(())
    }
}

struct RowVisitor<'s, 'l> {
    state: &'s mut State<'l>,
    kind: RowKind,
    index: usize,
}

impl<'de> Visitor<'de> for RowVisitor<'_, '_> {
    type Value = ();

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self.kind {
            RowKind::Vertex => f.write_str("an array of coordinates"),
            _ => f.write_str("an array of vertex indices"),
        }
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        let (state, i) = (self.state, self.index);
        match self.kind {
            RowKind::Vertex => {
                let mut n = 0usize;
                while let Some(x) = seq.next_element_seed(Coordinate)? {
                    if !x.is_finite() {
                        let m = format!("vertex {i} has a non-finite coordinate ({x})");
                        return Err(state.fail(ReadErrorKind::NonFinite, m));
                    }
                    n += 1;
                    if let Some(d) = state.dimension
                        && n > d
                    {
                        let m =
                            format!("vertex {i} has more than {d} coordinates; vertex 0 has {d}");
                        return Err(state.fail(ReadErrorKind::Syntax, m));
                    }
                    state.coordinates.push(x);
                }
                match state.dimension {
                    Some(d) if n != d => {
                        let m = format!("vertex {i} has {n} coordinates but vertex 0 has {d}");
                        return Err(state.fail(ReadErrorKind::Syntax, m));
                    }
                    None if n < 2 => {
                        let m = format!("vertex {i} has {n} coordinates; at least 2 are needed");
                        return Err(state.fail(ReadErrorKind::Syntax, m));
                    }
                    None => state.dimension = Some(n),
                    Some(_) => {}
                }
                state.vertex_rows += 1;
            }
            kind => {
                state.row.clear();
                while let Some(v) = seq.next_element_seed(Index)? {
                    state.row.push(v);
                }
                let what = kind.name();
                state.check_cell::<A::Error>(what, i)?;
                let row = &state.row;
                if kind == RowKind::Tet {
                    state
                        .tets
                        .push([row[0] as u32, row[1] as u32, row[2] as u32, row[3] as u32]);
                } else {
                    let n = row.len() - 2;
                    let max = state.limits.max_triangles;
                    if state.triangles.len() + n > max {
                        let m =
                            format!("face {i} takes the mesh past the limit of {max} triangles");
                        return Err(state.fail(ReadErrorKind::TooLarge { limit: max }, m));
                    }
                    let start = state.triangles.len();
                    let v0 = row[0] as u32;
                    state
                        .triangles
                        .extend(row[1..].windows(2).map(|w| [v0, w[0] as u32, w[1] as u32]));
                    if n > 1 {
                        state.polygons.push((start, n, i));
                    }
                    state.face_rows += 1;
                }
            }
        }
        Ok(())
    }
}

/// One coordinate: any JSON number.
struct Coordinate;

impl<'de> DeserializeSeed<'de> for Coordinate {
    type Value = f64;

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<f64, D::Error> {
        d.deserialize_f64(self)
    }
}

impl Visitor<'_> for Coordinate {
    type Value = f64;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a number")
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<f64, E> {
        Ok(v)
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<f64, E> {
        Ok(v as f64)
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<f64, E> {
        Ok(v as f64)
    }
}

/// One vertex index: a non-negative integer (an integral float is accepted).
struct Index;

impl<'de> DeserializeSeed<'de> for Index {
    type Value = u64;

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<u64, D::Error> {
        d.deserialize_u64(self)
    }
}

impl Visitor<'_> for Index {
    type Value = u64;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a vertex index (a non-negative integer)")
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<u64, E> {
        Ok(v)
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<u64, E> {
        u64::try_from(v).map_err(|_| E::custom(format!("index {v} is negative")))
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<u64, E> {
        if v >= 0.0 && v.fract() == 0.0 && v < u64::MAX as f64 {
            Ok(v as u64)
        } else {
            Err(E::custom(format!(
                "index {v} is not a non-negative integer"
            )))
        }
    }
}

/// Writes a JSON mesh, `{"vertices": [[x, y, z], ...], "faces": [[i, j, k], ...]}` (one row
/// per line), that [`read_json_mesh`] (or [`read_json_complex`] for `N != 3`) reads back bit
/// for bit: rows in the given order, numbers in shortest round-trip form. Nothing is written
/// for a non-finite coordinate (JSON has none) or an index out of range.
pub fn write_json_mesh<W: Write, const N: usize>(
    w: &mut W,
    positions: &[[f64; N]],
    triangles: &[[u32; 3]],
) -> Result<(), MeshWriteError> {
    check_mesh(positions, triangles, Precision::F64, None)?;
    let row =
        |out: &mut Vec<u8>, i: usize| out.extend_from_slice(if i == 0 { b"\n[" } else { b",\n[" });
    let mut file = Records::new(w, b"{\"vertices\": [");
    file.each(positions, |out, numbers, i, p| {
        row(out, i);
        push_f64s(out, numbers, p, b',');
        out.push(b']');
    })?;
    file.raw(b"\n],\n\"faces\": [");
    file.each(triangles, |out, _, i, t| {
        row(out, i);
        push_u64(out, t[0] as u64);
        push_indices(out, &t[1..], 0, b',');
        out.push(b']');
    })?;
    file.raw(b"\n]}\n");
    file.finish()?;
    Ok(())
}

#[cfg(test)]
mod tests;

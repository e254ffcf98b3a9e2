//! The JSON curvature result (docs/api.md): one array per quantity, one entry per *input* vertex,
//! `null` where a value is undefined (JSON has no NaN), plus counts and a summary.
//!
//! Written by hand rather than through a serialiser so that a million-vertex result streams out
//! in field order without building a document tree: each array is formatted in parallel chunks
//! (floats in shortest round-trip form by `ryu`) and written in order.

use std::io::{self, Write};

use rayon::prelude::*;

use crate::engine::CurvatureAnalysis;
use crate::engine::geometry::AreaKind;
use crate::engine::status::VertexStatus;
use crate::formats::json::summary::ResultSummary;
pub use crate::formats::json::summary::status_counts_json;
pub use crate::formats::json::values::{push_number, push_value};
use crate::formats::quantities::{Quantity, Value};

/// Input vertices formatted per parallel task.
const FORMAT_CHUNK: usize = 16384;

/// Appends entry `i` of a column (without separators).
pub type PushEntry<'a> = Box<dyn Fn(&mut Vec<u8>, usize) + Sync + 'a>;

/// One member of a JSON result: a value written as serde_json writes it, bytes already
/// formatted, or a per-vertex column streamed in parallel chunks.
pub enum Member<'a> {
    Value(serde_json::Value),
    Raw(Vec<u8>),
    /// `len` entries; `push` appends entry `i` (without separators).
    Column {
        len: usize,
        push: PushEntry<'a>,
    },
}

/// A column of scalars (`null` where not finite).
pub fn scalar_column(values: &[f64]) -> Member<'_> {
    Member::Column {
        len: values.len(),
        push: Box::new(move |out, i| push_number(out, values[i])),
    }
}

/// Appends a row of numbers as an array, or `null` if one of them is not finite.
pub fn push_row(out: &mut Vec<u8>, row: &[f64]) {
    if row.iter().all(|x| x.is_finite()) {
        out.push(b'[');
        for (k, &x) in row.iter().enumerate() {
            if k > 0 {
                out.push(b',');
            }
            push_number(out, x);
        }
        out.push(b']');
    } else {
        out.extend_from_slice(b"null");
    }
}

/// A column of rows of `width` numbers (`#V x width` row-major; [`push_row`]).
pub fn row_column(values: &[f64], width: usize) -> Member<'_> {
    let width = width.max(1);
    Member::Column {
        len: values.len() / width,
        push: Box::new(move |out, i| push_row(out, &values[i * width..(i + 1) * width])),
    }
}

/// A column of statuses by primary name.
pub fn status_name_column(status: &[VertexStatus]) -> Member<'_> {
    Member::Column {
        len: status.len(),
        push: Box::new(move |out, i| push_value(out, Value::Name(status[i].primary_name()))),
    }
}

/// A column of status flag bits.
pub fn status_bits_column(status: &[VertexStatus]) -> Member<'_> {
    Member::Column {
        len: status.len(),
        push: Box::new(move |out, i| push_value(out, Value::Bits(status[i].bits()))),
    }
}

/// Writes `{"key":member,...}` and a newline: the one writer of every JSON result (meshes,
/// glTF documents, fields, complexes). Members are written in the order given; a column's
/// entries are formatted in parallel chunks of [`FORMAT_CHUNK`] and written in order, so a
/// million-vertex result is never one document tree.
pub fn write_result<W: Write>(w: &mut W, members: &[(&str, Member)]) -> io::Result<()> {
    for (k, (key, member)) in members.iter().enumerate() {
        write!(w, "{}\"{key}\":", if k == 0 { "{" } else { "," })?;
        match member {
            Member::Value(v) => serde_json::to_writer(&mut *w, v).map_err(io::Error::other)?,
            Member::Raw(bytes) => w.write_all(bytes)?,
            Member::Column { len, push } => {
                w.write_all(b"[")?;
                let chunks: Vec<Vec<u8>> = (0..len.div_ceil(FORMAT_CHUNK))
                    .into_par_iter()
                    .map(|c| {
                        let range = c * FORMAT_CHUNK..((c + 1) * FORMAT_CHUNK).min(*len);
                        let mut out = Vec::with_capacity(range.len() * 24);
                        for i in range {
                            if i > 0 {
                                out.push(b',');
                            }
                            push(&mut out, i);
                        }
                        out
                    })
                    .collect();
                for chunk in &chunks {
                    w.write_all(chunk)?;
                }
                w.write_all(b"]")?;
            }
        }
    }
    if members.is_empty() {
        w.write_all(b"{")?;
    }
    w.write_all(b"}\n")?;
    w.flush()
}

/// Writes the whole JSON result for `quantities` to `w`: counts, quantities, summary, then
/// one column per quantity over the input vertices.
pub fn write_curvature_json<W: Write>(
    w: &mut W,
    analysis: &CurvatureAnalysis,
    quantities: &[Quantity],
    area_kind: AreaKind,
) -> io::Result<()> {
    let n = analysis.input_vertex_count();
    let faces = analysis.welded.mesh.face_count() + analysis.welded.collapsed_faces.len();
    let names: Vec<&str> = quantities.iter().map(|q| q.name()).collect();
    let mut members = vec![
        ("vertex_count", Member::Raw(n.to_string().into_bytes())),
        ("face_count", Member::Raw(faces.to_string().into_bytes())),
        ("dimension", Member::Raw(b"3".to_vec())),
        ("quantities", Member::Value(serde_json::json!(names))),
        ("summary", Member::Raw(summary_json(analysis, area_kind))),
    ];
    for &q in quantities {
        members.push((
            q.name(),
            Member::Column {
                len: n,
                push: Box::new(move |out, v| {
                    push_value(out, q.value(analysis, analysis.welded_vertex(v)))
                }),
            },
        ));
    }
    write_result(w, &members)
}

/// The `summary` object: totals, topology counts and vertex counts per status
/// ([`ResultSummary::write_json`], in its documented key order).
pub fn summary_json(analysis: &CurvatureAnalysis, area_kind: AreaKind) -> Vec<u8> {
    ResultSummary::of(analysis, area_kind).write_json()
}

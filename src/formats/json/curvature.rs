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
use crate::formats::json::summary::ResultSummary;
pub use crate::formats::json::summary::status_counts_json;
pub use crate::formats::json::values::{push_number, push_value};
use crate::formats::quantities::Quantity;

/// Input vertices formatted per parallel task.
const FORMAT_CHUNK: usize = 16384;

/// Formats quantity `q` for input vertices `range` as comma-separated JSON values.
fn format_chunk(
    analysis: &CurvatureAnalysis,
    q: Quantity,
    range: std::ops::Range<usize>,
) -> Vec<u8> {
    let mut out = Vec::with_capacity(range.len() * 24 * q.components());
    for v in range {
        if v > 0 {
            out.push(b',');
        }
        push_value(&mut out, q.value(analysis, analysis.welded_vertex(v)));
    }
    out
}

/// Writes the whole JSON result for `quantities` to `w`.
pub fn write_curvature_json<W: Write>(
    w: &mut W,
    analysis: &CurvatureAnalysis,
    quantities: &[Quantity],
    area_kind: AreaKind,
) -> io::Result<()> {
    let n = analysis.input_vertex_count();
    let faces = analysis.welded.mesh.face_count() + analysis.welded.collapsed_faces.len();
    write!(
        w,
        "{{\"vertex_count\":{n},\"face_count\":{faces},\"dimension\":3,\"quantities\":["
    )?;
    for (i, q) in quantities.iter().enumerate() {
        write!(w, "{}\"{}\"", if i > 0 { "," } else { "" }, q.name())?;
    }
    w.write_all(b"],\"summary\":")?;
    w.write_all(&summary_json(analysis, area_kind))?;
    for &q in quantities {
        write!(w, ",\"{}\":[", q.name())?;
        let chunks: Vec<Vec<u8>> = (0..n.div_ceil(FORMAT_CHUNK))
            .into_par_iter()
            .map(|c| {
                format_chunk(
                    analysis,
                    q,
                    c * FORMAT_CHUNK..((c + 1) * FORMAT_CHUNK).min(n),
                )
            })
            .collect();
        for chunk in &chunks {
            w.write_all(chunk)?;
        }
        w.write_all(b"]")?;
    }
    w.write_all(b"}\n")?;
    w.flush()
}

/// The `summary` object: totals, topology counts and vertex counts per status
/// ([`ResultSummary::write_json`], in its documented key order).
pub fn summary_json(analysis: &CurvatureAnalysis, area_kind: AreaKind) -> Vec<u8> {
    ResultSummary::of(analysis, area_kind).write_json()
}

//! The JSON curvature result (api.md): one array per quantity, one entry per *input* vertex,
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
use crate::formats::quantities::{Quantity, Value};

/// Input vertices formatted per parallel task.
const FORMAT_CHUNK: usize = 16384;

/// Appends `x` as a JSON number, or `null` if it is not finite.
#[inline]
pub fn push_number(out: &mut Vec<u8>, x: f64) {
    if x.is_finite() {
        let mut buffer = ryu::Buffer::new();
        out.extend_from_slice(buffer.format_finite(x).as_bytes());
    } else {
        out.extend_from_slice(b"null");
    }
}

/// Appends one vertex's value: a number, a 3-array, a quoted name or an integer; `null` for
/// anything undefined.
#[inline]
pub fn push_value(out: &mut Vec<u8>, value: Value) {
    match value {
        Value::Scalar(x) => push_number(out, x),
        Value::Vector(v) => {
            if v.iter().all(|c| c.is_finite()) {
                out.push(b'[');
                for (k, c) in v.iter().enumerate() {
                    if k > 0 {
                        out.push(b',');
                    }
                    push_number(out, *c);
                }
                out.push(b']');
            } else {
                out.extend_from_slice(b"null");
            }
        }
        Value::Name(name) => {
            out.push(b'"');
            out.extend_from_slice(name.as_bytes());
            out.push(b'"');
        }
        Value::Bits(bits) => out.extend_from_slice(bits.to_string().as_bytes()),
    }
}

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

/// The summary's `status_counts` (vertices by primary status, every status named; they add up
/// to the vertex count) and `flag_counts` (vertices carrying each flag) objects.
pub fn status_counts_json(statuses: impl Iterator<Item = VertexStatus>) -> (Vec<u8>, Vec<u8>) {
    let mut primary = vec![0usize; VertexStatus::NAMES.len() + 1];
    let mut flags = vec![0usize; VertexStatus::NAMES.len()];
    for status in statuses {
        let first = VertexStatus::NAMES
            .iter()
            .position(|(f, _)| status.contains(*f))
            .unwrap_or(VertexStatus::NAMES.len());
        primary[first] += 1;
        for (k, (f, _)) in VertexStatus::NAMES.iter().enumerate() {
            flags[k] += status.contains(*f) as usize;
        }
    }
    let names: Vec<&str> = VertexStatus::NAMES
        .iter()
        .map(|(_, n)| *n)
        .chain(["ok"])
        .collect();
    let counts_object = |counts: &[usize]| {
        let mut o = Vec::new();
        o.push(b'{');
        for (k, c) in counts.iter().enumerate() {
            if k > 0 {
                o.push(b',');
            }
            o.extend_from_slice(format!("\"{}\":{c}", names[k]).as_bytes());
        }
        o.push(b'}');
        o
    };
    (counts_object(&primary), counts_object(&flags))
}

/// The `summary` object: totals, topology counts and vertex counts per status.
pub fn summary_json(analysis: &CurvatureAnalysis, area_kind: AreaKind) -> Vec<u8> {
    let s = &analysis.summary;
    let t = &s.topology;
    let mut out = Vec::with_capacity(1024);
    let field = |out: &mut Vec<u8>, name: &str, value: &dyn Fn(&mut Vec<u8>)| {
        out.push(if out.is_empty() { b'{' } else { b',' });
        out.push(b'"');
        out.extend_from_slice(name.as_bytes());
        out.extend_from_slice(b"\":");
        value(out);
    };
    let int = |x: i64| move |out: &mut Vec<u8>| out.extend_from_slice(x.to_string().as_bytes());
    let num = |x: f64| move |out: &mut Vec<u8>| push_number(out, x);
    field(&mut out, "total_area", &num(s.total_area));
    field(
        &mut out,
        "euler_characteristic",
        &int(s.euler_characteristic),
    );
    field(
        &mut out,
        "total_gaussian_curvature",
        &num(s.total_gaussian_curvature),
    );
    field(
        &mut out,
        "total_boundary_turning",
        &num(s.total_boundary_turning),
    );
    field(
        &mut out,
        "gauss_bonnet_residual",
        &num(s.gauss_bonnet_residual.unwrap_or(f64::NAN)),
    );
    field(&mut out, "mean_edge_length", &num(s.mean_edge_length));
    let area_name = match area_kind {
        AreaKind::Mixed => "mixed",
        AreaKind::Voronoi => "voronoi",
        AreaKind::Barycentric => "barycentric",
    };
    field(&mut out, "area_kind", &|o: &mut Vec<u8>| {
        o.extend_from_slice(format!("\"{area_name}\"").as_bytes())
    });
    for (name, value) in [
        ("welded_vertex_count", analysis.welded.mesh.vertex_count()),
        ("merged_vertices", analysis.welded.merged_vertices),
        ("collapsed_faces", analysis.welded.collapsed_faces.len()),
        ("degenerate_faces", s.degenerate_faces),
        ("edges", t.edges),
        ("boundary_edges", t.boundary_edges),
        ("boundary_loops", t.boundary_loops),
        ("components", t.components),
        ("non_manifold_edges", t.non_manifold_edges),
        ("non_manifold_vertices", t.non_manifold_vertices),
        ("inconsistent_edges", t.inconsistent_edges),
        ("isolated_vertices", t.isolated_vertices),
    ] {
        field(&mut out, name, &int(value as i64));
    }
    // Counts over input vertices: by primary status (they sum to vertex_count) and by flag.
    let (primary_json, flags_json) = status_counts_json(
        (0..analysis.input_vertex_count())
            .map(|v| analysis.vertices.status[analysis.welded_vertex(v)]),
    );
    field(&mut out, "status_counts", &|o: &mut Vec<u8>| {
        o.extend_from_slice(&primary_json)
    });
    field(&mut out, "flag_counts", &|o: &mut Vec<u8>| {
        o.extend_from_slice(&flags_json)
    });
    out.push(b'}');
    out
}

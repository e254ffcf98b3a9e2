//! A field result written out: the smoothed field in its input's format (or a documented
//! conversion), the curvature as JSON (one streaming writer) or `.npz`.

use std::io::Cursor;

use serde_json::{Value, json};

use crate::engine::nd::{Cells, FlowReport, SolverUsed};
use crate::engine::status::VertexStatus;
use crate::formats::json::{Member, row_column, scalar_column, status_name_column, write_result};
use crate::formats::npy::{Dtype, write_npy};
use crate::formats::npz::{NpzArray, write_arrays_npz};
use crate::formats::png::{PngLayout, write_png};
use crate::pipeline::error::ProblemType;
use crate::pipeline::{Rejection, RejectionKind};

use crate::pipeline::Representation;

use super::*;

/// What a field result can be rendered as.
pub fn field_representations(params_smooth: bool, format: FieldFormat) -> Vec<Representation> {
    if params_smooth {
        vec![match format {
            FieldFormat::Png => Representation::Png,
            FieldFormat::Npy => Representation::Npy,
            FieldFormat::Json => Representation::Json,
        }]
    } else {
        vec![Representation::Json, Representation::Npz]
    }
}

/// The 406 answer of a field job.
pub fn field_not_acceptable(smooth: bool, format: FieldFormat) -> Rejection {
    let offered: Vec<&str> = field_representations(smooth, format)
        .into_iter()
        .map(Representation::media_type)
        .collect();
    Rejection::of(
        ProblemType::NOT_ACCEPTABLE,
        format!("this field result is available as {}", offered.join(", ")),
    )
    .with("offered", offered)
}

fn report_json(r: &FlowReport) -> Value {
    json!({
        "steps": r.steps,
        "length_scale": r.length_scale,
        "time_step": r.time_step,
        "edge_threshold": r.edge_threshold,
        "solver": match r.solver {
            SolverUsed::Cholesky => "cholesky",
            SolverUsed::ConjugateGradient => "conjugate_gradient",
        },
        "iterations": r.iterations,
    })
}

fn grid_json(g: &Option<GridInfo>) -> Value {
    match g {
        Some(g) => json!({
            "shape": g.shape.spatial,
            "channels": g.shape.channels,
            "spacing": g.spacing,
            "value_scale": g.beta,
        }),
        None => Value::Null,
    }
}

fn count_status(status: &[VertexStatus]) -> Value {
    let mut counts = serde_json::Map::new();
    for s in status {
        let name = s.primary_name();
        let c = counts.get(name).and_then(Value::as_u64).unwrap_or(0);
        counts.insert(name.to_string(), json!(c + 1));
    }
    Value::Object(counts)
}

/// The JSON members of a field's curvature (`/v1/fields/curvature`), sorted by key (the
/// result's order since it was first written through a sorted map).
pub(crate) fn curvature_members<'a>(
    grid: &Option<GridInfo>,
    cell_count: usize,
    curvatures: &'a FieldCurvatures,
) -> Vec<(&'static str, Member<'a>)> {
    // The members both kinds of complex have; `normals` is `#V x dimension` row-major.
    let common = |manifold: usize,
                  dimension: usize,
                  status: &'a [VertexStatus],
                  norms: &'a [f64],
                  normals: &'a [f64]| {
        vec![
            ("manifold_dimension", Member::Value(json!(manifold))),
            ("dimension", Member::Value(json!(dimension))),
            ("vertex_count", Member::Value(json!(status.len()))),
            ("cell_count", Member::Value(json!(cell_count))),
            ("grid", Member::Value(grid_json(grid))),
            ("status_counts", Member::Value(count_status(status))),
            ("mean_curvature_norm", scalar_column(norms)),
            ("mean_curvature_normal", row_column(normals, dimension)),
            ("vertex_status", status_name_column(status)),
        ]
    };
    let mut members = match curvatures {
        FieldCurvatures::Surface(s) => {
            let mut m = common(
                2,
                s.dimension,
                &s.status,
                &s.mean_curvature_norms,
                &s.mean_curvature_normals,
            );
            m.extend([
                ("gaussian_curvature", scalar_column(&s.gaussian_curvatures)),
                ("angle_defect", scalar_column(&s.angle_defects)),
                ("area", scalar_column(&s.areas)),
            ]);
            m
        }
        FieldCurvatures::Volume(v) => {
            let mut m = common(
                3,
                v.dimension,
                &v.status,
                &v.mean_curvature_norms,
                &v.mean_curvature_normals,
            );
            m.push(("volume", scalar_column(&v.volumes)));
            m
        }
    };
    members.sort_by_key(|(key, _)| *key);
    members
}

/// The `.npz` of a field's curvature: one float64 array per quantity with a leading shape of
/// `spatial` (a grid's shape, or `[V]` for a complex), `mean_curvature_normal` with a last
/// axis of n, NaN where undefined, and `vertex_flags` (uint16 status bits).
fn curvature_npz(spatial: &[usize], curvatures: &FieldCurvatures) -> Result<Vec<u8>, Rejection> {
    let with = |extra: Option<usize>| {
        let mut s = spatial.to_vec();
        s.extend(extra);
        s
    };
    let mut entries: Vec<(&str, Vec<usize>, &[f64])> = Vec::new();
    let status = match curvatures {
        FieldCurvatures::Surface(s) => {
            entries.push(("mean_curvature_norm", with(None), &s.mean_curvature_norms));
            entries.push((
                "mean_curvature_normal",
                with(Some(s.dimension)),
                &s.mean_curvature_normals,
            ));
            entries.push(("gaussian_curvature", with(None), &s.gaussian_curvatures));
            entries.push(("angle_defect", with(None), &s.angle_defects));
            entries.push(("area", with(None), &s.areas));
            &s.status
        }
        FieldCurvatures::Volume(v) => {
            entries.push(("mean_curvature_norm", with(None), &v.mean_curvature_norms));
            entries.push((
                "mean_curvature_normal",
                with(Some(v.dimension)),
                &v.mean_curvature_normals,
            ));
            entries.push(("volume", with(None), &v.volumes));
            &v.status
        }
    };
    let shapes: Vec<(&str, Vec<usize>, &[f64])> = entries;
    let mut arrays: Vec<(&str, NpzArray)> = shapes
        .iter()
        .map(|(name, shape, values)| (*name, NpzArray::F64 { shape, values }))
        .collect();
    arrays.push(("vertex_flags", NpzArray::Flags(status)));
    let mut out = Cursor::new(Vec::new());
    write_arrays_npz(&mut out, &arrays)
        .map_err(|e| Rejection::internal(format!("writing the result: {e}")))?;
    Ok(out.into_inner())
}

fn complex_json(dimension: usize, coordinates: &[f64], cells: &Cells) -> Vec<u8> {
    let vertices: Vec<&[f64]> = coordinates.chunks_exact(dimension.max(1)).collect();
    let body = match cells {
        Cells::Triangles(t) => json!({ "vertices": vertices, "faces": t }),
        Cells::Tetrahedra(t) => json!({ "vertices": vertices, "tets": t }),
    };
    let mut out = serde_json::to_vec(&body).unwrap_or_default();
    out.push(b'\n');
    out
}

/// Renders a field result as `representation`.
pub fn render_field(
    output: &FieldOutput,
    representation: Representation,
) -> Result<Vec<u8>, Rejection> {
    let smooth = matches!(output, FieldOutput::Smoothed { .. });
    let format = match output.source() {
        FieldSource::Png(_) => FieldFormat::Png,
        FieldSource::Npy { .. } => FieldFormat::Npy,
        FieldSource::Json { .. } => FieldFormat::Json,
    };
    if !field_representations(smooth, format).contains(&representation) {
        return Err(field_not_acceptable(smooth, format));
    }
    match output {
        FieldOutput::Smoothed {
            source,
            dimension,
            values,
            ..
        } => match source {
            FieldSource::Png(layout) => write_png(layout, values).map_err(png_problem),
            FieldSource::Npy {
                shape,
                dtype,
                big_endian,
            } => write_npy(shape, *dtype, *big_endian, values).map_err(npy_problem),
            FieldSource::Json { cells } => Ok(complex_json(*dimension, values, cells)),
        },
        FieldOutput::Curvature {
            grid,
            cell_count,
            curvatures,
            ..
        } => match (representation, grid) {
            (Representation::Npz, Some(g)) => curvature_npz(&g.shape.spatial, curvatures),
            (Representation::Npz, None) => curvature_npz(&[output.vertex_count()], curvatures),
            _ => {
                let mut out = Vec::new();
                write_result(&mut out, &curvature_members(grid, *cell_count, curvatures))
                    .map_err(|e| Rejection::internal(format!("writing the result: {e}")))?;
                Ok(out)
            }
        },
    }
}

/// A smoothed grid written in the other grid format (`beltrami field-smooth -o` with another
/// extension): a PNG's field as a float64 `.npy` of shape `(H, W)` or `(H, W, C)` (in the
/// PNG's sample units, unrounded); a `.npy` image of `uint8`, `uint16` or `bool` with 1 to 4
/// channels as an 8-bit, 16-bit or 1-bit PNG (grey, grey + alpha, RGB, RGBA). Anything else
/// (a JSON complex, a volume, another dtype, more channels) is a clear `unsupported-conversion`
/// problem; the same format is [`render_field`]'s.
pub fn render_field_as(output: &FieldOutput, format: FieldFormat) -> Result<Vec<u8>, Rejection> {
    let refuse = |why: String| {
        Rejection::new(
            RejectionKind::Unprocessable,
            "unsupported-conversion",
            "Unsupported conversion",
            why,
        )
        .with("format", format.name())
    };
    let FieldOutput::Smoothed {
        source,
        values,
        grid: Some(grid),
        ..
    } = output
    else {
        return Err(refuse(format!(
            "only a smoothed PNG or .npy grid converts; this result is written as .{}",
            match output.source() {
                FieldSource::Png(_) => "png",
                FieldSource::Npy { .. } => "npy",
                FieldSource::Json { .. } => "json",
            }
        )));
    };
    let channels = grid.shape.channels;
    match (source, format) {
        (FieldSource::Png(_), FieldFormat::Png)
        | (FieldSource::Npy { .. }, FieldFormat::Npy)
        | (FieldSource::Json { .. }, FieldFormat::Json) => {
            render_field(output, field_representations(true, format)[0])
        }
        (FieldSource::Png(_), FieldFormat::Npy) => {
            let mut shape = grid.shape.spatial.clone();
            if channels > 1 {
                shape.push(channels);
            }
            write_npy(&shape, Dtype::F8, false, values).map_err(npy_problem)
        }
        (FieldSource::Npy { dtype, .. }, FieldFormat::Png) => {
            let depth = match dtype {
                Dtype::U1 => 8,
                Dtype::U2 => 16,
                Dtype::Bool => 1,
                other => {
                    return Err(refuse(format!(
                        "a .npy of {} has no PNG bit depth (uint8, uint16 or bool do); write .npy",
                        other.name()
                    )));
                }
            };
            match grid.shape.spatial.as_slice() {
                [h, w] if (1..=4).contains(&channels) => {
                    write_png(&PngLayout::new(*h, *w, channels, depth), values).map_err(png_problem)
                }
                spatial => Err(refuse(format!(
                    "a grid of shape {spatial:?} with {channels} channel(s) is no PNG (an image of 1 to 4 channels is); write .npy"
                ))),
            }
        }
        (_, to) => Err(refuse(format!(
            "a grid is written as .png or .npy, not .{}",
            to.name()
        ))),
    }
}

/// The smoothing report as JSON (for headers and logs).
pub fn flow_report(output: &FieldOutput) -> Option<Value> {
    match output {
        FieldOutput::Smoothed { report, grid, .. } => {
            let mut r = report_json(report);
            if let Some(g) = grid {
                r["grid"] = grid_json(&Some(g.clone()));
            }
            Some(r)
        }
        FieldOutput::Curvature { .. } => None,
    }
}

//! Curvature of meshes in R^3: read the upload, analyse each mesh, render JSON, `.npz` or GLB.

use std::io::Cursor;

use serde_json::{Value, json};

use crate::engine::estimators::Estimator;
use crate::engine::{AnalysisParams, CurvatureAnalysis, TriMesh, analyze_curvature};
use crate::formats::gltf::{
    ColorBy, Colormap, Legend, PlotStyle, augment_gltf, mesh_to_glb, plot_range,
    quantity_attribute, quantity_color,
};
use crate::formats::json::{Member, ResultSummary, push_value, write_curvature_json, write_result};
use crate::formats::npz::{write_curvature_npz, write_meshes_npz};
use crate::formats::{MeshDocument, ReadLimits, ReadMesh};
use crate::pipeline::complex::compute_complex_curvature;
pub use crate::pipeline::params::CurvatureJobParams;
use crate::pipeline::{
    Control, Error, Input, Output, Rejection, RejectionKind, Representation, map_gltf_meshes,
    read_upload,
};

fn analysis_params(params: &CurvatureJobParams) -> AnalysisParams {
    let mut p = AnalysisParams {
        weld: params.weld,
        estimator: params.estimator,
        ..Default::default()
    };
    p.curvature.ring.area = params.area;
    p.curvature.principal_directions = params.quantities.iter().any(|q| q.needs_directions());
    p
}

fn analyse(mesh: &ReadMesh, params: &AnalysisParams) -> Result<CurvatureAnalysis, Error> {
    let tri = TriMesh::new(mesh.positions.clone(), mesh.triangles.clone())
        .map_err(|e| Rejection::from_mesh_error(&e))?;
    analyze_curvature(tri, params).map_err(|e| Error::Rejected(Rejection::from_mesh_error(&e)))
}

/// Reads the upload and analyses each mesh.
pub(crate) fn compute_curvature(
    input: &Input,
    params: &CurvatureJobParams,
    limits: &ReadLimits,
    control: &Control,
) -> Result<Output, Error> {
    let analysis_params = analysis_params(params);
    match read_upload(input, limits)? {
        MeshDocument::Gltf(meshes) => {
            let analyses = map_gltf_meshes(&meshes, (0.2, 0.8), control, |m, _, end| {
                let analysis = analyse(&m.mesh, &analysis_params)?;
                control.set_progress(end);
                Ok(analysis)
            })?;
            Ok(Output::Gltf {
                document: input.body.clone(),
                resources: input.resources.clone(),
                meshes,
                analyses,
            })
        }
        MeshDocument::Complex(_) if params.estimator.estimator != Estimator::Meyer => {
            Err(Error::Rejected(Rejection::invalid_parameter(
                "estimator",
                format!(
                    "a JSON complex is analysed by the paper's operators only; estimator {} \
                     applies to triangle meshes in R^3",
                    params.estimator.estimator
                ),
            )))
        }
        MeshDocument::Complex(c) => compute_complex_curvature(c, params, limits, control)
            .map(|c| Output::ComplexCurvature(Box::new(c))),
        MeshDocument::Mesh(mesh) => {
            control.set_progress(0.3);
            control.check()?;
            let analysis = analyse(&mesh, &analysis_params)?;
            control.set_progress(1.0);
            Ok(Output::Mesh {
                input: mesh,
                analysis: Box::new(analysis),
            })
        }
    }
}

/// The false colours of a GLB result, one [`ColorBy`] per mesh, and the style they share: the
/// range is `?color_range=` or [`plot_range`] over every mesh's values together (one legend for
/// the document), the colormap `?colormap=` or the quantity's. `None` when `color_by` is not a
/// scalar quantity (the CLI does not refuse one: the GLB then has no `COLOR_0`).
fn plot(
    analyses: &[&CurvatureAnalysis],
    params: &CurvatureJobParams,
) -> Option<(Vec<ColorBy>, PlotStyle)> {
    let q = params.color_by;
    let mut colors: Vec<ColorBy> = analyses
        .iter()
        .map(|a| quantity_color(a, q, None))
        .collect::<Option<_>>()?;
    let range = params.color_range.or_else(|| {
        plot_range(
            colors.iter().flat_map(|c| c.values.iter().copied()),
            q.signed(),
        )
    });
    for c in &mut colors {
        c.range = range;
    }
    let style = PlotStyle {
        colormap: params.colormap.unwrap_or(Colormap::for_quantity(q)),
        material: params.plot_material,
        legend: Some(Legend { quantity: q, range }),
    };
    Some((colors, style))
}

/// The style of a curvature output's GLB plot (its legend: the `Beltrami-Plot-*` headers);
/// `None` for outputs that have no GLB plot (a complex in R^n) or no colours.
pub fn plot_style(output: &Output, params: &CurvatureJobParams) -> Option<PlotStyle> {
    let analyses: Vec<&CurvatureAnalysis> = match output {
        Output::Mesh { analysis, .. } => vec![&**analysis],
        Output::Gltf { analyses, .. } => analyses.iter().collect(),
        _ => return None,
    };
    plot(&analyses, params).map(|(_, style)| style)
}

pub(crate) fn render_curvature(
    output: &Output,
    params: &CurvatureJobParams,
    representation: Representation,
) -> Result<Vec<u8>, Rejection> {
    let io_error = |e: std::io::Error| Rejection::internal(format!("writing the result: {e}"));
    match (output, representation) {
        (Output::Mesh { analysis, .. }, Representation::Json) => {
            let mut out = Vec::new();
            write_curvature_json(&mut out, analysis, &params.quantities, params.area)
                .map_err(io_error)?;
            Ok(out)
        }
        (Output::Mesh { analysis, .. }, Representation::Npz) => {
            let mut out = Cursor::new(Vec::new());
            write_curvature_npz(&mut out, analysis, &params.quantities).map_err(io_error)?;
            Ok(out.into_inner())
        }
        (Output::Mesh { input, analysis }, Representation::Glb) => {
            let attributes: Vec<_> = params
                .quantities
                .iter()
                .filter_map(|&q| quantity_attribute(analysis, q))
                .collect();
            let (colors, style) = plot(&[&**analysis], params).unzip();
            let style = style.unwrap_or_default();
            let normals: Vec<[f32; 3]> = (0..analysis.input_vertex_count())
                .map(|v| analysis.vertices.normals[analysis.welded_vertex(v)].map(|c| c as f32))
                .collect();
            Ok(mesh_to_glb(
                &input.positions,
                &input.triangles,
                &attributes,
                colors.as_ref().map(|c| &c[0]),
                &style,
                Some(&normals),
            ))
        }
        (Output::Gltf { analyses, .. }, Representation::Json) => {
            Ok(gltf_json(output, analyses, params))
        }
        (
            Output::Gltf {
                meshes, analyses, ..
            },
            Representation::Npz,
        ) => {
            let mut out = Cursor::new(Vec::new());
            if let [analysis] = analyses.as_slice() {
                write_curvature_npz(&mut out, analysis, &params.quantities).map_err(io_error)?;
            } else {
                // Several meshes: `mesh{glTF mesh index}/{quantity}` per mesh (formats::npz).
                let prefixes: Vec<String> = meshes
                    .meshes
                    .iter()
                    .map(|m| format!("mesh{}/", m.mesh_index))
                    .collect();
                let entries: Vec<_> = prefixes.iter().map(String::as_str).zip(analyses).collect();
                write_meshes_npz(&mut out, &entries, &params.quantities).map_err(io_error)?;
            }
            Ok(out.into_inner())
        }
        (
            Output::Gltf {
                document,
                resources,
                meshes,
                analyses,
            },
            Representation::Glb,
        ) => {
            let attributes: Vec<Vec<_>> = analyses
                .iter()
                .map(|a| {
                    params
                        .quantities
                        .iter()
                        .filter_map(|&q| quantity_attribute(a, q))
                        .collect()
                })
                .collect();
            let (colors, style) = plot(&analyses.iter().collect::<Vec<_>>(), params).unzip();
            let style = style.unwrap_or_default();
            let lookup = |uri: &str| resources.get(uri).cloned();
            augment_gltf(
                document,
                &lookup,
                meshes,
                &attributes,
                colors.as_deref(),
                &style,
            )
            .map_err(|e| Rejection::from_read_error(&e))
        }
        (
            _,
            Representation::Mesh(_)
            | Representation::Png
            | Representation::Npy
            | Representation::MatrixMarket,
        )
        | (
            Output::Smoothed(_)
            | Output::Field(_)
            | Output::ComplexCurvature(_)
            | Output::Operator(_),
            _,
        ) => Err(not_acceptable()),
    }
}

fn not_acceptable() -> Rejection {
    Rejection::new(
        RejectionKind::NotAcceptable,
        "not-acceptable",
        "Not acceptable",
        "curvature results are available as application/json, application/x-npz and \
         model/gltf-binary",
    )
}

/// The JSON result of a glTF upload: the fields of the single-mesh result over all meshes'
/// vertices concatenated in document order (mesh order, within a mesh its primitives' accessor
/// order), `summary` added up over the meshes, and a `meshes` array saying where each mesh's
/// vertices start (`first_vertex`) with its own summary.
fn gltf_json(
    output: &Output,
    analyses: &[CurvatureAnalysis],
    params: &CurvatureJobParams,
) -> Vec<u8> {
    let Output::Gltf { meshes, .. } = output else {
        unreachable!("gltf_json takes a glTF output")
    };
    let summaries: Vec<ResultSummary> = analyses
        .iter()
        .map(|a| ResultSummary::of(a, params.area))
        .collect();
    // The glTF reader refuses a document without triangles, so there is a first mesh.
    let (first, rest) = summaries
        .split_first()
        .expect("a glTF result has at least one mesh");
    let mut total = first.clone();
    for s in rest {
        total.merge(s);
    }
    let face_count =
        |a: &CurvatureAnalysis| a.welded.mesh.face_count() + a.welded.collapsed_faces.len();
    let n: usize = analyses
        .iter()
        .map(CurvatureAnalysis::input_vertex_count)
        .sum();
    let f: usize = analyses.iter().map(face_count).sum();
    let mut first = 0;
    let mesh_list: Vec<Value> = meshes
        .meshes
        .iter()
        .zip(analyses)
        .zip(&summaries)
        .map(|((m, a), s)| {
            let entry = json!({
                "mesh": m.mesh_index,
                "name": m.name,
                "first_vertex": first,
                "vertex_count": a.input_vertex_count(),
                "face_count": face_count(a),
                "primitives": m.primitives.iter().map(|p| json!({
                    "primitive": p.primitive_index,
                    "first_vertex": first + p.first_vertex,
                    "vertex_count": p.vertex_count,
                })).collect::<Vec<_>>(),
                "summary": s.to_value(),
            });
            first += a.input_vertex_count();
            entry
        })
        .collect();
    let names: Vec<&str> = params.quantities.iter().map(|q| q.name()).collect();
    // Where each mesh's vertices start in the concatenated columns.
    let starts: Vec<usize> = analyses
        .iter()
        .scan(0, |start, a| {
            let s = *start;
            *start += a.input_vertex_count();
            Some(s)
        })
        .collect();
    let mut members = vec![
        ("vertex_count", Member::Value(json!(n))),
        ("face_count", Member::Value(json!(f))),
        ("dimension", Member::Value(json!(3))),
        ("quantities", Member::Value(json!(names))),
        ("summary", Member::Value(total.to_value())),
        ("meshes", Member::Value(Value::Array(mesh_list))),
        ("skipped", Member::Value(json!(meshes.skipped))),
    ];
    for &q in &params.quantities {
        let starts = &starts;
        members.push((
            q.name(),
            Member::Column {
                len: n,
                push: Box::new(move |out, i| {
                    let m = starts.partition_point(|&s| s <= i) - 1;
                    let a = &analyses[m];
                    push_value(out, q.value(a, a.welded_vertex(i - starts[m])));
                }),
            },
        ));
    }
    let mut out = Vec::with_capacity(n * 64 * params.quantities.len() + 4096);
    write_result(&mut out, &members).expect("writing to memory does not fail");
    out
}

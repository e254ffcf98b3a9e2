//! What a job does on the compute pool: read the upload, analyse each mesh, and later render the
//! stored result as the representation a client asks for. Everything here is synchronous and
//! runs on rayon threads, never on tokio's.
//!
//! Decision: the job keeps the *engine result* (the analyses plus what the GLB output needs: the
//! input mesh, or the glTF document and its uploaded parts) and renders JSON, `.npz` or GLB on
//! each fetch, so one job serves every representation without storing three copies.

use std::collections::HashMap;
use std::io::Cursor;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use axum::body::Bytes;
use serde_json::{Map, Value, json};

use crate::engine::geometry::AreaKind;
use crate::engine::mesh::WeldMode;
use crate::engine::{AnalysisParams, CurvatureAnalysis, TriMesh, analyze_curvature};
use crate::formats::Quantity;
use crate::formats::gltf::{GltfMeshes, read_gltf};
use crate::formats::gltf::{augment_gltf, mesh_to_glb, quantity_attribute, quantity_color};
use crate::formats::json::mesh::{JsonComplex, read_json_complex};
use crate::formats::json::{push_value, summary_json, write_curvature_json};
use crate::formats::npz::{write_curvature_npz, write_meshes_npz};
use crate::formats::{FieldLimits, MeshFormat, ReadError, ReadLimits, ReadMesh};
use crate::service::jobs::complexes::{
    ComplexCurvature, compute_complex_curvature, render_complex_curvature, render_complex_smooth,
};
use crate::service::jobs::fields::{
    FieldCurvatureJobParams, FieldOutput, FieldSmoothJobParams, compute_field_curvature,
    compute_field_smooth, render_field,
};
use crate::service::jobs::smooth::{SmoothJobParams, SmoothOutput, compute_smooth, render_smooth};
use crate::service::problem::Problem;

/// Uploaded files of a multipart glTF, by name (`uri` as the document writes it).
pub type Resources = HashMap<String, Vec<u8>>;

/// The upload of one job.
#[derive(Debug, Clone)]
pub struct JobInput {
    pub body: Bytes,
    pub format: MeshFormat,
    pub resources: Arc<Resources>,
}

/// What a job computes, with its validated options.
#[derive(Debug, Clone)]
pub enum JobParams {
    Curvature(CurvatureJobParams),
    Smooth(SmoothJobParams),
    /// Curvature of a field (PNG, `.npy`, JSON complex in R^n).
    FieldCurvature(FieldCurvatureJobParams),
    /// Smoothing of a field by a Beltrami flow.
    FieldSmooth(FieldSmoothJobParams),
}

/// Options of one curvature job (validated by the HTTP layer).
#[derive(Debug, Clone)]
pub struct CurvatureJobParams {
    pub quantities: Vec<Quantity>,
    /// The client named `quantities` (`?quantities=`): a complex in R^n must then have each of
    /// them, and only they come back; otherwise the defaults it has are returned.
    pub quantities_given: bool,
    pub color_by: Quantity,
    pub color_range: Option<(f64, f64)>,
    pub weld: WeldMode,
    pub area: AreaKind,
}

/// The result representations.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Representation {
    /// Curvature: the JSON result.
    Json,
    /// Curvature: one NumPy array per quantity.
    Npz,
    /// Curvature: the input (or a minimal GLB of it) with the values as vertex attributes.
    Glb,
    /// Smoothing: the smoothed mesh in this format (GLB: the input glTF rewritten).
    Mesh(MeshFormat),
    /// Fields: a PNG image (a smoothed PNG input).
    Png,
    /// Fields: a NumPy `.npy` array (a smoothed `.npy` input).
    Npy,
}

impl Representation {
    pub fn media_type(self) -> &'static str {
        match self {
            Representation::Json => "application/json",
            Representation::Npz => "application/x-npz",
            Representation::Glb => "model/gltf-binary",
            Representation::Mesh(format) => mesh_media_type(format),
            Representation::Png => "image/png",
            Representation::Npy => "application/x-npy",
        }
    }
}

/// The media type a mesh format is returned as.
pub fn mesh_media_type(format: MeshFormat) -> &'static str {
    match format {
        MeshFormat::Obj => "model/obj",
        MeshFormat::Ply => "application/ply",
        MeshFormat::Stl => "model/stl",
        MeshFormat::Off => "model/x-off",
        MeshFormat::Json => "application/json",
        MeshFormat::Glb => "model/gltf-binary",
        MeshFormat::Gltf => "model/gltf+json",
    }
}

/// A finished job's engine result.
#[derive(Debug)]
pub enum JobOutput {
    /// One mesh (OBJ, PLY, STL, OFF, JSON): the input as read, for GLB output.
    Mesh {
        input: ReadMesh,
        analysis: Box<CurvatureAnalysis>,
    },
    /// A glTF document: one analysis per entry of `meshes.meshes`.
    Gltf {
        document: Bytes,
        resources: Arc<Resources>,
        meshes: GltfMeshes,
        analyses: Vec<CurvatureAnalysis>,
    },
    /// A smoothing job's meshes with their new positions.
    Smoothed(Box<SmoothOutput>),
    /// A field job's result; also a JSON complex smoothed by `POST /v1/smooth`.
    Field(Box<FieldOutput>),
    /// The curvature of a JSON complex in R^n (or of tetrahedra) on `POST /v1/curvature`.
    ComplexCurvature(Box<ComplexCurvature>),
}

impl JobOutput {
    /// Rough memory held, for the result budget.
    pub fn estimated_bytes(&self) -> usize {
        const PER_VERTEX: usize = 400; // analysis arrays, welded copy, input positions
        match self {
            JobOutput::Smoothed(s) => s.estimated_bytes(),
            JobOutput::Field(f) => f.estimated_bytes(),
            JobOutput::ComplexCurvature(c) => c.estimated_bytes(),
            JobOutput::Mesh { input, .. } => {
                input.positions.len() * PER_VERTEX + input.triangles.len() * 24
            }
            JobOutput::Gltf {
                document,
                resources,
                meshes,
                ..
            } => {
                document.len()
                    + resources.values().map(Vec::len).sum::<usize>()
                    + meshes
                        .meshes
                        .iter()
                        .map(|m| m.mesh.positions.len() * PER_VERTEX + m.mesh.triangles.len() * 24)
                        .sum::<usize>()
            }
        }
    }

    pub fn vertex_count(&self) -> usize {
        match self {
            JobOutput::Smoothed(s) => s.vertex_count(),
            JobOutput::Field(f) => f.vertex_count(),
            JobOutput::ComplexCurvature(c) => c.vertex_count(),
            JobOutput::Mesh { input, .. } => input.positions.len(),
            JobOutput::Gltf { meshes, .. } => {
                meshes.meshes.iter().map(|m| m.mesh.positions.len()).sum()
            }
        }
    }
}

/// Why a job did not produce an output.
#[derive(Debug)]
pub enum Failure {
    Cancelled,
    Problem(Problem),
}

impl From<Problem> for Failure {
    fn from(p: Problem) -> Self {
        Failure::Problem(p)
    }
}

/// The shared state of a running job that the computation updates.
#[derive(Debug, Default)]
pub struct JobControl {
    pub cancel: AtomicBool,
    /// `f64` bits of the progress in `0..=1`.
    pub progress: AtomicU64,
}

impl JobControl {
    pub fn set_progress(&self, p: f64) {
        self.progress
            .store(p.clamp(0.0, 1.0).to_bits(), Ordering::Relaxed);
    }
    pub fn progress(&self) -> f64 {
        f64::from_bits(self.progress.load(Ordering::Relaxed))
    }
    pub fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
    pub(crate) fn check(&self) -> Result<(), Failure> {
        if self.cancelled() {
            Err(Failure::Cancelled)
        } else {
            Ok(())
        }
    }
}

fn analysis_params(params: &CurvatureJobParams) -> AnalysisParams {
    let mut p = AnalysisParams {
        weld: params.weld,
        ..Default::default()
    };
    p.curvature.ring.area = params.area;
    p.curvature.principal_directions = params.quantities.iter().any(|q| q.needs_directions());
    p
}

fn analyse(mesh: &ReadMesh, params: &AnalysisParams) -> Result<CurvatureAnalysis, Failure> {
    let tri = TriMesh::new(mesh.positions.clone(), mesh.triangles.clone())
        .map_err(|e| Problem::from_mesh_error(&e))?;
    analyze_curvature(tri, params).map_err(|e| Failure::Problem(Problem::from_mesh_error(&e)))
}

/// The limits a job's readers enforce before allocating: meshes' and fields'.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct JobLimits {
    /// Meshes and JSON complexes.
    pub read: ReadLimits,
    /// PNG images and `.npy` arrays.
    pub field: FieldLimits,
}

/// [`compute_with_limits`] with the default [`FieldLimits`] (meshes take `limits`).
pub fn compute(
    input: &JobInput,
    params: &JobParams,
    limits: &ReadLimits,
    control: &JobControl,
    debug_delay: Duration,
) -> Result<JobOutput, Failure> {
    let limits = JobLimits {
        read: *limits,
        field: FieldLimits::default(),
    };
    compute_with_limits(input, params, &limits, control, debug_delay)
}

/// Runs the job: reads the upload and analyses or smooths each mesh or field. Checks `control`
/// for cancellation between stages.
pub fn compute_with_limits(
    input: &JobInput,
    params: &JobParams,
    limits: &JobLimits,
    control: &JobControl,
    debug_delay: Duration,
) -> Result<JobOutput, Failure> {
    let until = Instant::now() + debug_delay;
    while Instant::now() < until {
        control.check()?;
        std::thread::sleep(Duration::from_millis(5).min(until - Instant::now()));
    }
    control.check()?;
    match params {
        JobParams::Curvature(p) => compute_curvature(input, p, &limits.read, control),
        JobParams::Smooth(p) => compute_smooth(input, p, &limits.read, control),
        JobParams::FieldCurvature(p) => compute_field_curvature(input, p, limits, control)
            .map(|f| JobOutput::Field(Box::new(f))),
        JobParams::FieldSmooth(p) => {
            compute_field_smooth(input, p, limits, control).map(|f| JobOutput::Field(Box::new(f)))
        }
    }
}

/// The meshes of a glTF upload (GLB, or `.gltf` with its uploaded resources).
pub(crate) fn read_gltf_upload(
    input: &JobInput,
    limits: &ReadLimits,
) -> Result<GltfMeshes, Failure> {
    let lookup = |uri: &str| input.resources.get(uri).cloned();
    read_gltf(&input.body, &lookup, limits).map_err(|e| Problem::from_read_error(&e).into())
}

/// What a non-glTF upload holds.
pub(crate) enum MeshUpload {
    /// A triangle mesh in R^3 (every mesh format; a JSON mesh with rows of 3).
    Mesh(ReadMesh),
    /// A JSON mesh in R^n, n != 3, or of tetrahedra: the nD engine's
    /// ([`super::complexes`]).
    Complex(JsonComplex),
}

/// The one mesh of a non-glTF upload in `format` (a JSON body parsed once, whatever it holds).
pub(crate) fn read_mesh_upload(
    input: &JobInput,
    format: MeshFormat,
    limits: &ReadLimits,
) -> Result<MeshUpload, Failure> {
    let read_error = |e: ReadError| Failure::from(Problem::from_read_error(&e));
    match format {
        MeshFormat::Json => Ok(read_json_complex(&input.body, limits)
            .map_err(read_error)?
            .into_surface_mesh()
            .map_or_else(MeshUpload::Complex, MeshUpload::Mesh)),
        _ => crate::formats::read_mesh(&input.body, format, limits)
            .map(MeshUpload::Mesh)
            .map_err(read_error),
    }
}

/// Reads the upload and analyses each mesh.
fn compute_curvature(
    input: &JobInput,
    params: &CurvatureJobParams,
    limits: &ReadLimits,
    control: &JobControl,
) -> Result<JobOutput, Failure> {
    let analysis_params = analysis_params(params);
    match input.format {
        MeshFormat::Glb | MeshFormat::Gltf => {
            let meshes = read_gltf_upload(input, limits)?;
            control.set_progress(0.2);
            let total: usize = meshes.meshes.iter().map(|m| m.mesh.positions.len()).sum();
            let mut done = 0;
            let mut analyses = Vec::with_capacity(meshes.meshes.len());
            for m in &meshes.meshes {
                control.check()?;
                analyses.push(analyse(&m.mesh, &analysis_params)?);
                done += m.mesh.positions.len();
                control.set_progress(0.2 + 0.8 * done as f64 / total.max(1) as f64);
            }
            Ok(JobOutput::Gltf {
                document: input.body.clone(),
                resources: input.resources.clone(),
                meshes,
                analyses,
            })
        }
        format => {
            let mesh = match read_mesh_upload(input, format, limits)? {
                MeshUpload::Mesh(mesh) => mesh,
                MeshUpload::Complex(c) => {
                    return compute_complex_curvature(c, params, limits, control)
                        .map(|c| JobOutput::ComplexCurvature(Box::new(c)));
                }
            };
            control.set_progress(0.3);
            control.check()?;
            let analysis = analyse(&mesh, &analysis_params)?;
            control.set_progress(1.0);
            Ok(JobOutput::Mesh {
                input: mesh,
                analysis: Box::new(analysis),
            })
        }
    }
}

/// Renders `output` as `representation`.
pub fn render(
    output: &JobOutput,
    params: &JobParams,
    representation: Representation,
) -> Result<Vec<u8>, Problem> {
    match (output, params) {
        (JobOutput::Smoothed(s), _) => render_smooth(s, representation),
        (JobOutput::ComplexCurvature(c), _) => render_complex_curvature(c, representation),
        (JobOutput::Field(f), JobParams::Smooth(_)) => render_complex_smooth(f, representation),
        (JobOutput::Field(f), _) => render_field(f, representation),
        (_, JobParams::Curvature(p)) => render_curvature(output, p, representation),
        (_, _) => Err(Problem::internal("a job without its kind's result")),
    }
}

fn render_curvature(
    output: &JobOutput,
    params: &CurvatureJobParams,
    representation: Representation,
) -> Result<Vec<u8>, Problem> {
    let io_error = |e: std::io::Error| Problem::internal(format!("writing the result: {e}"));
    match (output, representation) {
        (JobOutput::Mesh { analysis, .. }, Representation::Json) => {
            let mut out = Vec::new();
            write_curvature_json(&mut out, analysis, &params.quantities, params.area)
                .map_err(io_error)?;
            Ok(out)
        }
        (JobOutput::Mesh { analysis, .. }, Representation::Npz) => {
            let mut out = Cursor::new(Vec::new());
            write_curvature_npz(&mut out, analysis, &params.quantities).map_err(io_error)?;
            Ok(out.into_inner())
        }
        (JobOutput::Mesh { input, analysis }, Representation::Glb) => {
            let attributes: Vec<_> = params
                .quantities
                .iter()
                .filter_map(|&q| quantity_attribute(analysis, q))
                .collect();
            let color = quantity_color(analysis, params.color_by, params.color_range);
            let normals: Vec<[f32; 3]> = (0..analysis.input_vertex_count())
                .map(|v| analysis.vertices.normals[analysis.welded_vertex(v)].map(|c| c as f32))
                .collect();
            Ok(mesh_to_glb(
                &input.positions,
                &input.triangles,
                &attributes,
                color.as_ref(),
                Some(&normals),
            ))
        }
        (JobOutput::Gltf { analyses, .. }, Representation::Json) => {
            Ok(gltf_json(output, analyses, params))
        }
        (
            JobOutput::Gltf {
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
            JobOutput::Gltf {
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
            let colors: Option<Vec<_>> = analyses
                .iter()
                .map(|a| quantity_color(a, params.color_by, params.color_range))
                .collect();
            let lookup = |uri: &str| resources.get(uri).cloned();
            augment_gltf(document, &lookup, meshes, &attributes, colors.as_deref())
                .map_err(|e| Problem::from_read_error(&e))
        }
        (_, Representation::Mesh(_) | Representation::Png | Representation::Npy)
        | (JobOutput::Smoothed(_) | JobOutput::Field(_) | JobOutput::ComplexCurvature(_), _) => {
            Err(not_acceptable())
        }
    }
}

fn not_acceptable() -> Problem {
    Problem::new(
        axum::http::StatusCode::NOT_ACCEPTABLE,
        "not-acceptable",
        "Not acceptable",
        "curvature results are available as application/json, application/x-npz and \
         model/gltf-binary",
    )
}

/// Sums two summaries: additive totals and counts add; `mean_edge_length` is averaged weighted
/// by edge count; `gauss_bonnet_residual` adds (it is additive over disjoint surfaces) and is
/// `null` if either is.
fn merge_summaries(a: &mut Map<String, Value>, b: &Map<String, Value>) {
    let edges = |m: &Map<String, Value>| m.get("edges").and_then(Value::as_f64).unwrap_or(0.0);
    let (ea, eb) = (edges(a), edges(b));
    for (k, vb) in b {
        let merged = match (k.as_str(), a.get(k), vb) {
            ("mean_edge_length", Some(x), y) => match (x.as_f64(), y.as_f64()) {
                (Some(x), Some(y)) if ea + eb > 0.0 => json!((x * ea + y * eb) / (ea + eb)),
                _ => Value::Null,
            },
            (_, Some(Value::Object(x)), Value::Object(y)) => {
                let mut x = x.clone();
                for (name, c) in y {
                    let sum =
                        x.get(name).and_then(Value::as_u64).unwrap_or(0) + c.as_u64().unwrap_or(0);
                    x.insert(name.clone(), json!(sum));
                }
                Value::Object(x)
            }
            (_, Some(x), y) if x.is_i64() && y.is_i64() => {
                json!(x.as_i64().unwrap_or(0) + y.as_i64().unwrap_or(0))
            }
            (_, Some(x), y) if x.is_number() && y.is_number() => {
                json!(x.as_f64().unwrap_or(0.0) + y.as_f64().unwrap_or(0.0))
            }
            (_, Some(Value::Null), _) | (_, _, Value::Null) if k != "area_kind" => Value::Null,
            (_, Some(x), _) => x.clone(),
            (_, None, y) => y.clone(),
        };
        a.insert(k.clone(), merged);
    }
}

/// The JSON result of a glTF upload: the fields of the single-mesh result over all meshes'
/// vertices concatenated in document order (mesh order, within a mesh its primitives' accessor
/// order), `summary` added up over the meshes, and a `meshes` array saying where each mesh's
/// vertices start (`first_vertex`) with its own summary.
fn gltf_json(
    output: &JobOutput,
    analyses: &[CurvatureAnalysis],
    params: &CurvatureJobParams,
) -> Vec<u8> {
    let JobOutput::Gltf { meshes, .. } = output else {
        unreachable!("gltf_json takes a glTF output")
    };
    let summaries: Vec<Map<String, Value>> = analyses
        .iter()
        .map(|a| serde_json::from_slice(&summary_json(a, params.area)).unwrap_or_default())
        .collect();
    let mut total = Map::new();
    for s in &summaries {
        if total.is_empty() {
            total = s.clone();
        } else {
            merge_summaries(&mut total, s);
        }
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
                "summary": s,
            });
            first += a.input_vertex_count();
            entry
        })
        .collect();
    let names: Vec<&str> = params.quantities.iter().map(|q| q.name()).collect();
    let mut out = Vec::with_capacity(n * 64 * params.quantities.len() + 4096);
    out.extend_from_slice(
        format!(
            "{{\"vertex_count\":{n},\"face_count\":{f},\"dimension\":3,\"quantities\":{},\"summary\":{},\"meshes\":{},\"skipped\":{}",
            json!(names),
            Value::Object(total),
            Value::Array(mesh_list),
            json!(meshes.skipped),
        )
        .as_bytes(),
    );
    for &q in &params.quantities {
        out.extend_from_slice(format!(",\"{}\":[", q.name()).as_bytes());
        let mut first = true;
        for a in analyses {
            for v in 0..a.input_vertex_count() {
                if !first {
                    out.push(b',');
                }
                first = false;
                push_value(&mut out, q.value(a, a.welded_vertex(v)));
            }
        }
        out.push(b']');
    }
    out.extend_from_slice(b"}\n");
    out
}

//! The read -> compute -> render pipeline that the CLI and the service share, shaped like
//! mini-redis's `cmd/`: a [`Task`] (what to compute, with typed, validated options) runs on an
//! [`Input`] and gives an [`Output`] (the engine's result), which [`render`] writes as a
//! [`Representation`]. [`run`] and [`render`] are the only dispatchers; each task has its file:
//! [`curvature`], [`smooth`], [`field`] (PNG and `.npy` fields, JSON complexes on the field
//! routes), [`complex`] (JSON complexes in R^n or of tetrahedra on the mesh routes) and
//! [`operators`] (the matrices `L` and `M` as data).
//!
//! Everything here is synchronous (callers run it on rayon threads, never on tokio's) and
//! knows nothing of HTTP: failures are [`Error`]s, which the service maps to RFC 9457 problems
//! and the CLI to messages and exit codes.
//!
//! Decision: a job keeps the *engine result* (the analyses plus what the GLB output needs: the
//! input mesh, or the glTF document and its uploaded parts) and renders JSON, `.npz` or GLB on
//! each fetch, so one job serves every representation without storing three copies.

pub mod complex;
pub mod curvature;
pub mod error;
pub mod field;
pub mod operators;
pub mod params;
pub mod smooth;

use std::collections::HashMap;
use std::io::{self, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use bytes::Bytes;

pub use self::curvature::plot_style;
pub use self::error::{Error, Rejection, RejectionKind};
pub use self::params::{CurvatureJobParams, SmoothJobParams};
use crate::engine::CurvatureAnalysis;
use crate::formats::gltf::{GltfMesh, GltfMeshes};
use crate::formats::json::write_curvature_json;
use crate::formats::{FieldLimits, MeshDocument, MeshFormat, ReadLimits, ReadMesh, read_document};
use crate::pipeline::complex::{ComplexCurvature, render_complex_curvature, render_complex_smooth};
use crate::pipeline::field::{
    FieldCurvatureJobParams, FieldOutput, FieldSmoothJobParams, compute_field_curvature,
    compute_field_smooth, render_field,
};
use crate::pipeline::operators::{
    OperatorOutput, OperatorsJobParams, compute_operators, render_operator,
};
use crate::pipeline::smooth::{SmoothOutput, compute_smooth, render_smooth};

/// Uploaded files of a multipart glTF, by name (`uri` as the document writes it).
pub type Resources = HashMap<String, Vec<u8>>;

/// The upload of one job.
#[derive(Debug, Clone)]
pub struct Input {
    pub body: Bytes,
    pub format: MeshFormat,
    pub resources: Arc<Resources>,
    /// Kept alive exactly as long as the input (the service's memory reservation and client
    /// slot); empty for the CLI.
    pub hold: Hold,
}

/// Something the pipeline keeps but never looks at, dropped with the last clone of the
/// [`Input`] that carries it: the service puts its admission there, so that it is given back
/// when the job has computed (or was never run), whoever drops the input.
#[derive(Clone, Default)]
pub struct Hold(Option<Arc<dyn std::any::Any + Send + Sync>>);

impl Hold {
    pub fn new(held: impl std::any::Any + Send + Sync) -> Self {
        Self(Some(Arc::new(held)))
    }
}

impl std::fmt::Debug for Hold {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() {
            "Hold(..)"
        } else {
            "Hold(none)"
        })
    }
}

/// What a job computes, with its validated options.
#[derive(Debug, Clone)]
pub enum Task {
    Curvature(CurvatureJobParams),
    Smooth(SmoothJobParams),
    /// Curvature of a field (PNG, `.npy`, JSON complex in R^n).
    FieldCurvature(FieldCurvatureJobParams),
    /// Smoothing of a field by a Beltrami flow.
    FieldSmooth(FieldSmoothJobParams),
    /// The stiffness or mass matrix of a mesh or complex.
    Operators(OperatorsJobParams),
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
    /// Operators: the MatrixMarket coordinate format.
    MatrixMarket,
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
            Representation::MatrixMarket => "text/x-matrix-market",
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
pub enum Output {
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
    /// An operator matrix (`POST /v1/operators`).
    Operator(Box<OperatorOutput>),
}

impl Output {
    /// The URIs of the images a glTF upload references but did not upload (each is a 1 x 1
    /// white PNG in a GLB result: [`crate::formats::gltf::missing_image_uris`]); empty for
    /// other outputs.
    pub fn missing_images(&self) -> Vec<String> {
        let (document, resources) = match self {
            Output::Gltf {
                document,
                resources,
                ..
            } => (document, resources),
            Output::Smoothed(s) => match &**s {
                SmoothOutput::Gltf {
                    document,
                    resources,
                    ..
                } => (document, resources),
                SmoothOutput::Mesh { .. } => return Vec::new(),
            },
            _ => return Vec::new(),
        };
        // Presence is all that matters: no image bytes are copied.
        let present = |uri: &str| resources.contains_key(uri).then(Vec::new);
        crate::formats::gltf::missing_image_uris(document, &present)
    }

    /// Rough memory held, for the result budget.
    pub fn estimated_bytes(&self) -> usize {
        const PER_VERTEX: usize = 400; // analysis arrays, welded copy, input positions
        match self {
            Output::Smoothed(s) => s.estimated_bytes(),
            Output::Field(f) => f.estimated_bytes(),
            Output::ComplexCurvature(c) => c.estimated_bytes(),
            Output::Operator(o) => o.estimated_bytes(),
            Output::Mesh { input, .. } => {
                input.positions.len() * PER_VERTEX + input.triangles.len() * 24
            }
            Output::Gltf {
                document,
                resources,
                meshes,
                ..
            } => held_bytes(document, resources, meshes, PER_VERTEX, 24),
        }
    }

    pub fn vertex_count(&self) -> usize {
        match self {
            Output::Smoothed(s) => s.vertex_count(),
            Output::Field(f) => f.vertex_count(),
            Output::ComplexCurvature(c) => c.vertex_count(),
            Output::Operator(o) => o.vertex_count(),
            Output::Mesh { input, .. } => input.positions.len(),
            Output::Gltf { meshes, .. } => {
                meshes.meshes.iter().map(|m| m.mesh.positions.len()).sum()
            }
        }
    }
}

/// The shared state of a running job that the computation updates.
#[derive(Debug, Default)]
pub struct Control {
    pub cancel: AtomicBool,
    /// `f64` bits of the progress in `0..=1`.
    pub progress: AtomicU64,
}

impl Control {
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
    pub(crate) fn check(&self) -> Result<(), Error> {
        if self.cancelled() {
            Err(Error::Cancelled)
        } else {
            Ok(())
        }
    }
}

/// Runs `each` on every mesh of a glTF in document order, stopping before a mesh if the job was
/// cancelled. The meshes share the job's progress from `from` to `from + width` in proportion
/// to their vertex counts; `each` gets its mesh and the fractions where that share starts and
/// ends.
pub(crate) fn map_gltf_meshes<T>(
    meshes: &GltfMeshes,
    (from, width): (f64, f64),
    control: &Control,
    mut each: impl FnMut(&GltfMesh, f64, f64) -> Result<T, Error>,
) -> Result<Vec<T>, Error> {
    control.set_progress(from);
    let total: usize = meshes.meshes.iter().map(|m| m.mesh.positions.len()).sum();
    let fraction = |done: usize| from + width * done as f64 / total.max(1) as f64;
    let mut done = 0;
    let mut results = Vec::with_capacity(meshes.meshes.len());
    for m in &meshes.meshes {
        control.check()?;
        let start = fraction(done);
        done += m.mesh.positions.len();
        results.push(each(m, start, fraction(done))?);
    }
    Ok(results)
}

/// The limits a job's readers enforce before allocating: meshes' and fields'.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Limits {
    /// Meshes and JSON complexes.
    pub read: ReadLimits,
    /// PNG images and `.npy` arrays.
    pub field: FieldLimits,
}

/// Runs the job: reads the upload and analyses or smooths each mesh or field. Checks `control`
/// for cancellation between stages.
pub fn run(
    input: &Input,
    params: &Task,
    limits: &Limits,
    control: &Control,
    debug_delay: Duration,
) -> Result<Output, Error> {
    let until = Instant::now() + debug_delay;
    while Instant::now() < until {
        control.check()?;
        std::thread::sleep(Duration::from_millis(5).min(until - Instant::now()));
    }
    control.check()?;
    match params {
        Task::Curvature(p) => curvature::compute_curvature(input, p, &limits.read, control),
        Task::Smooth(p) => compute_smooth(input, p, &limits.read, control),
        Task::FieldCurvature(p) => {
            compute_field_curvature(input, p, limits, control).map(|f| Output::Field(Box::new(f)))
        }
        Task::FieldSmooth(p) => {
            compute_field_smooth(input, p, limits, control).map(|f| Output::Field(Box::new(f)))
        }
        Task::Operators(p) => compute_operators(input, p, &limits.read, control),
    }
}

/// Rough memory a glTF result holds: the document, its resources, and per vertex and per
/// triangle of its meshes what the result keeps.
pub(crate) fn held_bytes(
    document: &Bytes,
    resources: &Resources,
    meshes: &GltfMeshes,
    per_vertex: usize,
    per_triangle: usize,
) -> usize {
    document.len()
        + resources.values().map(Vec::len).sum::<usize>()
        + meshes
            .meshes
            .iter()
            .map(|m| m.mesh.positions.len() * per_vertex + m.mesh.triangles.len() * per_triangle)
            .sum::<usize>()
}

/// The upload read as its format holds it (a glTF's resources are the uploaded parts).
pub(crate) fn read_upload(input: &Input, limits: &ReadLimits) -> Result<MeshDocument, Error> {
    let lookup = |uri: &str| input.resources.get(uri).cloned();
    read_document(&input.body, input.format, &lookup, limits)
        .map_err(|e| Rejection::from_read_error(&e).into())
}

/// Renders `output` as `representation` into `out`, streaming where the writer allows it:
/// a mesh's curvature JSON (the largest result, about 350 bytes a vertex) is written as it is
/// formatted, never held whole; every other result is rendered ([`render`]) and then written.
/// `Err`: the result cannot be rendered, and nothing was written; `Ok(Err)`: writing failed
/// (a closed file or connection), `out` may hold part of the result.
pub fn render_into<W: Write>(
    output: &Output,
    params: &Task,
    representation: Representation,
    out: &mut W,
) -> Result<io::Result<()>, Rejection> {
    match (output, params, representation) {
        (Output::Mesh { analysis, .. }, Task::Curvature(p), Representation::Json) => {
            Ok(write_curvature_json(out, analysis, &p.quantities, p.area))
        }
        _ => Ok(out.write_all(&render(output, params, representation)?)),
    }
}

/// Renders `output` as `representation`.
pub fn render(
    output: &Output,
    params: &Task,
    representation: Representation,
) -> Result<Vec<u8>, Rejection> {
    match (output, params) {
        (Output::Smoothed(s), _) => render_smooth(s, representation),
        (Output::ComplexCurvature(c), _) => render_complex_curvature(c, representation),
        (Output::Operator(o), _) => render_operator(o, representation),
        (Output::Field(f), Task::Smooth(_)) => render_complex_smooth(f, representation),
        (Output::Field(f), _) => render_field(f, representation),
        (_, Task::Curvature(p)) => curvature::render_curvature(output, p, representation),
        (_, _) => Err(Rejection::internal("a job without its kind's result")),
    }
}

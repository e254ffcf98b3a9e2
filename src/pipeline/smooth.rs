//! Smoothing jobs: read the upload, weld each mesh, run the engine's flow on the welded mesh and
//! write the new positions back to every input vertex (copies of a welded vertex move together,
//! so seams never open), then render the smoothed mesh as GLB or a mesh format.
//!
//! A glTF upload is smoothed per glTF mesh (welded across its primitives, in the mesh's own
//! coordinates) and comes back as the same document with only POSITION, NORMAL and TANGENT
//! rewritten. Likewise an OBJ upload asked for as OBJ comes back as the same file with only the
//! `v` coordinates and the `vn` normals rewritten ([`rewrite_obj_positions`]), and a PLY upload
//! asked for as PLY as the same file, in its encoding, with only the vertices' `x y z` and
//! `nx ny nz` rewritten ([`rewrite_ply_positions`]).

use std::io::Cursor;
use std::sync::Arc;

use bytes::Bytes;

use crate::engine::TriMesh;
use crate::engine::mesh::Topology;
use crate::engine::mesh::weld::weld;
use crate::engine::smoothing::{FlowControl, SmoothError, SmoothReport, smooth_surface};
use crate::formats::MeshDocument;
use crate::formats::gltf::GltfMeshes;
use crate::formats::gltf::positions::{GltfPositionsParams, rewrite_gltf_positions};
use crate::formats::obj::rewrite_obj_positions;
use crate::formats::ply::rewrite_ply_positions;
use crate::formats::{MeshFormat, ReadLimits, ReadMesh};
use crate::formats::{MeshWriteError, write_mesh};
use crate::pipeline::error::ProblemType;
use crate::pipeline::{Error, Rejection, RejectionKind};

use crate::pipeline::complex::compute_complex_smooth;
use crate::pipeline::field::FieldOutput;
pub use crate::pipeline::params::{
    MAX_SMOOTH_STEPS, SmoothJobParams, check_steps, steps_rejection,
};
use crate::pipeline::{
    Control, Input, Output, Representation, Resources, map_gltf_meshes, mesh_media_type,
    read_upload,
};

/// A finished smoothing job: what rendering needs.
#[derive(Debug)]
pub enum SmoothOutput {
    /// One mesh (OBJ, PLY, STL, OFF, JSON): its triangles and the new position of every input
    /// vertex, in input order. `source` is the upload, which an OBJ result asked for as OBJ
    /// ([`rewrite_obj_positions`]) and a PLY result asked for as PLY
    /// ([`rewrite_ply_positions`]) are rewritten from.
    Mesh {
        format: MeshFormat,
        source: Bytes,
        triangles: Vec<[u32; 3]>,
        positions: Vec<[f64; 3]>,
        report: SmoothReport,
    },
    /// A glTF document: new positions per entry of `meshes.meshes`.
    Gltf {
        document: Bytes,
        resources: Arc<Resources>,
        meshes: GltfMeshes,
        positions: Vec<Vec<[f64; 3]>>,
        reports: Vec<SmoothReport>,
    },
}

impl SmoothOutput {
    /// Rough memory held, for the result budget.
    pub fn estimated_bytes(&self) -> usize {
        match self {
            SmoothOutput::Mesh {
                source,
                triangles,
                positions,
                ..
            } => source.len() + positions.len() * 24 + triangles.len() * 12,
            SmoothOutput::Gltf {
                document,
                resources,
                meshes,
                ..
            } => crate::pipeline::held_bytes(document, resources, meshes, 48, 12),
        }
    }

    pub fn vertex_count(&self) -> usize {
        match self {
            SmoothOutput::Mesh { positions, .. } => positions.len(),
            SmoothOutput::Gltf { positions, .. } => positions.iter().map(Vec::len).sum(),
        }
    }

    /// The input's own format.
    pub fn input_format(&self) -> MeshFormat {
        match self {
            SmoothOutput::Mesh { format, .. } => *format,
            SmoothOutput::Gltf { .. } => MeshFormat::Glb,
        }
    }

    /// One report per smoothed mesh.
    pub fn reports(&self) -> Vec<&SmoothReport> {
        match self {
            SmoothOutput::Mesh { report, .. } => vec![report],
            SmoothOutput::Gltf { reports, .. } => reports.iter().collect(),
        }
    }
}

/// Progress of one mesh's flow mapped into the job's `[start, start + span]`.
struct MeshProgress<'a> {
    control: &'a Control,
    start: f64,
    span: f64,
}

impl FlowControl for MeshProgress<'_> {
    fn cancelled(&self) -> bool {
        self.control.cancelled()
    }
    fn progress(&self, fraction: f64) {
        self.control.set_progress(self.start + self.span * fraction);
    }
}

/// The problem for a flow that stopped.
pub fn smooth_failure(e: SmoothError, mesh: Option<usize>) -> Error {
    let with_mesh = |p: Rejection| match mesh {
        Some(m) => p.with("mesh", m),
        None => p,
    };
    match e {
        SmoothError::Cancelled => Error::Cancelled,
        SmoothError::Mesh(e) => Error::Rejected(with_mesh(Rejection::from_mesh_error(&e))),
        SmoothError::Parameter(detail) => {
            Error::Rejected(Rejection::invalid_parameter("smoothing", detail))
        }
        SmoothError::NoScale => Error::Rejected(with_mesh(Rejection::of(
            ProblemType::DEGENERATE_MESH,
            "every edge of the mesh has zero length, so it has no scale to smooth at",
        ))),
        e @ SmoothError::Solve { step, .. } => Error::Rejected(with_mesh(
            Rejection::of(
                ProblemType::SOLVER_FAILED,
                format!(
                    "{e}; the mesh is too degenerate for this time step: try a smaller \
                     time_step or more steps"
                ),
            )
            .with("step", step),
        )),
    }
}

/// Welds `mesh`, smooths the welded surface and returns the new position of every input vertex.
fn smooth_one(
    mesh: &ReadMesh,
    params: &SmoothJobParams,
    control: &dyn FlowControl,
) -> Result<(Vec<[f64; 3]>, SmoothReport), SmoothError> {
    let tri = TriMesh::new(mesh.positions.clone(), mesh.triangles.clone())?;
    let welded = weld(tri, params.weld)?;
    let topology = Topology::new(&welded.mesh);
    let out = smooth_surface(&welded.mesh, &topology, &params.smooth, control)?;
    Ok((welded.expand(&out.positions), out.report))
}

/// Reads and smooths the upload: meshes by the engine's mesh flows ([`Output::Smoothed`]),
/// a JSON complex in R^n or of tetrahedra by the nD flow ([`Output::Field`],
/// [`super::complex`]).
pub fn compute_smooth(
    input: &Input,
    params: &SmoothJobParams,
    limits: &ReadLimits,
    control: &Control,
) -> Result<Output, Error> {
    compute_mesh_smooth(input, params, limits, control).map(|out| match out {
        Smoothing::Mesh(s) => Output::Smoothed(Box::new(s)),
        Smoothing::Complex(f) => Output::Field(Box::new(f)),
    })
}

/// What a smoothing job produced.
enum Smoothing {
    Mesh(SmoothOutput),
    Complex(FieldOutput),
}

fn compute_mesh_smooth(
    input: &Input,
    params: &SmoothJobParams,
    limits: &ReadLimits,
    control: &Control,
) -> Result<Smoothing, Error> {
    match read_upload(input, limits)? {
        MeshDocument::Gltf(meshes) => {
            let smoothed = map_gltf_meshes(&meshes, (0.1, 0.9), control, |m, start, end| {
                let progress = MeshProgress {
                    control,
                    start,
                    span: end - start,
                };
                smooth_one(&m.mesh, params, &progress)
                    .map_err(|e| smooth_failure(e, Some(m.mesh_index)))
            })?;
            let (positions, reports) = smoothed.into_iter().unzip();
            Ok(Smoothing::Mesh(SmoothOutput::Gltf {
                document: input.body.clone(),
                resources: input.resources.clone(),
                meshes,
                positions,
                reports,
            }))
        }
        MeshDocument::Complex(c) => {
            compute_complex_smooth(c, params, limits, control).map(Smoothing::Complex)
        }
        MeshDocument::Mesh(mesh) => {
            let format = input.format;
            control.set_progress(0.1);
            control.check()?;
            let progress = MeshProgress {
                control,
                start: 0.1,
                span: 0.9,
            };
            let (positions, report) =
                smooth_one(&mesh, params, &progress).map_err(|e| smooth_failure(e, None))?;
            Ok(Smoothing::Mesh(SmoothOutput::Mesh {
                format,
                source: input.body.clone(),
                triangles: mesh.triangles,
                positions,
                report,
            }))
        }
    }
}

fn write_problem(e: MeshWriteError) -> Rejection {
    match e {
        MeshWriteError::Document(e) => Rejection::from_read_error(&e),
        e @ (MeshWriteError::BadCoordinate { .. }
        | MeshWriteError::IndexOutOfRange { .. }
        | MeshWriteError::TooLarge(_)) => Rejection::new(
            RejectionKind::Unprocessable,
            "unwritable-result",
            "Result cannot be written",
            format!("{e}"),
        ),
        e => Rejection::internal(format!("writing the result: {e}")),
    }
}

/// The 406 of a smoothing result, naming the representations it can take in its detail and
/// in `supported`: GLB always; for a mesh input also every mesh format (the input's own among
/// them).
pub fn smooth_not_acceptable(input_format: MeshFormat) -> Rejection {
    let offered: Vec<&str> = match input_format {
        MeshFormat::Glb | MeshFormat::Gltf => vec!["model/gltf-binary"],
        _ => [
            MeshFormat::Glb,
            MeshFormat::Obj,
            MeshFormat::Ply,
            MeshFormat::Stl,
            MeshFormat::Off,
            MeshFormat::Json,
        ]
        .map(mesh_media_type)
        .to_vec(),
    };
    Rejection::of(
        ProblemType::NOT_ACCEPTABLE,
        format!(
            "this smoothing result is available as {}",
            offered.join(", ")
        ),
    )
    .with("supported", offered)
}

/// Renders a smoothing result.
pub fn render_smooth(
    output: &SmoothOutput,
    representation: Representation,
) -> Result<Vec<u8>, Rejection> {
    let Representation::Mesh(format) = representation else {
        return Err(smooth_not_acceptable(output.input_format()));
    };
    match output {
        SmoothOutput::Gltf {
            document,
            resources,
            meshes,
            positions,
            ..
        } => {
            if format != MeshFormat::Glb {
                return Err(smooth_not_acceptable(MeshFormat::Glb));
            }
            let lookup = |uri: &str| resources.get(uri).cloned();
            rewrite_gltf_positions(
                document,
                &lookup,
                meshes,
                positions,
                &GltfPositionsParams::default(),
            )
            .map_err(write_problem)
        }
        SmoothOutput::Mesh {
            format: input_format,
            source,
            triangles,
            positions,
            ..
        } => {
            if format == MeshFormat::Gltf {
                return Err(smooth_not_acceptable(MeshFormat::Obj));
            }
            // The same format back is the user's file with new positions.
            if format == *input_format {
                match format {
                    MeshFormat::Obj => {
                        return rewrite_obj_positions(source, positions).map_err(write_problem);
                    }
                    MeshFormat::Ply => {
                        return rewrite_ply_positions(source, positions, triangles)
                            .map_err(write_problem);
                    }
                    _ => {}
                }
            }
            let mut out = Cursor::new(Vec::new());
            write_mesh(&mut out, format, positions, triangles).map_err(write_problem)?;
            Ok(out.into_inner())
        }
    }
}

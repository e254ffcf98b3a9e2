//! `beltrami operators MESH [--matrix laplacian|mass] [-o FILE]`: the cotangent stiffness `L` or
//! the mass matrix `M` of the welded mesh as data, as `POST /v1/operators` gives it.

use std::io::{self, Write};
use std::path::{Path, PathBuf};

use super::{
    CliError, MeshLimitArgs, compute_once, mesh_job_limits, named, output_representation,
    read_input,
};
use crate::engine::geometry::AreaKind;
use crate::engine::mesh::WeldMode;
use crate::pipeline::operators::{OperatorMatrix, OperatorsJobParams};
use crate::pipeline::{Representation, Task, render};

#[derive(clap::Args, Debug)]
pub struct OperatorsArgs {
    /// Input mesh: .obj, .ply, .stl, .off, .json, .glb or .gltf (other extensions are sniffed).
    pub mesh: PathBuf,
    /// `laplacian`: the cotangent stiffness L (positive semi-definite; libigl's cotmatrix is
    /// -L). `mass`: the diagonal M = diag(A_i) of `--area`'s vertex areas.
    #[arg(long, value_parser = named::<OperatorMatrix>(OperatorMatrix::NAMES), default_value_t = OperatorMatrix::default())]
    pub matrix: OperatorMatrix,
    /// Vertex areas of the mass matrix (ignored by `laplacian`).
    #[arg(long, value_parser = named::<AreaKind>(AreaKind::NAMES), default_value_t = AreaKind::default())]
    pub area: AreaKind,
    /// Welding of coincident vertices: `exact` (the default), `none`, or a distance in mesh
    /// units. The matrix is over the welded vertices; `vertex_map` gives each input vertex's
    /// row.
    #[arg(long, default_value_t = WeldMode::default())]
    pub weld: WeldMode,
    /// Output file; its extension picks the format: .mtx (MatrixMarket, the default, also for
    /// standard output), .npz (scipy.sparse.load_npz reads it) or .json (COO triplets).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    #[command(flatten)]
    pub limits: MeshLimitArgs,
}

/// The output formats by extension, the default (also for standard output) first.
const OUTPUTS: [(&str, Representation); 3] = [
    ("mtx", Representation::MatrixMarket),
    ("npz", Representation::Npz),
    ("json", Representation::Json),
];

/// Runs `beltrami operators`.
pub fn run(args: &OperatorsArgs) -> Result<(), CliError> {
    let representation = output_representation(args.output.as_deref(), &OUTPUTS)?;
    let input = read_input(&args.mesh)?;
    let params = Task::Operators(OperatorsJobParams {
        matrix: args.matrix,
        area: args.area,
        weld: args.weld,
    });
    let output = compute_once(&input, &params, &mesh_job_limits(&args.limits), &args.mesh)?;
    let rendered = render(&output, &params, representation)
        .map_err(|p| CliError::input(format!("{}: {}", args.mesh.display(), p.detail)))?;
    match &args.output {
        Some(path) => std::fs::write(path, &rendered).map_err(|e| CliError::io(path, e)),
        None => io::stdout()
            .lock()
            .write_all(&rendered)
            .map_err(|e| CliError::io(Path::new("<stdout>"), e)),
    }
}

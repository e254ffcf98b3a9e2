//! `beltrami curvature MESH [-o FILE]`: per-vertex curvature as JSON, `.npz` or a GLB plot.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::{
    CliError, MeshLimitArgs, compute_once, mesh_job_limits, named, option_error, read_input,
};
use crate::engine::estimators::{Estimator, EstimatorParams};
use crate::engine::geometry::AreaKind;
use crate::engine::mesh::WeldMode;
use crate::formats::Quantity;
use crate::formats::gltf::{Colormap, PlotMaterial};
use crate::pipeline::params::parse_color_range;
use crate::pipeline::{CurvatureJobParams, Representation, Task, render_into};

#[derive(clap::Args, Debug)]
pub struct CurvatureArgs {
    /// Input mesh: .obj, .ply, .stl, .off, .json, .glb or .gltf (other extensions are sniffed).
    pub mesh: PathBuf,
    /// Output file; its extension picks the format: .json (the default, also for standard
    /// output), .npz (NumPy arrays) or .glb (the mesh with the values as vertex attributes and
    /// a false-colour COLOR_0).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Quantity shown by the GLB output's COLOR_0.
    #[arg(long, default_value = "mean_curvature")]
    pub color_by: String,
    /// Values at the colormap's first and last colour as `LO,HI` (`HI,LO` reverses the map).
    /// Default: the 2nd to 98th percentile of the defined values, symmetric about 0 for a
    /// signed quantity.
    #[arg(long, value_parser = parse_color_range, allow_hyphen_values = true)]
    pub color_range: Option<(f64, f64)>,
    /// Colormap of the GLB plot. Default: cool_warm for a signed quantity (curvatures, angle
    /// defects), viridis for an unsigned one (areas, flags).
    #[arg(long, value_parser = named::<Colormap>(Colormap::NAMES))]
    pub colormap: Option<Colormap>,
    /// Material of the GLB plot's primitives: `variants` (the unlit plot material, the
    /// original materials kept as a KHR_materials_variants variant), `replace` (the unlit plot
    /// material only) or `keep` (the original materials, which tint the plot).
    #[arg(long, value_parser = named::<PlotMaterial>(PlotMaterial::NAMES), default_value_t = PlotMaterial::default())]
    pub plot_material: PlotMaterial,
    /// Vertex area the averages are taken over.
    #[arg(long, value_parser = named::<AreaKind>(AreaKind::NAMES), default_value_t = AreaKind::default())]
    pub area: AreaKind,
    /// Welding of coincident vertices: `exact` (bit-identical positions, the default), `none`,
    /// or a distance in mesh units (e.g. `1e-6`).
    #[arg(long, default_value_t = WeldMode::default())]
    pub weld: WeldMode,
    /// Estimator of H, K, k1, k2 and the principal directions: `meyer` (the paper's one-ring
    /// operators, the default), `rusinkiewicz`, `jet` or `icc`. The mean curvature normal,
    /// the areas and the normals stay the paper's.
    #[arg(long, value_parser = named::<Estimator>(Estimator::NAMES), default_value_t = Estimator::default())]
    pub estimator: Estimator,
    /// Neighbourhood radius of the estimator in units of the mean edge length (0: the
    /// one-ring; up to 16). Default: rusinkiewicz 0, jet 2, icc 1.
    #[arg(long, allow_hyphen_values = true)]
    pub radius: Option<f64>,
    /// Degree of the jet (`--estimator jet`): 2 (the default) to 4.
    #[arg(long)]
    pub jet_degree: Option<u8>,
    /// Comma-separated quantities (default: the documented set), e.g. `mean_curvature,k1,k2`.
    #[arg(long)]
    pub quantities: Option<String>,
    /// Print the time of each stage to standard error.
    #[arg(long)]
    pub timings: bool,
    #[command(flatten)]
    pub limits: MeshLimitArgs,
}

/// The result representation for an output path: from its extension (JSON by default).
fn representation(path: Option<&Path>) -> Result<Representation, CliError> {
    let ext = path
        .and_then(|p| p.extension())
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        None | Some("json") => Ok(Representation::Json),
        Some("npz") => Ok(Representation::Npz),
        Some("glb") => Ok(Representation::Glb),
        Some(other) => Err(CliError::input(format!(
            "unsupported output format '.{other}' (supported: .json, .npz, .glb)"
        ))),
    }
}

/// Runs `beltrami curvature`.
pub fn run(args: &CurvatureArgs) -> Result<(), CliError> {
    let quantities = match &args.quantities {
        Some(list) => Quantity::parse_list(list).map_err(CliError::input)?,
        None => Quantity::DEFAULT.to_vec(),
    };
    let color_by = Quantity::from_name(&args.color_by).ok_or_else(|| {
        CliError::input(format!("unknown --color-by quantity '{}'", args.color_by))
    })?;
    let representation = representation(args.output.as_deref())?;
    let t0 = Instant::now();
    // The service's own read-and-analyse step, so that the CLI gives the same results.
    let input = read_input(&args.mesh)?;
    let curvature_params = CurvatureJobParams {
        quantities,
        quantities_given: args.quantities.is_some(),
        color_by,
        color_range: args.color_range,
        colormap: args.colormap,
        plot_material: args.plot_material,
        weld: args.weld,
        area: args.area,
        estimator: EstimatorParams {
            estimator: args.estimator,
            radius: args.radius,
            jet_degree: args.jet_degree,
        },
    };
    curvature_params.validate().map_err(option_error)?;
    let params = Task::Curvature(curvature_params.clone());
    let output = compute_once(&input, &params, &mesh_job_limits(&args.limits), &args.mesh)?;
    let t1 = Instant::now();
    let out_path = args.output.as_deref().unwrap_or(Path::new("<stdout>"));
    let mut sink: Box<dyn Write> = match &args.output {
        Some(path) => Box::new(BufWriter::with_capacity(
            1 << 20,
            File::create(path).map_err(|e| CliError::io(path, e))?,
        )),
        None => Box::new(BufWriter::with_capacity(1 << 20, io::stdout().lock())),
    };
    // Streamed where it can be: a million-vertex JSON result is never held in memory whole.
    render_into(&output, &params, representation, &mut sink)
        .map_err(|p| CliError::input(format!("{}: {}", args.mesh.display(), p.detail)))?
        .and_then(|()| sink.flush())
        .map_err(|e| CliError::io(out_path, e))?;
    let t2 = Instant::now();
    if args.timings {
        eprintln!(
            "read + analyze {:.3} s, write {:.3} s, total {:.3} s ({} input vertices)",
            (t1 - t0).as_secs_f64(),
            (t2 - t1).as_secs_f64(),
            (t2 - t0).as_secs_f64(),
            output.vertex_count(),
        );
    }
    Ok(())
}

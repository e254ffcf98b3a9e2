//! `beltrami smooth MESH [-o FILE]`: implicit or anisotropic smoothing, the input's format back.

use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::{
    CliError, MeshLimitArgs, compute_once, mesh_job_limits, named, option_error, read_input,
};
use crate::engine::estimators::Estimator;
use crate::engine::mesh::WeldMode;
use crate::engine::smoothing::{MeshSolver, Mollifier, SmoothMethod, SmoothParams, WeightParams};
use crate::formats::MeshFormat;
use crate::pipeline::smooth::SmoothJobParams;
use crate::pipeline::{Output, Representation, Task, render};

#[derive(clap::Args, Debug)]
pub struct SmoothArgs {
    /// Input mesh: .obj, .ply, .stl, .off, .json, .glb or .gltf (other extensions are sniffed).
    pub mesh: PathBuf,
    /// Output file; its extension picks the format: .glb, .obj, .ply, .stl, .off or .json.
    /// Default: standard output in the input's format (GLB for glTF input).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// `implicit` (mean curvature flow) or `anisotropic` (section 6.3, keeps edges and corners).
    #[arg(long, value_parser = named::<SmoothMethod>(SmoothMethod::NAMES), default_value_t = SmoothParams::default().method)]
    pub method: SmoothMethod,
    /// Number of backward-Euler steps, 1 to 1000 (the server's `MAX_SMOOTH_STEPS`).
    #[arg(long, default_value_t = SmoothParams::default().steps)]
    pub steps: u32,
    /// Time step in units of the squared mean edge length.
    #[arg(long, default_value_t = SmoothParams::default().time_step)]
    pub time_step: f64,
    /// Anisotropic feature threshold in units of 1 / mean edge length.
    #[arg(long, default_value_t = WeightParams::default().threshold)]
    pub threshold: f64,
    /// Anisotropic weights' lower clamp (the paper's -0.1).
    #[arg(long, default_value_t = WeightParams::default().min_weight, allow_negative_numbers = true)]
    pub min_weight: f64,
    /// Pre-mollification time step (units of the squared mean edge length) of the anisotropic
    /// classification; 0 classifies the current surface.
    #[arg(long, default_value_t = WeightParams::default().mollify)]
    pub mollify: f64,
    /// How the anisotropic classification's copy is mollified: `guided` (a bilateral filter of
    /// the face normals guided by the isotropic step, keeps sharp features) or `linear` (the
    /// isotropic step alone).
    #[arg(long, value_parser = named::<Mollifier>(Mollifier::NAMES), default_value_t = WeightParams::default().mollifier)]
    pub mollifier: Mollifier,
    /// Estimator of the principal curvatures the anisotropic classification reads (on the
    /// mollified copy, at its default radius): `meyer` (the paper's one-ring operators),
    /// `icc`, `jet` or `rusinkiewicz`, as `curvature --estimator`.
    #[arg(long, value_parser = named::<Estimator>(Estimator::NAMES), default_value_t = WeightParams::default().estimator)]
    pub estimator: Estimator,
    /// Keep the input's L and M instead of rebuilding them every step.
    #[arg(long)]
    pub fixed_operator: bool,
    /// Let closed components shrink instead of giving them their initial volume back after
    /// every step.
    #[arg(long)]
    pub no_volume_preservation: bool,
    /// Let boundary vertices move.
    #[arg(long)]
    pub free_boundary: bool,
    /// Straighten feature curves after the anisotropic flow.
    #[arg(long)]
    pub straighten_features: bool,
    /// Welding before smoothing: `exact`, `none` or a distance in mesh units.
    #[arg(long, default_value_t = WeldMode::default())]
    pub weld: WeldMode,
    /// Linear solves: `auto` (factored up to 200,000 welded vertices; above, iterative first,
    /// direct for the rest of the flow once an iteration fails), `direct` (sparse Cholesky /
    /// LU) or `iterative` (conjugate gradients / BiCGSTAB; slow on irregular meshes).
    #[arg(long, value_parser = named::<MeshSolver>(MeshSolver::NAMES), default_value_t = SmoothParams::default().solver)]
    pub solver: MeshSolver,
    /// Print the flow's report and timings to standard error.
    #[arg(long)]
    pub report: bool,
    #[command(flatten)]
    pub limits: MeshLimitArgs,
}

/// Runs `beltrami smooth`.
pub fn run(args: &SmoothArgs) -> Result<(), CliError> {
    let t0 = Instant::now();
    let input = read_input(&args.mesh)?;
    let output_format = match &args.output {
        None => match input.format {
            MeshFormat::Gltf => MeshFormat::Glb,
            f => f,
        },
        Some(path) => {
            let ext = path
                .extension()
                .and_then(|e| e.to_str())
                .map(str::to_ascii_lowercase);
            match ext.as_deref() {
                Some("glb") => MeshFormat::Glb,
                Some("obj") => MeshFormat::Obj,
                Some("ply") => MeshFormat::Ply,
                Some("stl") => MeshFormat::Stl,
                Some("off") => MeshFormat::Off,
                Some("json") => MeshFormat::Json,
                _ => {
                    return Err(CliError::input(format!(
                        "{}: the output extension must be .glb, .obj, .ply, .stl, .off or .json",
                        path.display()
                    )));
                }
            }
        }
    };
    // The job's own typed options and ranges, as the HTTP query fills them.
    let defaults = SmoothParams::default();
    let smooth = SmoothJobParams {
        smooth: SmoothParams {
            method: args.method,
            steps: args.steps,
            time_step: args.time_step,
            rebuild_operator: !args.fixed_operator,
            preserve_volume: !args.no_volume_preservation,
            fix_boundary: !args.free_boundary,
            weights: WeightParams {
                threshold: args.threshold,
                min_weight: args.min_weight,
                mollify: args.mollify,
                mollifier: args.mollifier,
                estimator: args.estimator,
                ..defaults.weights
            },
            straighten_features: args.straighten_features,
            solver: args.solver,
            ..defaults
        },
        weld: args.weld,
        input_format: input.format,
    };
    smooth.validate().map_err(option_error)?;
    let params = Task::Smooth(smooth);
    let output = compute_once(&input, &params, &mesh_job_limits(&args.limits), &args.mesh)?;
    let t1 = Instant::now();
    let rendered = render(&output, &params, Representation::Mesh(output_format))
        .map_err(|p| CliError::input(format!("{}: {}", args.mesh.display(), p.detail)))?;
    match &args.output {
        Some(path) => std::fs::write(path, &rendered).map_err(|e| CliError::io(path, e))?,
        None => io::stdout()
            .lock()
            .write_all(&rendered)
            .map_err(|e| CliError::io(Path::new("<stdout>"), e))?,
    }
    if args.report {
        if let Output::Smoothed(s) = &output {
            for r in s.reports() {
                eprintln!("{r:?}");
            }
        }
        eprintln!(
            "read + smooth {:.3} s, write {:.3} s",
            (t1 - t0).as_secs_f64(),
            t1.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

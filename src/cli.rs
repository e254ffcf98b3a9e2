//! The command-line front end: `beltrami curvature MESH [-o FILE]`, `beltrami generate`, and
//! `beltrami serve` / `beltrami health URL` for the HTTP service.
//!
//! Thin by design: it reads bytes and runs the service's own read-analyse-render step
//! (`service::jobs::compute`) without the server, so file results equal HTTP results, and
//! reports errors with the culprit named (file line, face, vertex). Exit status 0 on success, 2 for bad input or usage,
//! 1 for I/O failures.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::{Parser, Subcommand, ValueEnum};

use crate::engine::geometry::AreaKind;
use crate::engine::mesh::WeldMode;
use crate::engine::shapes;
use crate::engine::smoothing::{SmoothParams, WeightParams};
use crate::formats::Quantity;
use crate::formats::json::write_curvature_json;
use crate::formats::{FieldLimits, MeshFormat, ReadLimits, sniff};
use crate::pipeline::{
    Control, CurvatureJobParams, Error, Input, Limits, Output, Representation, Resources, Task,
    render, run,
};
use crate::service::http::negotiate::smooth_params;

#[derive(Parser, Debug)]
#[command(
    name = "beltrami",
    version,
    about = "Discrete differential-geometry operators (Meyer et al. 2002)"
)]
pub struct Cli {
    /// Without a subcommand, `beltrami` runs the service (`serve` with its defaults and the
    /// `BELTRAMI_*` environment), so that plain `cargo run --release` starts it.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// `serve`'s configuration from the environment alone.
#[derive(Parser, Debug)]
struct ServeDefaults {
    #[command(flatten)]
    config: crate::service::ServiceConfig,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Per-vertex curvature of a triangle mesh, written as JSON (api.md field names).
    Curvature(CurvatureArgs),
    /// Smooths a triangle mesh by implicit mean curvature flow or the paper's anisotropic,
    /// feature-preserving flow (section 6.3), as `POST /v1/smooth` does.
    Smooth(SmoothArgs),
    /// Denoises a field (PNG image, `.npy` array or JSON complex in R^n) by Beltrami flow
    /// (section 7.3), as `POST /v1/fields/smooth` does; the output has the input's format.
    FieldSmooth(FieldSmoothArgs),
    /// Writes a generated analytic mesh (for benchmarks and demos).
    Generate(GenerateArgs),
    /// Runs the HTTP service (flags or `BELTRAMI_*` variables; see `beltrami serve --help`).
    Serve(crate::service::ServiceConfig),
    /// Exits 0 if `URL/healthz` answers 200 (plain HTTP; for container health checks).
    Health {
        /// Base URL of the service, e.g. `http://127.0.0.1:8080`.
        #[arg(default_value = "http://127.0.0.1:8080")]
        url: String,
    },
}

/// The size limits of a mesh input (the server's flags of the same names; the defaults are
/// the engine's, larger than the server's, since a local file risks only its own process).
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct MeshLimitArgs {
    /// Most vertices the input may declare or contain (summed over a glTF's meshes).
    #[arg(long, default_value_t = ReadLimits::default().max_vertices)]
    pub max_vertices: usize,
    /// Most triangles the input may declare or contain (polygons count once per triangle).
    #[arg(long, default_value_t = ReadLimits::default().max_triangles)]
    pub max_faces: usize,
}

impl MeshLimitArgs {
    fn read_limits(&self) -> ReadLimits {
        ReadLimits {
            max_vertices: self.max_vertices,
            max_triangles: self.max_faces,
        }
    }
}

/// The size limits of a field input, checked from the PNG or `.npy` header before decoding.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct FieldLimitArgs {
    /// Most samples (pixels or voxels) of a PNG or `.npy` field.
    #[arg(long, default_value_t = crate::formats::DEFAULT_MAX_FIELD_SAMPLES)]
    pub max_field_samples: usize,
    /// Most values (samples times channels) of a PNG or `.npy` field.
    #[arg(long, default_value_t = crate::formats::DEFAULT_MAX_FIELD_VALUES)]
    pub max_field_values: usize,
}

impl FieldLimitArgs {
    fn field_limits(&self) -> FieldLimits {
        FieldLimits {
            max_samples: self.max_field_samples,
            max_values: self.max_field_values,
        }
    }
}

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
    /// Value range of the colormap as `LO,HI` (default: the 2nd to 98th percentile).
    #[arg(long, value_parser = parse_range)]
    pub color_range: Option<(f64, f64)>,
    /// Vertex area the averages are taken over.
    #[arg(long, value_enum, default_value_t = AreaArg::Mixed)]
    pub area: AreaArg,
    /// Welding of coincident vertices: `exact` (bit-identical positions, the default), `none`,
    /// or a distance in mesh units (e.g. `1e-6`).
    #[arg(long, default_value = "exact", value_parser = parse_weld)]
    pub weld: WeldMode,
    /// Comma-separated quantities (default: the api.md set), e.g. `mean_curvature,k1,k2`.
    #[arg(long)]
    pub quantities: Option<String>,
    /// Print the time of each stage to standard error.
    #[arg(long)]
    pub timings: bool,
    #[command(flatten)]
    pub limits: MeshLimitArgs,
}

#[derive(clap::Args, Debug)]
pub struct SmoothArgs {
    /// Input mesh: .obj, .ply, .stl, .off, .json, .glb or .gltf (other extensions are sniffed).
    pub mesh: PathBuf,
    /// Output file; its extension picks the format: .glb, .obj, .ply, .stl, .off or .json.
    /// Default: standard output in the input's format (GLB for glTF input).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// `implicit` (mean curvature flow) or `anisotropic` (section 6.3, keeps edges and corners).
    #[arg(long, value_enum, default_value_t = MethodArg::Implicit)]
    pub method: MethodArg,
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
    #[arg(long, value_enum, default_value_t = MollifierArg::Guided)]
    pub mollifier: MollifierArg,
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
    #[arg(long, default_value = "exact", value_parser = parse_weld)]
    pub weld: WeldMode,
    /// Linear solves: `auto` (factored up to 200,000 welded vertices; above, iterative first,
    /// direct for the rest of the flow once an iteration fails), `direct` (sparse Cholesky /
    /// LU) or `iterative` (conjugate gradients / BiCGSTAB; slow on irregular meshes).
    #[arg(long, value_enum, default_value_t = SolverArg::Auto)]
    pub solver: SolverArg,
    /// Print the flow's report and timings to standard error.
    #[arg(long)]
    pub report: bool,
    #[command(flatten)]
    pub limits: MeshLimitArgs,
}

#[derive(clap::Args, Debug)]
pub struct FieldSmoothArgs {
    /// Input field: .png, .npy or .json (a complex in R^n); other extensions are sniffed.
    pub field: PathBuf,
    /// Output file: .png, .npy or .json. The input's own extension keeps its format (same
    /// size, colour type and bit depth; same shape and dtype); a PNG input may write .npy
    /// (float64, (H, W) or (H, W, C), unrounded) and a uint8, uint16 or bool .npy image of 1 to
    /// 4 channels may write .png (8, 16 or 1 bit); other conversions are refused.
    #[arg(short, long)]
    pub output: PathBuf,
    /// `isotropic` (Beltrami flow) or `anisotropic` (with edge stopping).
    #[arg(long, value_enum, default_value_t = FieldMethodArg::Isotropic)]
    pub method: FieldMethodArg,
    /// Number of implicit steps, 1 to 1000 (the server's `MAX_SMOOTH_STEPS`).
    #[arg(long, default_value_t = crate::engine::nd::flow::DEFAULT_STEPS)]
    pub steps: usize,
    /// Dimensionless time step in units of the squared grid spacing (default 1 isotropic,
    /// 2 anisotropic).
    #[arg(long)]
    pub time_step: Option<f64>,
    /// Anisotropic: edge threshold as a multiple of the median cell's edge indicator.
    #[arg(long, default_value_t = crate::engine::nd::edge_stopping::DEFAULT_RELATIVE_THRESHOLD)]
    pub edge_threshold: f64,
    /// Keep the input's L and M instead of rebuilding them every step (a linear flow).
    #[arg(long)]
    pub fixed_operator: bool,
    /// How a 3-D .npy is read: auto (last axis <= 4 is channels), hwc or dhw.
    #[arg(long, default_value = "auto")]
    pub layout: String,
    /// Value scale beta (coordinate units per value unit); default: the value range spans 16
    /// grid spacings.
    #[arg(long)]
    pub value_scale: Option<f64>,
    /// Limits of a JSON complex.
    #[command(flatten)]
    pub mesh_limits: MeshLimitArgs,
    #[command(flatten)]
    pub field_limits: FieldLimitArgs,
}

#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
pub enum FieldMethodArg {
    Isotropic,
    Anisotropic,
}

#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
pub enum MethodArg {
    Implicit,
    Anisotropic,
}

#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
pub enum MollifierArg {
    Guided,
    Linear,
}

#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
pub enum SolverArg {
    Auto,
    Direct,
    Iterative,
}

#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
pub enum AreaArg {
    Mixed,
    Voronoi,
    Barycentric,
}

impl From<AreaArg> for AreaKind {
    fn from(a: AreaArg) -> Self {
        match a {
            AreaArg::Mixed => AreaKind::Mixed,
            AreaArg::Voronoi => AreaKind::Voronoi,
            AreaArg::Barycentric => AreaKind::Barycentric,
        }
    }
}

fn parse_range(s: &str) -> Result<(f64, f64), String> {
    let (lo, hi) = s.split_once(',').ok_or("expected LO,HI")?;
    let parse = |x: &str| x.trim().parse::<f64>().map_err(|e| format!("'{x}': {e}"));
    let (lo, hi) = (parse(lo)?, parse(hi)?);
    if lo.is_finite() && hi.is_finite() && lo < hi {
        Ok((lo, hi))
    } else {
        Err(format!("expected finite LO < HI, got {lo},{hi}"))
    }
}

fn parse_weld(s: &str) -> Result<WeldMode, String> {
    match s {
        "exact" => Ok(WeldMode::Exact),
        "none" => Ok(WeldMode::None),
        _ => match s.parse::<f64>() {
            Ok(d) if d > 0.0 && d.is_finite() => Ok(WeldMode::Tolerance(d)),
            _ => Err(format!(
                "expected exact, none or a positive distance, got '{s}'"
            )),
        },
    }
}

#[derive(clap::Args, Debug)]
pub struct GenerateArgs {
    #[command(subcommand)]
    pub shape: Shape,
    /// Output file (.obj).
    #[arg(short, long, global = true)]
    pub output: Option<PathBuf>,
}

#[derive(Subcommand, Debug, Clone, Copy)]
pub enum Shape {
    /// Unit sphere by quadrisecting an octahedron LEVELS times (9 levels: 1,048,578 vertices).
    Sphere {
        #[arg(long, default_value_t = 4)]
        levels: u32,
    },
    /// Torus around z with major radius R and minor radius r on an NU x NV grid.
    Torus {
        #[arg(long, default_value_t = 1.0)]
        major: f64,
        #[arg(long, default_value_t = 0.4)]
        minor: f64,
        #[arg(long, default_value_t = 96)]
        nu: usize,
        #[arg(long, default_value_t = 48)]
        nv: usize,
        /// Random offset of each vertex's angles, in grid steps (< 0.5).
        #[arg(long, default_value_t = 0.0)]
        jitter: f64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

/// A failure with its exit status.
pub struct CliError {
    pub message: String,
    pub status: u8,
}

impl CliError {
    fn input(message: impl Into<String>) -> Self {
        Self {
            message: message.into(),
            status: 2,
        }
    }
    fn io(path: &Path, e: io::Error) -> Self {
        Self {
            message: format!("{}: {e}", path.display()),
            status: 1,
        }
    }
}

/// Runs the command line; returns the process exit status.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let command = cli
        .command
        .unwrap_or_else(|| Command::Serve(ServeDefaults::parse_from(["beltrami"]).config));
    let result = match command {
        Command::Curvature(args) => curvature(&args),
        Command::Smooth(args) => smooth(&args),
        Command::FieldSmooth(args) => field_smooth(&args),
        Command::Generate(args) => generate(&args),
        Command::Serve(config) => crate::service::serve_main(config).map_err(|e| CliError {
            message: format!("serve: {e}"),
            status: 1,
        }),
        Command::Health { url } => {
            crate::service::health::check(&url, std::time::Duration::from_secs(5)).map_err(|e| {
                CliError {
                    message: format!("health: {e}"),
                    status: 1,
                }
            })
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("beltrami: {}", e.message);
            ExitCode::from(e.status)
        }
    }
}

/// The mesh format of a file: from its extension, else sniffed from its bytes.
fn mesh_format(path: &Path, bytes: &[u8]) -> Result<MeshFormat, CliError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    let by_extension = match ext.as_str() {
        "obj" => Some(MeshFormat::Obj),
        "ply" => Some(MeshFormat::Ply),
        "stl" => Some(MeshFormat::Stl),
        "off" => Some(MeshFormat::Off),
        "json" => Some(MeshFormat::Json),
        "glb" => Some(MeshFormat::Glb),
        "gltf" => Some(MeshFormat::Gltf),
        _ => None,
    };
    by_extension.or_else(|| sniff::sniff(bytes)).ok_or_else(|| {
        CliError::input(format!(
            "{}: unsupported mesh format '.{ext}': the extension is not one of obj, ply, stl, \
             off, json, glb, gltf and the content looks like none of them",
            path.display()
        ))
    })
}

/// The files a `.gltf` document refers to by relative URI, read from its directory. Absolute
/// paths, `..` and URL schemes are refused: a document must not make the tool read elsewhere.
fn gltf_resources(path: &Path, document: &[u8]) -> Result<Resources, CliError> {
    let json: serde_json::Value = serde_json::from_slice(document).map_err(|e| {
        CliError::input(format!("{}: not a glTF JSON document: {e}", path.display()))
    })?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut resources = Resources::new();
    for list in ["buffers", "images"] {
        for item in json[list].as_array().into_iter().flatten() {
            let Some(uri) = item["uri"].as_str() else {
                continue;
            };
            if uri.starts_with("data:") || resources.contains_key(uri) {
                continue;
            }
            let relative = Path::new(uri);
            let safe = !uri.contains(':')
                && relative
                    .components()
                    .all(|c| matches!(c, std::path::Component::Normal(_)));
            if !safe {
                return Err(CliError::input(format!(
                    "{}: {list} URI '{uri}' is not a plain relative path",
                    path.display()
                )));
            }
            let file = dir.join(relative);
            let bytes = std::fs::read(&file).map_err(|e| CliError::io(&file, e))?;
            resources.insert(uri.to_string(), bytes);
        }
    }
    Ok(resources)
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

fn curvature(args: &CurvatureArgs) -> Result<(), CliError> {
    let quantities = match &args.quantities {
        Some(list) => Quantity::parse_list(list).map_err(CliError::input)?,
        None => Quantity::DEFAULT.to_vec(),
    };
    let color_by = Quantity::from_name(&args.color_by).ok_or_else(|| {
        CliError::input(format!("unknown --color-by quantity '{}'", args.color_by))
    })?;
    let representation = representation(args.output.as_deref())?;
    let t0 = Instant::now();
    let bytes = std::fs::read(&args.mesh).map_err(|e| CliError::io(&args.mesh, e))?;
    let format = mesh_format(&args.mesh, &bytes)?;
    let resources = if format == MeshFormat::Gltf {
        gltf_resources(&args.mesh, &bytes)?
    } else {
        Resources::new()
    };
    // The service's own read-and-analyse step, so that the CLI gives the same results.
    let input = Input {
        body: bytes.into(),
        format,
        resources: resources.into(),
    };
    let curvature_params = CurvatureJobParams {
        quantities,
        quantities_given: args.quantities.is_some(),
        color_by,
        color_range: args.color_range,
        weld: args.weld,
        area: args.area.into(),
    };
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
    match (&output, representation) {
        // Streamed: a million-vertex JSON result is never held in memory whole.
        (Output::Mesh { analysis, .. }, Representation::Json) => write_curvature_json(
            &mut sink,
            analysis,
            &curvature_params.quantities,
            curvature_params.area,
        ),
        _ => {
            let rendered = render(&output, &params, representation)
                .map_err(|p| CliError::input(format!("{}: {}", args.mesh.display(), p.detail)))?;
            sink.write_all(&rendered)
        }
    }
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

/// Reads a mesh file (and, for a `.gltf`, the files it names) as a job input.
fn read_input(path: &Path) -> Result<Input, CliError> {
    let bytes = std::fs::read(path).map_err(|e| CliError::io(path, e))?;
    let format = mesh_format(path, &bytes)?;
    let resources = if format == MeshFormat::Gltf {
        gltf_resources(path, &bytes)?
    } else {
        Resources::new()
    };
    Ok(Input {
        body: bytes.into(),
        format,
        resources: resources.into(),
    })
}

fn field_smooth(args: &FieldSmoothArgs) -> Result<(), CliError> {
    use crate::pipeline::field::FieldFormat;
    use crate::service::http::negotiate::field_smooth_params;
    let bytes = std::fs::read(&args.field).map_err(|e| CliError::io(&args.field, e))?;
    let ext = |p: &Path| {
        p.extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
    };
    let by_ext = |e: Option<String>| match e.as_deref() {
        Some("png") => Some(FieldFormat::Png),
        Some("npy") => Some(FieldFormat::Npy),
        Some("json") => Some(FieldFormat::Json),
        _ => None,
    };
    let format = by_ext(ext(&args.field))
        .or_else(|| FieldFormat::sniff(&bytes))
        .ok_or_else(|| {
            CliError::input(format!(
                "{}: not a .png, .npy or .json field",
                args.field.display()
            ))
        })?;
    let out_format = by_ext(ext(&args.output)).ok_or_else(|| {
        CliError::input(format!(
            "{}: the output extension must be .png, .npy or .json (.{} keeps the input's format)",
            args.output.display(),
            format.name()
        ))
    })?;
    if format == FieldFormat::Json && out_format != FieldFormat::Json {
        return Err(CliError::input(format!(
            "{}: a JSON complex is written as .json, not .{}",
            args.output.display(),
            out_format.name()
        )));
    }
    // The same parsing as the HTTP query, so the CLI and the service agree.
    let mut query = vec![
        (
            "method".to_string(),
            match args.method {
                FieldMethodArg::Isotropic => "isotropic",
                FieldMethodArg::Anisotropic => "anisotropic",
            }
            .to_string(),
        ),
        ("steps".to_string(), args.steps.to_string()),
        (
            "edge_threshold".to_string(),
            args.edge_threshold.to_string(),
        ),
        ("layout".to_string(), args.layout.clone()),
        ("format".to_string(), format.name().to_string()),
    ];
    if let Some(t) = args.time_step {
        query.push(("time_step".to_string(), t.to_string()));
    }
    if let Some(b) = args.value_scale {
        query.push(("value_scale".to_string(), b.to_string()));
    }
    if args.fixed_operator {
        query.push(("rebuild_operator".to_string(), "false".to_string()));
    }
    let mut params = field_smooth_params(&query).map_err(option_error)?;
    params.input.format = format;
    let params = Task::FieldSmooth(params);
    let input = Input {
        body: bytes.into(),
        format: MeshFormat::Json,
        resources: Resources::new().into(),
    };
    let limits = Limits {
        read: args.mesh_limits.read_limits(),
        field: args.field_limits.field_limits(),
    };
    let output = compute_once(&input, &params, &limits, &args.field)?;
    let Output::Field(field) = &output else {
        return Err(CliError::input("a field job gave no field"));
    };
    let rendered = crate::pipeline::field::render_field_as(field, out_format)
        .map_err(|p| CliError::input(format!("{}: {}", args.output.display(), p.detail)))?;
    std::fs::write(&args.output, &rendered).map_err(|e| CliError::io(&args.output, e))
}

/// A bad option, as the server's query parser reports it (its parameters are the flags, `_`
/// for `-`): exit 2 naming the flag.
fn option_error(p: crate::service::problem::Problem) -> CliError {
    match p.extensions.get("parameter").and_then(|v| v.as_str()) {
        Some(name) => CliError::input(format!("--{}: {}", name.replace('_', "-"), p.detail)),
        None => CliError::input(p.detail),
    }
}

/// Runs one job in this process, as a worker would (no cancellation), within `limits`, with
/// failures named after the `source` file.
fn compute_once(
    input: &Input,
    params: &Task,
    limits: &Limits,
    source: &Path,
) -> Result<Output, CliError> {
    run(input, params, limits, &Control::default(), Duration::ZERO).map_err(|f| match f {
        Error::Rejected(r) => CliError::input(format!("{}: {}", source.display(), r.detail)),
        Error::Cancelled => CliError::input("cancelled"),
    })
}

/// The limits of a mesh job: `mesh` for the mesh, the default field limits (unused).
fn mesh_job_limits(mesh: &MeshLimitArgs) -> Limits {
    Limits {
        read: mesh.read_limits(),
        field: FieldLimits::default(),
    }
}

fn smooth(args: &SmoothArgs) -> Result<(), CliError> {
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
    // The HTTP query's parser, so that the CLI accepts exactly what the server does (steps 1
    // to MAX_SMOOTH_STEPS, a positive time step, ...).
    let bool_text = |b: bool| if b { "true" } else { "false" }.to_string();
    let query: Vec<(String, String)> = [
        (
            "method",
            match args.method {
                MethodArg::Implicit => "implicit",
                MethodArg::Anisotropic => "anisotropic",
            }
            .to_string(),
        ),
        ("steps", args.steps.to_string()),
        ("time_step", args.time_step.to_string()),
        ("threshold", args.threshold.to_string()),
        ("min_weight", args.min_weight.to_string()),
        ("mollify", args.mollify.to_string()),
        (
            "mollifier",
            match args.mollifier {
                MollifierArg::Guided => "guided",
                MollifierArg::Linear => "linear",
            }
            .to_string(),
        ),
        ("rebuild_operator", bool_text(!args.fixed_operator)),
        ("preserve_volume", bool_text(!args.no_volume_preservation)),
        ("fix_boundary", bool_text(!args.free_boundary)),
        ("straighten_features", bool_text(args.straighten_features)),
        (
            "solver",
            match args.solver {
                SolverArg::Auto => "auto",
                SolverArg::Direct => "direct",
                SolverArg::Iterative => "iterative",
            }
            .to_string(),
        ),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let mut smooth = smooth_params(&query).map_err(option_error)?;
    smooth.weld = args.weld;
    smooth.input_format = input.format;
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

fn generate(args: &GenerateArgs) -> Result<(), CliError> {
    let mesh = match args.shape {
        Shape::Sphere { levels } => {
            if levels > 11 {
                return Err(CliError::input("at most 11 levels (16.8 million vertices)"));
            }
            shapes::octahedron_sphere(levels)
        }
        Shape::Torus {
            major,
            minor,
            nu,
            nv,
            jitter,
            seed,
        } => {
            if !(major > minor && minor > 0.0 && nu >= 3 && nv >= 3) {
                return Err(CliError::input("need major > minor > 0 and nu, nv >= 3"));
            }
            shapes::torus(major, minor, nu, nv, jitter, seed)
        }
    };
    let write =
        |w: &mut dyn Write| crate::formats::obj::write_obj(&mut io::BufWriter::new(w), &mesh);
    match &args.output {
        Some(path) => {
            let mut file = File::create(path).map_err(|e| CliError::io(path, e))?;
            write(&mut file).map_err(|e| CliError::io(path, e))
        }
        None => write(&mut io::stdout().lock()).map_err(|e| CliError::io(Path::new("<stdout>"), e)),
    }
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    use super::*;
    use crate::service::http::negotiate::MAX_SMOOTH_STEPS;

    /// The `--steps` help of both flows states the server's bound, which the CLI enforces
    /// through the server's own parser.
    #[test]
    fn steps_help_states_the_servers_bound() {
        let mut cli = Cli::command();
        for name in ["smooth", "field-smooth"] {
            let sub = cli.find_subcommand_mut(name).unwrap();
            let steps = sub.get_arguments().find(|a| a.get_id() == "steps").unwrap();
            let help = steps.get_help().unwrap().to_string();
            assert!(
                help.contains(&format!("1 to {MAX_SMOOTH_STEPS}")),
                "{name}: {help}"
            );
        }
    }
}

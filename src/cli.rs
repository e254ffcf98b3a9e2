//! The command-line front end: `beltrami curvature MESH [-o FILE]`, `beltrami generate`, and
//! `beltrami serve` / `beltrami health URL` for the HTTP service.
//!
//! Thin by design: it reads bytes, calls the engine and a writer, and reports errors with the
//! culprit named (file line, face, vertex). Exit status 0 on success, 2 for bad input or usage,
//! 1 for I/O failures.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand, ValueEnum};

use crate::engine::geometry::AreaKind;
use crate::engine::io::obj::{ObjLimits, read_obj};
use crate::engine::mesh::WeldMode;
use crate::engine::{AnalysisParams, TriMesh, analyze_curvature, shapes};
use crate::formats::Quantity;
use crate::formats::json::write_curvature_json;

#[derive(Parser, Debug)]
#[command(
    name = "beltrami",
    version,
    about = "Discrete differential-geometry operators (Meyer et al. 2002)"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Per-vertex curvature of a triangle mesh, written as JSON (api.md field names).
    Curvature(CurvatureArgs),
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

#[derive(clap::Args, Debug)]
pub struct CurvatureArgs {
    /// Input mesh (.obj).
    pub mesh: PathBuf,
    /// Output file (.json); standard output if omitted.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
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
    let result = match cli.command {
        Command::Curvature(args) => curvature(&args),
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

/// Reads a mesh file; the format comes from the extension.
pub fn read_mesh(path: &Path) -> Result<TriMesh, CliError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    let bytes = std::fs::read(path).map_err(|e| CliError::io(path, e))?;
    match ext.as_str() {
        "obj" => {
            let obj = read_obj(&bytes, &ObjLimits::default())
                .map_err(|e| CliError::input(format!("{}: {e}", path.display())))?;
            TriMesh::new(obj.positions, obj.triangles)
                .map_err(|e| CliError::input(format!("{}: {e}", path.display())))
        }
        other => Err(CliError::input(format!(
            "{}: unsupported mesh format '.{other}' (supported: .obj)",
            path.display()
        ))),
    }
}

fn curvature(args: &CurvatureArgs) -> Result<(), CliError> {
    let quantities = match &args.quantities {
        Some(list) => Quantity::parse_list(list).map_err(CliError::input)?,
        None => Quantity::DEFAULT.to_vec(),
    };
    let t0 = Instant::now();
    let mesh = read_mesh(&args.mesh)?;
    let t1 = Instant::now();
    let mut params = AnalysisParams {
        weld: args.weld,
        ..Default::default()
    };
    params.curvature.ring.area = args.area.into();
    params.curvature.principal_directions = quantities.iter().any(|q| q.needs_directions());
    let analysis = analyze_curvature(mesh, &params)
        .map_err(|e| CliError::input(format!("{}: {e}", args.mesh.display())))?;
    let t2 = Instant::now();
    let area = params.curvature.ring.area;
    match &args.output {
        Some(path) => {
            let file = File::create(path).map_err(|e| CliError::io(path, e))?;
            let mut w = BufWriter::with_capacity(1 << 20, file);
            write_curvature_json(&mut w, &analysis, &quantities, area)
                .map_err(|e| CliError::io(path, e))?;
        }
        None => {
            let stdout = io::stdout();
            let mut w = BufWriter::with_capacity(1 << 20, stdout.lock());
            write_curvature_json(&mut w, &analysis, &quantities, area)
                .map_err(|e| CliError::io(Path::new("<stdout>"), e))?;
        }
    }
    let t3 = Instant::now();
    if args.timings {
        eprintln!(
            "read {:.3} s, analyze {:.3} s, write {:.3} s, total {:.3} s ({} vertices, {} faces)",
            (t1 - t0).as_secs_f64(),
            (t2 - t1).as_secs_f64(),
            (t3 - t2).as_secs_f64(),
            (t3 - t0).as_secs_f64(),
            analysis.input_vertex_count(),
            analysis.welded.mesh.face_count(),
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

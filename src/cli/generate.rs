//! `beltrami generate sphere|torus [-o FILE]`: analytic test meshes as OBJ.

use std::fs::File;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use clap::Subcommand;

use super::CliError;
use crate::engine::shapes;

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

/// Runs `beltrami generate`.
pub fn run(args: &GenerateArgs) -> Result<(), CliError> {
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

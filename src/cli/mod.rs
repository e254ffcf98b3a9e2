//! The command line's file subcommands, one file each: [`curvature`], [`smooth`],
//! [`field_smooth`], [`operators`] and [`generate`]. They read files, run the [`crate::pipeline`] in this
//! process (the same read -> compute -> render step the service's workers run, so file results
//! equal HTTP results) and report errors with the culprit named (file line, face, vertex).
//! Exit status 0 on success, 2 for bad input or usage, 1 for I/O failures.
//!
//! The binary (`src/main.rs`) adds `serve` and `health`, which are the service's: the CLI
//! depends on the pipeline and never on the service.

pub mod curvature;
pub mod field_smooth;
pub mod generate;
pub mod operators;
pub mod smooth;

use std::io;
use std::path::Path;
use std::str::FromStr;
use std::time::Duration;

use clap::Subcommand;
use clap::builder::{PossibleValuesParser, TypedValueParser};

pub use self::curvature::CurvatureArgs;
pub use self::field_smooth::FieldSmoothArgs;
pub use self::generate::{GenerateArgs, Shape};
pub use self::operators::OperatorsArgs;
pub use self::smooth::SmoothArgs;
use crate::formats::sniff;
use crate::formats::{FieldLimits, MeshFormat, ReadLimits};
use crate::pipeline::{
    Control, Error, Input, Limits, Output, Rejection, Representation, Resources, Task, run,
};

/// The file subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Per-vertex curvature of a triangle mesh, written as JSON (the result's documented field
    /// names), `.npz` or a GLB plot.
    Curvature(CurvatureArgs),
    /// Smooths a triangle mesh by implicit mean curvature flow or the paper's anisotropic,
    /// feature-preserving flow (section 6.3), as `POST /v1/smooth` does.
    Smooth(SmoothArgs),
    /// Denoises a field (PNG image, `.npy` array or JSON complex in R^n) by Beltrami flow
    /// (section 7.3), as `POST /v1/fields/smooth` does; the output has the input's format.
    FieldSmooth(FieldSmoothArgs),
    /// The cotangent stiffness L or the mass matrix M of a mesh as data (MatrixMarket, scipy
    /// `.npz` or JSON), as `POST /v1/operators` gives it.
    Operators(OperatorsArgs),
    /// Writes a generated analytic mesh (for benchmarks and demos).
    Generate(GenerateArgs),
}

impl Command {
    /// Runs the subcommand.
    pub fn run(&self) -> Result<(), CliError> {
        match self {
            Command::Curvature(args) => curvature::run(args),
            Command::Smooth(args) => smooth::run(args),
            Command::FieldSmooth(args) => field_smooth::run(args),
            Command::Operators(args) => operators::run(args),
            Command::Generate(args) => generate::run(args),
        }
    }
}

/// A flag's value by one of its type's own names (the same `FromStr` as the HTTP query's),
/// with the names listed in `--help`.
pub(crate) fn named<T>(names: &'static [&'static str]) -> impl TypedValueParser<Value = T>
where
    T: FromStr<Err = String> + Clone + Send + Sync + 'static,
{
    PossibleValuesParser::new(names).map(|s| {
        s.parse::<T>()
            .expect("every possible value is one of the type's names")
    })
}

/// The representation an output path asks for by its extension (case-insensitive) among
/// `formats` (extension, representation; the first is also the default without a path or an
/// extension), or the error listing them.
pub(crate) fn output_representation(
    path: Option<&Path>,
    formats: &[(&str, Representation)],
) -> Result<Representation, CliError> {
    let ext = path
        .and_then(|p| p.extension())
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let Some(ext) = ext else {
        return Ok(formats[0].1);
    };
    match formats.iter().find(|(name, _)| *name == ext) {
        Some(&(_, r)) => Ok(r),
        None => {
            let names: Vec<String> = formats.iter().map(|(n, _)| format!(".{n}")).collect();
            Err(CliError::input(format!(
                "unsupported output format '.{ext}' (supported: {})",
                names.join(", ")
            )))
        }
    }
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

/// A failure with its exit status.
pub struct CliError {
    pub message: String,
    pub status: u8,
}

impl CliError {
    pub(crate) fn input(message: impl Into<String>) -> Self {
        Self {
            message: message.into(),
            status: 2,
        }
    }
    pub(crate) fn io(path: &Path, e: io::Error) -> Self {
        Self {
            message: format!("{}: {e}", path.display()),
            status: 1,
        }
    }
}

/// The mesh format of a file: from its extension, else sniffed from its bytes.
pub(crate) fn mesh_format(path: &Path, bytes: &[u8]) -> Result<MeshFormat, CliError> {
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
pub(crate) fn gltf_resources(path: &Path, document: &[u8]) -> Result<Resources, CliError> {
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

/// Reads a mesh file (and, for a `.gltf`, the files it names) as a job input.
pub(crate) fn read_input(path: &Path) -> Result<Input, CliError> {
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
        hold: Default::default(),
    })
}

/// A bad option, as the options' `validate` reports it (its parameters are the flags, `_` for
/// `-`): exit 2 naming the flag.
pub(crate) fn option_error(r: Rejection) -> CliError {
    match r.members.get("parameter").and_then(|v| v.as_str()) {
        Some(name) => CliError::input(format!("--{}: {}", name.replace('_', "-"), r.detail)),
        None => CliError::input(r.detail),
    }
}

/// Runs one job in this process, as a worker would (no cancellation), within `limits`, with
/// failures named after the `source` file.
pub(crate) fn compute_once(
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
pub(crate) fn mesh_job_limits(mesh: &MeshLimitArgs) -> Limits {
    Limits {
        read: mesh.read_limits(),
        field: FieldLimits::default(),
    }
}

#[cfg(test)]
mod tests {
    use clap::Subcommand;

    use super::*;
    use crate::pipeline::smooth::MAX_SMOOTH_STEPS;

    /// The `--steps` help of both flows states the jobs' bound, which the CLI enforces through
    /// the jobs' own `validate`.
    #[test]
    fn steps_help_states_the_servers_bound() {
        let mut cli = Command::augment_subcommands(clap::Command::new("beltrami"));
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

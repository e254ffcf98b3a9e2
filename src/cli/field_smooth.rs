//! `beltrami field-smooth FIELD -o FILE`: Beltrami-flow denoising of a PNG, `.npy` or JSON
//! complex, written in the input's format (or a documented conversion).

use std::path::{Path, PathBuf};

use super::{CliError, FieldLimitArgs, MeshLimitArgs, compute_once, named, option_error};
use crate::engine::nd::{EdgeThreshold, FlowMethod, FlowParams, OperatorUpdate, ValueScale};
use crate::formats::MeshFormat;
use crate::formats::npy::Layout;
use crate::pipeline::field::{FieldFormat, FieldInputParams, FieldSmoothJobParams};
use crate::pipeline::{Input, Limits, Output, Resources, Task};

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
    #[arg(long, value_parser = named::<FlowMethod>(FlowMethod::NAMES), default_value_t = FlowMethod::default())]
    pub method: FlowMethod,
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
    pub layout: Layout,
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

/// Runs `beltrami field-smooth`.
pub fn run(args: &FieldSmoothArgs) -> Result<(), CliError> {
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
    // The job's own typed options and ranges, as the HTTP query fills them.
    let mut flow = FlowParams::for_method(args.method);
    flow.steps = args.steps;
    if let Some(t) = args.time_step {
        flow.time_step = t;
    }
    flow.edge_stopping.threshold = EdgeThreshold::Relative(args.edge_threshold);
    if args.fixed_operator {
        flow.operator = OperatorUpdate::Fixed;
    }
    let mut input = FieldInputParams {
        format,
        layout: args.layout,
        ..FieldInputParams::default()
    };
    if let Some(beta) = args.value_scale {
        input.grid.value_scale = ValueScale::Fixed(beta);
    }
    let params = FieldSmoothJobParams { input, flow };
    params.validate().map_err(option_error)?;
    let params = Task::FieldSmooth(params);
    let input = Input {
        body: bytes.into(),
        format: MeshFormat::Json,
        resources: Resources::new().into(),
        hold: Default::default(),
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

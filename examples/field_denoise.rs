//! Denoises a field stored as `.npy` with the engine's Beltrami flows (section 7.3), for the
//! benchmark script `benches/field_denoise.py`.
//!
//! ```sh
//! cargo run --release --example field_denoise -- IN.npy OUT.npy [options]
//! ```
//!
//! `IN.npy` is float64 (or float32) of shape `(H, W)`, `(H, W, C)`, `(D, H, W)` with `--volume`,
//! or `(D, H, W, C)`. Options (defaults are the engine's):
//! `--method isotropic|anisotropic`, `--time-step T`, `--steps N`, `--range-spacings R`,
//! `--threshold KAPPA`, `--function tukey|perona-malik`, `--indicator auto|gradient|curvature`,
//! `--solver auto|cholesky|cg`, `--operator every-step|fixed`, `--volume`.
//! Prints one JSON line: shape, parameters, wall times (grid, flow, per step) and the report.

use std::time::Instant;

use beltrami::engine::linalg::cg::CgParams;
use beltrami::engine::nd::{
    Complex, EdgeIndicator, EdgeThreshold, FlowMethod, FlowParams, FlowReport, GridComplex,
    GridConnectivity, GridParams, ImageComplex, LinearSolver, NoControl, OperatorUpdate,
    Simplicial, StoppingFunction, ValueScale, VolumeComplex,
};

/// Runs the flow on `grid` (built since `start`): values, report, grid and flow seconds.
fn smooth<const K: usize>(
    grid: GridComplex<K>,
    start: Instant,
    params: &FlowParams,
) -> (Vec<f64>, FlowReport, f64, f64)
where
    Complex<K>: Simplicial<K>,
    GridComplex<K>: GridConnectivity<K>,
{
    let grid_seconds = start.elapsed().as_secs_f64();
    let t = Instant::now();
    let (out, report) = grid.smooth(params, &NoControl).expect("the flow");
    let flow_seconds = t.elapsed().as_secs_f64();
    (out.values(), report, grid_seconds, flow_seconds)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 {
        eprintln!("usage: field_denoise IN.npy OUT.npy [options] (see the source)");
        std::process::exit(2);
    }
    let option = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .map(|i| args[i + 1].as_str())
    };
    let number = |name: &str| option(name).map(|v| v.parse::<f64>().expect("a number"));
    let method = match option("--method").unwrap_or("isotropic") {
        "isotropic" => FlowMethod::Isotropic,
        "anisotropic" => FlowMethod::Anisotropic,
        other => panic!("unknown method {other}"),
    };
    let mut params = FlowParams::for_method(method);
    if let Some(t) = number("--time-step") {
        params.time_step = t;
    }
    if let Some(s) = number("--steps") {
        params.steps = s as usize;
    }
    if let Some(k) = number("--threshold") {
        params.edge_stopping.threshold = EdgeThreshold::Relative(k);
    }
    if let Some(f) = option("--function") {
        params.edge_stopping.function = match f {
            "tukey" => StoppingFunction::Tukey,
            "perona-malik" => StoppingFunction::PeronaMalik,
            other => panic!("unknown function {other}"),
        };
    }
    if let Some(i) = option("--indicator") {
        params.edge_stopping.indicator = match i {
            "auto" => EdgeIndicator::Auto,
            "gradient" => EdgeIndicator::ValueGradient,
            "curvature" => EdgeIndicator::MeanCurvature,
            other => panic!("unknown indicator {other}"),
        };
    }
    if let Some(s) = option("--solver") {
        params.solver = match s {
            "auto" => LinearSolver::Auto,
            "cholesky" => LinearSolver::Cholesky,
            "cg" => LinearSolver::ConjugateGradient(CgParams::default()),
            other => panic!("unknown solver {other}"),
        };
    }
    if let Some(o) = option("--operator") {
        params.operator = match o {
            "every-step" => OperatorUpdate::EveryStep,
            "fixed" => OperatorUpdate::Fixed,
            other => panic!("unknown operator update {other}"),
        };
    }
    let mut grid_params = GridParams::default();
    if let Some(r) = number("--range-spacings") {
        grid_params.value_scale = ValueScale::Range { spacings: r };
    }
    let volume = args.iter().any(|a| a == "--volume");

    let bytes = std::fs::read(&args[0]).expect("read the input");
    let npy = npyz::NpyFile::new(&bytes[..]).expect("an .npy file");
    let shape: Vec<usize> = npy.shape().iter().map(|&s| s as usize).collect();
    let values: Vec<f64> = match npy.dtype() {
        npyz::DType::Plain(t) if t.size_field() == 4 => npy
            .into_vec::<f32>()
            .expect("float32 data")
            .into_iter()
            .map(f64::from)
            .collect(),
        _ => npy.into_vec::<f64>().expect("float64 data"),
    };
    let (spatial, channels) = match (shape.len(), volume) {
        (2, _) => (shape.clone(), 1),
        (3, false) => (shape[..2].to_vec(), shape[2]),
        (3, true) => (shape.clone(), 1),
        (4, _) => (shape[..3].to_vec(), shape[3]),
        _ => panic!("unsupported shape {shape:?}"),
    };

    let start = Instant::now();
    let (smoothed, report, grid_seconds, flow_seconds) = if spatial.len() == 2 {
        let grid = ImageComplex::image(&values, [spatial[0], spatial[1]], channels, &grid_params);
        smooth(grid.expect("a valid image"), start, &params)
    } else {
        let shape = [spatial[0], spatial[1], spatial[2]];
        let grid = VolumeComplex::volume(&values, shape, channels, &grid_params);
        smooth(grid.expect("a valid volume"), start, &params)
    };

    let shape_u64: Vec<u64> = shape.iter().map(|&s| s as u64).collect();
    let mut file = std::io::BufWriter::new(std::fs::File::create(&args[1]).expect("create output"));
    use npyz::WriterBuilder;
    let mut writer = npyz::WriteOptions::new()
        .default_dtype()
        .shape(&shape_u64)
        .writer(&mut file)
        .begin_nd()
        .expect("npy header");
    writer
        .extend(smoothed.iter().copied())
        .expect("write values");
    writer.finish().expect("finish the npy");

    println!(
        "{{\"shape\": {shape:?}, \"method\": \"{:?}\", \"time_step\": {}, \"steps\": {}, \"grid_s\": {grid_seconds:.4}, \"flow_s\": {flow_seconds:.4}, \"per_step_s\": {:.4}, \"solver\": \"{:?}\", \"dt\": {}, \"edge_threshold\": {}, \"cg_iterations\": {:?}, \"threads\": {}}}",
        params.method,
        params.time_step,
        params.steps,
        flow_seconds / params.steps.max(1) as f64,
        report.solver,
        report.time_step,
        report
            .edge_threshold
            .map_or("null".into(), |l| format!("{l}")),
        report.iterations,
        rayon::current_num_threads(),
    );
}

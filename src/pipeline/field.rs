//! Field jobs (section 7): read a PNG, a `.npy` array or a JSON complex in R^n, build the nD
//! engine's complex (grids through [`crate::engine::nd::grid`]), then compute its curvature or
//! run a field flow, and render the result.
//!
//! - Smoothing comes back in the input's format: PNG of the same size, colour type and bit
//!   depth (values rounded and clamped, `tRNS` kept, a palette as RGB(A):
//!   [`crate::formats::png`]); `.npy` of the same shape and dtype; a JSON complex with the
//!   new coordinates (the cells unchanged).
//! - PNG and `.npy` sizes are checked against [`Limits::field`] from the header, JSON
//!   complexes against [`Limits::read`].
//! - Curvature is a JSON document of per-vertex values (vertex = pixel or voxel for grids, in
//!   C order), or `.npz` with every array in the grid's shape (a JSON complex's: `(V,)`, or
//!   `(V, n)` for `mean_curvature_normal`).
//! - The mesh routes take JSON complexes too ([`super::complexes`]) and reuse
//!   [`validate_complex`], [`complex_curvatures`] and [`smooth_complex`].
//! - Progress and cancellation go through [`Control`] into the flow's control (asked before
//!   every step).

use std::io::Cursor;

use serde_json::{Value, json};

use crate::engine::mesh::Topology;
use crate::engine::nd::{
    AnyComplex, Cells, ComplexError, ComplexLimits, FieldError, FlowControl, FlowParams,
    FlowReport, GridConnectivity, GridParams, ImageComplex, Simplicial, SolverUsed,
    SurfaceCurvatures, TetTopology, VolumeComplex, VolumeCurvatures, field_flow,
    surface_curvatures, volume_curvatures,
};
use crate::engine::nd::{EdgeThreshold, ValueScale};
use crate::engine::operators::ring::RingParams;
use crate::engine::status::VertexStatus;
use crate::formats::json::mesh::{JsonComplex, read_json_complex};
use crate::formats::json::{Member, row_column, scalar_column, status_name_column, write_result};
use crate::formats::npy::{Dtype, GridShape, Layout, NpyError, read_npy, write_npy};
use crate::formats::npz::{NpzArray, write_arrays_npz};
use crate::formats::png::{PngError, PngLayout, read_png, write_png};
use crate::formats::{FieldTooLarge, ReadLimits};
use crate::pipeline::{Error, Rejection, RejectionKind};

use crate::pipeline::{Control, Input, Limits, Representation};

/// The field formats read and written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldFormat {
    Png,
    Npy,
    /// A JSON complex: `{"vertices": [[x1, ..., xn], ...], "faces" | "tets": [...]}`.
    Json,
}

impl FieldFormat {
    pub fn media_type(self) -> &'static str {
        match self {
            FieldFormat::Png => "image/png",
            FieldFormat::Npy => "application/x-npy",
            FieldFormat::Json => "application/json",
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            FieldFormat::Png => "png",
            FieldFormat::Npy => "npy",
            FieldFormat::Json => "json",
        }
    }

    /// From a media type (lower case, no parameters).
    pub fn from_media_type(media: &str) -> Option<Self> {
        match media {
            "image/png" => Some(FieldFormat::Png),
            "application/x-npy" | "application/npy" => Some(FieldFormat::Npy),
            "application/json" => Some(FieldFormat::Json),
            _ => None,
        }
    }

    /// From the first bytes.
    pub fn sniff(bytes: &[u8]) -> Option<Self> {
        if bytes.starts_with(b"\x89PNG") {
            Some(FieldFormat::Png)
        } else if bytes.starts_with(b"\x93NUMPY") {
            Some(FieldFormat::Npy)
        } else if bytes.iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'{') {
            Some(FieldFormat::Json)
        } else {
            None
        }
    }
}

/// How a field becomes a complex: shared by both field job kinds.
#[derive(Debug, Clone)]
pub struct FieldInputParams {
    /// The upload's format (set once it is known).
    pub format: FieldFormat,
    /// How a 3-D `.npy` is read.
    pub layout: Layout,
    pub grid: GridParams,
}

impl Default for FieldInputParams {
    fn default() -> Self {
        Self {
            format: FieldFormat::Json,
            layout: Layout::Auto,
            grid: GridParams::default(),
        }
    }
}

/// Options of a field curvature job.
#[derive(Debug, Clone, Default)]
pub struct FieldCurvatureJobParams {
    pub input: FieldInputParams,
    pub ring: RingParams,
}

/// Options of a field smoothing job.
#[derive(Debug, Clone, Default)]
pub struct FieldSmoothJobParams {
    pub input: FieldInputParams,
    pub flow: FlowParams,
}

/// A number out of its range: the rejection names the option and says what it expects.
fn out_of_range(key: &str, value: f64, expected: &str) -> Rejection {
    Rejection::invalid_parameter(key, format!("expected {expected}, got '{value}'"))
}

/// `Ok` if `value` is finite and `ok`, else [`out_of_range`].
fn check(key: &str, value: f64, ok: bool, expected: &str) -> Result<(), Rejection> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(out_of_range(key, value, expected))
    }
}

impl FieldInputParams {
    /// Checks the grid's ranges (the one place, for the query and the flags): `spacing` > 0,
    /// a fixed `value_scale` > 0, a `value_range` > 0 grid spacings.
    pub fn validate(&self) -> Result<(), Rejection> {
        let spacing = self.grid.spacing;
        check("spacing", spacing, spacing > 0.0, "a positive number")?;
        match self.grid.value_scale {
            ValueScale::Fixed(beta) => check(
                "value_scale",
                beta,
                beta > 0.0,
                "auto or a positive number (coordinate units per value unit)",
            ),
            ValueScale::Range { spacings } => check(
                "value_range",
                spacings,
                spacings > 0.0,
                "a positive number of grid spacings",
            ),
        }
    }
}

impl FieldCurvatureJobParams {
    /// Checks the ranges ([`FieldInputParams::validate`]).
    pub fn validate(&self) -> Result<(), Rejection> {
        self.input.validate()
    }
}

impl FieldSmoothJobParams {
    /// Checks the ranges (the one place, for the query and the flags): the input's, `steps`
    /// from 1 to [`MAX_SMOOTH_STEPS`](crate::pipeline::params::MAX_SMOOTH_STEPS), `time_step`
    /// > 0, a relative edge threshold > 0 or an absolute one >= 0.
    pub fn validate(&self) -> Result<(), Rejection> {
        self.input.validate()?;
        crate::pipeline::params::check_steps(self.flow.steps)?;
        let t = self.flow.time_step;
        check(
            "time_step",
            t,
            t > 0.0,
            "a positive number (units of the squared grid spacing or length scale)",
        )?;
        match self.flow.edge_stopping.threshold {
            EdgeThreshold::Relative(k) => check(
                "edge_threshold",
                k,
                k > 0.0,
                "a positive number (multiples of the median cell's edge indicator)",
            ),
            EdgeThreshold::Absolute(l) => check(
                "edge_threshold_absolute",
                l,
                l >= 0.0,
                "a number >= 0 (the edge indicator's units)",
            ),
        }
    }
}

/// Where the field came from: what it takes to write it back.
#[derive(Debug, Clone)]
pub enum FieldSource {
    Png(PngLayout),
    Npy {
        shape: Vec<usize>,
        dtype: Dtype,
        big_endian: bool,
    },
    Json {
        cells: Cells,
    },
}

/// The per-vertex curvature of a field's complex.
#[derive(Debug)]
pub enum FieldCurvatures {
    Surface(SurfaceCurvatures),
    Volume(VolumeCurvatures),
}

/// A grid's description for the results.
#[derive(Debug, Clone)]
pub struct GridInfo {
    pub shape: GridShape,
    pub spacing: f64,
    pub beta: f64,
}

/// A finished field job.
#[derive(Debug)]
pub enum FieldOutput {
    /// Smoothed values (grids: `samples x channels` in the input's units; JSON: the new
    /// coordinates, `#V x dimension`).
    Smoothed {
        source: FieldSource,
        dimension: usize,
        values: Vec<f64>,
        report: FlowReport,
        grid: Option<GridInfo>,
    },
    Curvature {
        source: FieldSource,
        grid: Option<GridInfo>,
        cell_count: usize,
        curvatures: FieldCurvatures,
    },
}

impl FieldOutput {
    pub fn estimated_bytes(&self) -> usize {
        match self {
            FieldOutput::Smoothed { values, source, .. } => {
                values.len() * 8
                    + match source {
                        FieldSource::Json {
                            cells: Cells::Triangles(t),
                        } => t.len() * 12,
                        FieldSource::Json {
                            cells: Cells::Tetrahedra(t),
                        } => t.len() * 16,
                        _ => 0,
                    }
            }
            FieldOutput::Curvature { curvatures, .. } => match curvatures {
                FieldCurvatures::Surface(s) => {
                    s.areas.len() * (8 * 5 + 2) + s.mean_curvature_normals.len() * 8
                }
                FieldCurvatures::Volume(v) => {
                    v.volumes.len() * (8 * 2 + 2) + v.mean_curvature_normals.len() * 8
                }
            },
        }
    }

    pub fn vertex_count(&self) -> usize {
        match self {
            FieldOutput::Smoothed {
                values,
                dimension,
                grid,
                ..
            } => match grid {
                Some(g) => values.len() / g.shape.channels.max(1),
                None => values.len() / (*dimension).max(1),
            },
            FieldOutput::Curvature { curvatures, .. } => match curvatures {
                FieldCurvatures::Surface(s) => s.areas.len(),
                FieldCurvatures::Volume(v) => v.volumes.len(),
            },
        }
    }

    fn source(&self) -> &FieldSource {
        match self {
            FieldOutput::Smoothed { source, .. } | FieldOutput::Curvature { source, .. } => source,
        }
    }
}

/// 413 `limit-exceeded` naming the limit (`limit_name`, its value `limit`) and the field's size
/// (`count` samples or values, `shape`, `channels`).
fn too_large_problem(e: &FieldTooLarge) -> Rejection {
    Rejection::new(
        RejectionKind::TooLarge,
        "limit-exceeded",
        "Limit exceeded",
        e.to_string(),
    )
    .with("limit", e.limit)
    .with("limit_name", e.which.name())
    .with("count", e.count)
    .with("shape", &e.shape)
    .with("channels", e.channels)
}

fn png_problem(e: PngError) -> Rejection {
    let detail = e.to_string();
    match e {
        PngError::TooLarge(e) => too_large_problem(&e),
        PngError::Write(_) => Rejection::internal(detail),
        PngError::NotPng | PngError::Truncated(_) | PngError::Invalid(_) => Rejection::new(
            RejectionKind::Invalid,
            "invalid-field",
            "Invalid field",
            detail,
        ),
    }
    .with("format", "png")
}

fn npy_problem(e: NpyError) -> Rejection {
    let detail = e.to_string();
    let unprocessable = RejectionKind::Unprocessable;
    match e {
        NpyError::TooLarge(e) => too_large_problem(&e),
        NpyError::NonFinite { index, .. } => Rejection::new(
            unprocessable,
            "non-finite-value",
            "Non-finite value",
            detail,
        )
        .with("index", index),
        NpyError::Dtype(dtype) => Rejection::new(
            unprocessable,
            "unsupported-dtype",
            "Unsupported dtype",
            detail,
        )
        .with("dtype", dtype),
        NpyError::Shape { shape, .. } => Rejection::new(
            unprocessable,
            "unsupported-shape",
            "Unsupported shape",
            detail,
        )
        .with("shape", shape),
        NpyError::FortranOrder => Rejection::new(
            unprocessable,
            "unsupported-feature",
            "Unsupported feature",
            detail,
        ),
        NpyError::Header(_) | NpyError::Truncated { .. } => Rejection::new(
            RejectionKind::Invalid,
            "invalid-field",
            "Invalid field",
            detail,
        ),
        NpyError::Write(_) => Rejection::internal(detail),
    }
    .with("format", "npy")
}

fn complex_problem(e: ComplexError) -> Rejection {
    let detail = e.to_string();
    let unprocessable = RejectionKind::Unprocessable;
    match e {
        ComplexError::TooLarge { limit, .. } => Rejection::new(
            RejectionKind::TooLarge,
            "limit-exceeded",
            "Limit exceeded",
            detail,
        )
        .with("limit", limit),
        ComplexError::NonFiniteCoordinate { vertex, .. } => Rejection::new(
            unprocessable,
            "non-finite-coordinate",
            "Non-finite coordinate",
            detail,
        )
        .with("vertex", vertex),
        ComplexError::NonFiniteValue { index, .. } => Rejection::new(
            unprocessable,
            "non-finite-value",
            "Non-finite value",
            detail,
        )
        .with("index", index),
        ComplexError::IndexOutOfRange { cell, index, .. } => Rejection::new(
            unprocessable,
            "index-out-of-range",
            "Vertex index out of range",
            detail,
        )
        .with("cell", cell)
        .with("index", index),
        ComplexError::RepeatedVertex { cell, vertex } => Rejection::new(
            unprocessable,
            "repeated-vertex",
            "Cell repeats a vertex",
            detail,
        )
        .with("cell", cell)
        .with("vertex", vertex),
        ComplexError::Empty { .. } => {
            Rejection::new(unprocessable, "empty-mesh", "Empty mesh", detail)
        }
        ComplexError::Parameter(p) => Rejection::invalid_parameter(p.name, detail),
        ComplexError::Dimension { .. }
        | ComplexError::CoordinateCount { .. }
        | ComplexError::GridShape { .. }
        | ComplexError::GridTooSmall { .. } => Rejection::new(
            unprocessable,
            "unsupported-shape",
            "Unsupported shape",
            detail,
        ),
    }
}

fn field_failure(e: FieldError) -> Error {
    match e {
        FieldError::Cancelled { .. } => Error::Cancelled,
        FieldError::Parameter(p) => {
            Error::Rejected(Rejection::invalid_parameter(p.name, p.to_string()))
        }
        e @ FieldError::Solve { step, .. } => Error::Rejected(
            Rejection::new(
                RejectionKind::Unprocessable,
                "solver-failed",
                "Solver failed",
                format!("{e}; try a smaller time_step or more steps"),
            )
            .with("step", step),
        ),
    }
}

/// Flow progress mapped into the job's `[0.1, 1]`, and cancellation.
struct Progress<'a>(&'a Control);

impl FlowControl for Progress<'_> {
    fn proceed(&self, done: usize, total: usize) -> bool {
        self.0
            .set_progress(0.1 + 0.9 * done as f64 / total.max(1) as f64);
        !self.0.cancelled()
    }
}

/// A decoded upload.
enum Decoded {
    Grid {
        source: FieldSource,
        shape: GridShape,
        values: Vec<f64>,
    },
    Complex {
        complex: AnyComplex,
        cells: Cells,
    },
}

fn decode(input: &Input, params: &FieldInputParams, limits: &Limits) -> Result<Decoded, Rejection> {
    match params.format {
        FieldFormat::Png => {
            let field = read_png(&input.body, &limits.field).map_err(png_problem)?;
            let l = field.layout;
            Ok(Decoded::Grid {
                source: FieldSource::Png(l),
                shape: GridShape {
                    spatial: vec![l.height, l.width],
                    channels: l.channels,
                },
                values: field.values,
            })
        }
        FieldFormat::Npy => {
            let field = read_npy(&input.body, params.layout, &limits.field).map_err(npy_problem)?;
            Ok(Decoded::Grid {
                source: FieldSource::Npy {
                    shape: field.shape,
                    dtype: field.dtype,
                    big_endian: field.big_endian,
                },
                shape: field.grid,
                values: field.values,
            })
        }
        FieldFormat::Json => {
            let c = read_json_complex(&input.body, &limits.read)
                .map_err(|e| Rejection::from_read_error(&e))?;
            let (complex, cells) = validate_complex(c, &limits.read)?;
            Ok(Decoded::Complex { complex, cells })
        }
    }
}

/// Validates a JSON complex against `limits` (tetrahedra count against `max_triangles`) as the
/// engine's complex, keeping a copy of its cells for writing a smoothed result back.
pub(crate) fn validate_complex(
    c: JsonComplex,
    limits: &ReadLimits,
) -> Result<(AnyComplex, Cells), Rejection> {
    let cells = c.cells.clone();
    Ok((complex_of_json(c, limits)?, cells))
}

/// [`validate_complex`] without the copy of the cells.
pub(crate) fn complex_of_json(
    c: JsonComplex,
    limits: &ReadLimits,
) -> Result<AnyComplex, Rejection> {
    let complex_limits = ComplexLimits {
        max_vertices: limits.max_vertices,
        max_cells: limits.max_triangles,
        ..ComplexLimits::default()
    };
    AnyComplex::new(c.dimension, c.coordinates, c.cells, &complex_limits).map_err(complex_problem)
}

/// A grid as a complex.
enum Grid {
    Image(ImageComplex),
    Volume(VolumeComplex),
}

fn build_grid(shape: &GridShape, values: &[f64], params: &GridParams) -> Result<Grid, Rejection> {
    match shape.spatial.as_slice() {
        [h, w] => ImageComplex::image(values, [*h, *w], shape.channels, params)
            .map(Grid::Image)
            .map_err(complex_problem),
        [d, h, w] => VolumeComplex::volume(values, [*d, *h, *w], shape.channels, params)
            .map(Grid::Volume)
            .map_err(complex_problem),
        _ => Err(Rejection::internal(
            "a grid of neither 2 nor 3 spatial axes",
        )),
    }
}

/// Reads and smooths a field.
pub fn compute_field_smooth(
    input: &Input,
    params: &FieldSmoothJobParams,
    limits: &Limits,
    control: &Control,
) -> Result<FieldOutput, Error> {
    let decoded = decode(input, &params.input, limits)?;
    control.set_progress(0.1);
    control.check()?;
    let progress = Progress(control);
    match decoded {
        Decoded::Grid {
            source,
            shape,
            values,
        } => {
            let grid = build_grid(&shape, &values, &params.input.grid)?;
            drop(values);
            let (values, report, spacing, beta) = match grid {
                Grid::Image(g) => {
                    let (out, report) = g.smooth(&params.flow, &progress).map_err(field_failure)?;
                    (out.values(), report, out.spacing(), out.beta())
                }
                Grid::Volume(g) => {
                    let (out, report) = g.smooth(&params.flow, &progress).map_err(field_failure)?;
                    (out.values(), report, out.spacing(), out.beta())
                }
            };
            Ok(FieldOutput::Smoothed {
                source,
                dimension: shape.spatial.len() + shape.channels,
                values,
                report,
                grid: Some(GridInfo {
                    shape,
                    spacing,
                    beta,
                }),
            })
        }
        Decoded::Complex { complex, cells } => {
            smooth_complex(&complex, cells, &params.flow, control)
        }
    }
}

/// Runs the field flow `flow` on a complex (a JSON complex; `cells` are its cells as read, to
/// write the result back), progress in the job's `[0.1, 1]`.
pub(crate) fn smooth_complex(
    complex: &AnyComplex,
    cells: Cells,
    flow: &FlowParams,
    control: &Control,
) -> Result<FieldOutput, Error> {
    let progress = Progress(control);
    let (dimension, values, report) = match complex {
        AnyComplex::Triangles(c) => {
            let out = field_flow(c, flow, &progress).map_err(field_failure)?;
            (c.dimension(), out.complex.into_parts().1, out.report)
        }
        AnyComplex::Tetrahedra(c) => {
            let out = field_flow(c, flow, &progress).map_err(field_failure)?;
            (c.dimension(), out.complex.into_parts().1, out.report)
        }
    };
    Ok(FieldOutput::Smoothed {
        source: FieldSource::Json { cells },
        dimension,
        values,
        report,
        grid: None,
    })
}

/// Reads a field and computes its per-vertex curvature.
pub fn compute_field_curvature(
    input: &Input,
    params: &FieldCurvatureJobParams,
    limits: &Limits,
    control: &Control,
) -> Result<FieldOutput, Error> {
    let decoded = decode(input, &params.input, limits)?;
    control.set_progress(0.3);
    control.check()?;
    let mut grid_topology = None;
    let (source, grid, complex) = match decoded {
        Decoded::Grid {
            source,
            shape,
            values,
        } => {
            let g = build_grid(&shape, &values, &params.input.grid)?;
            let (spacing, beta, complex) = match g {
                Grid::Image(g) => (
                    g.spacing(),
                    g.beta(),
                    AnyComplex::Triangles(g.into_complex()),
                ),
                Grid::Volume(g) => {
                    grid_topology = Some(g.topology());
                    (
                        g.spacing(),
                        g.beta(),
                        AnyComplex::Tetrahedra(g.into_complex()),
                    )
                }
            };
            (
                source,
                Some(GridInfo {
                    shape,
                    spacing,
                    beta,
                }),
                complex,
            )
        }
        Decoded::Complex { complex, cells } => (FieldSource::Json { cells }, None, complex),
    };
    let (curvatures, _) = complex_curvatures(&complex, grid_topology, &params.ring);
    let cell_count = match &complex {
        AnyComplex::Triangles(c) => c.cell_count(),
        AnyComplex::Tetrahedra(c) => c.cell_count(),
    };
    control.set_progress(1.0);
    Ok(FieldOutput::Curvature {
        source,
        grid,
        cell_count,
        curvatures,
    })
}

/// A complex's connectivity, kept by callers that also want its counts.
pub(crate) enum Connectivity {
    Triangles(Topology),
    Tetrahedra(TetTopology),
}

/// The per-vertex curvature of `complex` (section 7.1 for triangles, 7.2 for tetrahedra) and
/// the connectivity it was computed on (`tet_topology` where the caller has it: a volume
/// grid's).
pub(crate) fn complex_curvatures(
    complex: &AnyComplex,
    tet_topology: Option<TetTopology>,
    ring: &RingParams,
) -> (FieldCurvatures, Connectivity) {
    match complex {
        AnyComplex::Triangles(c) => {
            let topology = c.topology();
            let curvatures = surface_curvatures(c, &topology, ring);
            (
                FieldCurvatures::Surface(curvatures),
                Connectivity::Triangles(topology),
            )
        }
        AnyComplex::Tetrahedra(c) => {
            let topology = tet_topology.unwrap_or_else(|| c.topology());
            let curvatures = volume_curvatures(c, &topology, ring);
            (
                FieldCurvatures::Volume(curvatures),
                Connectivity::Tetrahedra(topology),
            )
        }
    }
}

/// What a field result can be rendered as.
pub fn field_representations(params_smooth: bool, format: FieldFormat) -> Vec<Representation> {
    if params_smooth {
        vec![match format {
            FieldFormat::Png => Representation::Png,
            FieldFormat::Npy => Representation::Npy,
            FieldFormat::Json => Representation::Json,
        }]
    } else {
        vec![Representation::Json, Representation::Npz]
    }
}

/// The 406 answer of a field job.
pub fn field_not_acceptable(smooth: bool, format: FieldFormat) -> Rejection {
    let offered: Vec<&str> = field_representations(smooth, format)
        .into_iter()
        .map(Representation::media_type)
        .collect();
    Rejection::new(
        RejectionKind::NotAcceptable,
        "not-acceptable",
        "Not acceptable",
        format!("this field result is available as {}", offered.join(", ")),
    )
    .with("offered", offered)
}

fn report_json(r: &FlowReport) -> Value {
    json!({
        "steps": r.steps,
        "length_scale": r.length_scale,
        "time_step": r.time_step,
        "edge_threshold": r.edge_threshold,
        "solver": match r.solver {
            SolverUsed::Cholesky => "cholesky",
            SolverUsed::ConjugateGradient => "conjugate_gradient",
        },
        "iterations": r.iterations,
    })
}

fn grid_json(g: &Option<GridInfo>) -> Value {
    match g {
        Some(g) => json!({
            "shape": g.shape.spatial,
            "channels": g.shape.channels,
            "spacing": g.spacing,
            "value_scale": g.beta,
        }),
        None => Value::Null,
    }
}

fn count_status(status: &[VertexStatus]) -> Value {
    let mut counts = serde_json::Map::new();
    for s in status {
        let name = s.primary_name();
        let c = counts.get(name).and_then(Value::as_u64).unwrap_or(0);
        counts.insert(name.to_string(), json!(c + 1));
    }
    Value::Object(counts)
}

/// The JSON members of a field's curvature (`/v1/fields/curvature`), sorted by key (the
/// result's order since it was first written through a sorted map).
pub(crate) fn curvature_members<'a>(
    grid: &Option<GridInfo>,
    cell_count: usize,
    curvatures: &'a FieldCurvatures,
) -> Vec<(&'static str, Member<'a>)> {
    let common = |manifold: usize, dimension: usize, vertices: usize, status: &[VertexStatus]| {
        vec![
            ("manifold_dimension", Member::Value(json!(manifold))),
            ("dimension", Member::Value(json!(dimension))),
            ("vertex_count", Member::Value(json!(vertices))),
            ("cell_count", Member::Value(json!(cell_count))),
            ("grid", Member::Value(grid_json(grid))),
            ("status_counts", Member::Value(count_status(status))),
        ]
    };
    let mut members = match curvatures {
        FieldCurvatures::Surface(s) => {
            let mut m = common(2, s.dimension, s.areas.len(), &s.status);
            m.extend([
                (
                    "mean_curvature_norm",
                    scalar_column(&s.mean_curvature_norms),
                ),
                (
                    "mean_curvature_normal",
                    row_column(&s.mean_curvature_normals, s.dimension),
                ),
                ("gaussian_curvature", scalar_column(&s.gaussian_curvatures)),
                ("angle_defect", scalar_column(&s.angle_defects)),
                ("area", scalar_column(&s.areas)),
                ("vertex_status", status_name_column(&s.status)),
            ]);
            m
        }
        FieldCurvatures::Volume(v) => {
            let mut m = common(3, v.dimension, v.volumes.len(), &v.status);
            m.extend([
                (
                    "mean_curvature_norm",
                    scalar_column(&v.mean_curvature_norms),
                ),
                (
                    "mean_curvature_normal",
                    row_column(&v.mean_curvature_normals, v.dimension),
                ),
                ("volume", scalar_column(&v.volumes)),
                ("vertex_status", status_name_column(&v.status)),
            ]);
            m
        }
    };
    members.sort_by_key(|(key, _)| *key);
    members
}

/// The `.npz` of a field's curvature: one float64 array per quantity with a leading shape of
/// `spatial` (a grid's shape, or `[V]` for a complex), `mean_curvature_normal` with a last
/// axis of n, NaN where undefined, and `vertex_flags` (uint16 status bits).
fn curvature_npz(spatial: &[usize], curvatures: &FieldCurvatures) -> Result<Vec<u8>, Rejection> {
    let with = |extra: Option<usize>| {
        let mut s = spatial.to_vec();
        s.extend(extra);
        s
    };
    let mut entries: Vec<(&str, Vec<usize>, &[f64])> = Vec::new();
    let status = match curvatures {
        FieldCurvatures::Surface(s) => {
            entries.push(("mean_curvature_norm", with(None), &s.mean_curvature_norms));
            entries.push((
                "mean_curvature_normal",
                with(Some(s.dimension)),
                &s.mean_curvature_normals,
            ));
            entries.push(("gaussian_curvature", with(None), &s.gaussian_curvatures));
            entries.push(("angle_defect", with(None), &s.angle_defects));
            entries.push(("area", with(None), &s.areas));
            &s.status
        }
        FieldCurvatures::Volume(v) => {
            entries.push(("mean_curvature_norm", with(None), &v.mean_curvature_norms));
            entries.push((
                "mean_curvature_normal",
                with(Some(v.dimension)),
                &v.mean_curvature_normals,
            ));
            entries.push(("volume", with(None), &v.volumes));
            &v.status
        }
    };
    let shapes: Vec<(&str, Vec<usize>, &[f64])> = entries;
    let mut arrays: Vec<(&str, NpzArray)> = shapes
        .iter()
        .map(|(name, shape, values)| (*name, NpzArray::F64 { shape, values }))
        .collect();
    arrays.push(("vertex_flags", NpzArray::Flags(status)));
    let mut out = Cursor::new(Vec::new());
    write_arrays_npz(&mut out, &arrays)
        .map_err(|e| Rejection::internal(format!("writing the result: {e}")))?;
    Ok(out.into_inner())
}

fn complex_json(dimension: usize, coordinates: &[f64], cells: &Cells) -> Vec<u8> {
    let vertices: Vec<&[f64]> = coordinates.chunks_exact(dimension.max(1)).collect();
    let body = match cells {
        Cells::Triangles(t) => json!({ "vertices": vertices, "faces": t }),
        Cells::Tetrahedra(t) => json!({ "vertices": vertices, "tets": t }),
    };
    let mut out = serde_json::to_vec(&body).unwrap_or_default();
    out.push(b'\n');
    out
}

/// Renders a field result as `representation`.
pub fn render_field(
    output: &FieldOutput,
    representation: Representation,
) -> Result<Vec<u8>, Rejection> {
    let smooth = matches!(output, FieldOutput::Smoothed { .. });
    let format = match output.source() {
        FieldSource::Png(_) => FieldFormat::Png,
        FieldSource::Npy { .. } => FieldFormat::Npy,
        FieldSource::Json { .. } => FieldFormat::Json,
    };
    if !field_representations(smooth, format).contains(&representation) {
        return Err(field_not_acceptable(smooth, format));
    }
    match output {
        FieldOutput::Smoothed {
            source,
            dimension,
            values,
            ..
        } => match source {
            FieldSource::Png(layout) => write_png(layout, values).map_err(png_problem),
            FieldSource::Npy {
                shape,
                dtype,
                big_endian,
            } => write_npy(shape, *dtype, *big_endian, values).map_err(npy_problem),
            FieldSource::Json { cells } => Ok(complex_json(*dimension, values, cells)),
        },
        FieldOutput::Curvature {
            grid,
            cell_count,
            curvatures,
            ..
        } => match (representation, grid) {
            (Representation::Npz, Some(g)) => curvature_npz(&g.shape.spatial, curvatures),
            (Representation::Npz, None) => curvature_npz(&[output.vertex_count()], curvatures),
            _ => {
                let mut out = Vec::new();
                write_result(&mut out, &curvature_members(grid, *cell_count, curvatures))
                    .map_err(|e| Rejection::internal(format!("writing the result: {e}")))?;
                Ok(out)
            }
        },
    }
}

/// A smoothed grid written in the other grid format (`beltrami field-smooth -o` with another
/// extension): a PNG's field as a float64 `.npy` of shape `(H, W)` or `(H, W, C)` (in the
/// PNG's sample units, unrounded); a `.npy` image of `uint8`, `uint16` or `bool` with 1 to 4
/// channels as an 8-bit, 16-bit or 1-bit PNG (grey, grey + alpha, RGB, RGBA). Anything else
/// (a JSON complex, a volume, another dtype, more channels) is a clear `unsupported-conversion`
/// problem; the same format is [`render_field`]'s.
pub fn render_field_as(output: &FieldOutput, format: FieldFormat) -> Result<Vec<u8>, Rejection> {
    let refuse = |why: String| {
        Rejection::new(
            RejectionKind::Unprocessable,
            "unsupported-conversion",
            "Unsupported conversion",
            why,
        )
        .with("format", format.name())
    };
    let FieldOutput::Smoothed {
        source,
        values,
        grid: Some(grid),
        ..
    } = output
    else {
        return Err(refuse(format!(
            "only a smoothed PNG or .npy grid converts; this result is written as .{}",
            match output.source() {
                FieldSource::Png(_) => "png",
                FieldSource::Npy { .. } => "npy",
                FieldSource::Json { .. } => "json",
            }
        )));
    };
    let channels = grid.shape.channels;
    match (source, format) {
        (FieldSource::Png(_), FieldFormat::Png)
        | (FieldSource::Npy { .. }, FieldFormat::Npy)
        | (FieldSource::Json { .. }, FieldFormat::Json) => {
            render_field(output, field_representations(true, format)[0])
        }
        (FieldSource::Png(_), FieldFormat::Npy) => {
            let mut shape = grid.shape.spatial.clone();
            if channels > 1 {
                shape.push(channels);
            }
            write_npy(&shape, Dtype::F8, false, values).map_err(npy_problem)
        }
        (FieldSource::Npy { dtype, .. }, FieldFormat::Png) => {
            let depth = match dtype {
                Dtype::U1 => 8,
                Dtype::U2 => 16,
                Dtype::Bool => 1,
                other => {
                    return Err(refuse(format!(
                        "a .npy of {} has no PNG bit depth (uint8, uint16 or bool do); write .npy",
                        other.name()
                    )));
                }
            };
            match grid.shape.spatial.as_slice() {
                [h, w] if (1..=4).contains(&channels) => {
                    write_png(&PngLayout::new(*h, *w, channels, depth), values).map_err(png_problem)
                }
                spatial => Err(refuse(format!(
                    "a grid of shape {spatial:?} with {channels} channel(s) is no PNG (an image of 1 to 4 channels is); write .npy"
                ))),
            }
        }
        (_, to) => Err(refuse(format!(
            "a grid is written as .png or .npy, not .{}",
            to.name()
        ))),
    }
}

/// The smoothing report as JSON (for headers and logs).
pub fn flow_report(output: &FieldOutput) -> Option<Value> {
    match output {
        FieldOutput::Smoothed { report, grid, .. } => {
            let mut r = report_json(report);
            if let Some(g) = grid {
                r["grid"] = grid_json(&Some(g.clone()));
            }
            Some(r)
        }
        FieldOutput::Curvature { .. } => None,
    }
}

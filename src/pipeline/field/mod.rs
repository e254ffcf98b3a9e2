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
//! - The mesh routes take JSON complexes too ([`super::complex`]) and reuse
//!   [`validate_complex`], [`complex_curvatures`] and [`smooth_complex`].
//! - Progress and cancellation go through [`Control`] into the flow's control (asked before
//!   every step).

use crate::engine::mesh::Topology;
use crate::engine::nd::{
    AnyComplex, Cells, ComplexLimits, FlowControl, FlowParams, FlowReport, GridConnectivity,
    GridParams, ImageComplex, Simplicial, SurfaceCurvatures, TetTopology, VolumeComplex,
    VolumeCurvatures, field_flow, surface_curvatures, volume_curvatures,
};
use crate::engine::nd::{EdgeThreshold, ValueScale};
use crate::engine::operators::ring::RingParams;
use crate::engine::status::VertexStatus;
use crate::formats::ReadLimits;
use crate::formats::json::mesh::{JsonComplex, read_json_complex};
use crate::formats::npy::{Dtype, GridShape, Layout, read_npy};
use crate::formats::png::{PngLayout, read_png};
use crate::pipeline::{Error, Rejection};

use crate::pipeline::{Control, Input, Limits};

mod rejections;
mod render;

use self::rejections::*;
pub use self::render::*;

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

/// A field curvature's per-vertex arrays, borrowed: the ones both kinds of complex have and
/// the kind's own scalars.
pub(crate) struct CurvatureColumns<'a> {
    /// 2 for a surface, 3 for a 3-manifold of tetrahedra.
    pub manifold_dimension: usize,
    /// The ambient dimension `n`: the row length of `mean_curvature_normals`.
    pub dimension: usize,
    pub status: &'a [VertexStatus],
    /// `|K_i|`, one per vertex.
    pub mean_curvature_norms: &'a [f64],
    /// `K_i`, `#V x n` row-major.
    pub mean_curvature_normals: &'a [f64],
    /// The kind's own per-vertex scalars by result name, in the results' order: a surface's
    /// `gaussian_curvature`, `angle_defect` and `area`, a 3-manifold's `volume`.
    pub own_scalars: Vec<(&'static str, &'a [f64])>,
}

impl FieldCurvatures {
    /// The arrays, whichever the kind.
    pub(crate) fn columns(&self) -> CurvatureColumns<'_> {
        match self {
            FieldCurvatures::Surface(s) => CurvatureColumns {
                manifold_dimension: 2,
                dimension: s.dimension,
                status: &s.status,
                mean_curvature_norms: &s.mean_curvature_norms,
                mean_curvature_normals: &s.mean_curvature_normals,
                own_scalars: vec![
                    ("gaussian_curvature", &s.gaussian_curvatures),
                    ("angle_defect", &s.angle_defects),
                    ("area", &s.areas),
                ],
            },
            FieldCurvatures::Volume(v) => CurvatureColumns {
                manifold_dimension: 3,
                dimension: v.dimension,
                status: &v.status,
                mean_curvature_norms: &v.mean_curvature_norms,
                mean_curvature_normals: &v.mean_curvature_normals,
                own_scalars: vec![("volume", &v.volumes)],
            },
        }
    }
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

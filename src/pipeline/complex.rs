//! JSON complexes on the mesh routes: a JSON mesh body of `POST /v1/curvature` or
//! `POST /v1/smooth` whose `vertices` rows have a length n != 3 (a 2-manifold in R^n), or
//! that has `tets` instead of `faces` (a 3-manifold in R^n, n >= 3), is computed by the nD
//! engine ([`crate::engine::nd`], section 7) through the field jobs' own code
//! ([`super::field`]), and answered in the mesh routes' terms. Triangles in R^3 keep the
//! mesh path. The body is parsed once ([`crate::formats::json::mesh::read_json_complex`]).
//!
//! **Curvature** (JSON, or `.npz` with one array per field: `(V,)`, or `(V, n)` for vectors;
//! GLB cannot hold points in R^n or tetrahedra, so it is a 406): the document
//! `/v1/fields/curvature` gives for the complex (`manifold_dimension`, `dimension` n,
//! `vertex_count`, `cell_count`, `grid: null`, `status_counts`, `mean_curvature_norm` |K|,
//! `mean_curvature_normal` K in R^n, `gaussian_curvature` and `angle_defect` (triangles),
//! `area` or `volume`, `vertex_status`), plus the mesh result's names where R^n defines them:
//! - `face_count`: the triangles; for tetrahedra the distinct triangles of the tetrahedra
//!   (`cell_count` is the number of tetrahedra);
//! - `mean_curvature`: the length of the mean curvature vector, |K| / 2 on triangles and
//!   |K| / 3 on tetrahedra (the mean of the manifold's principal curvatures), 1 / length. It is
//!   unsigned: in R^n, n != 3, the normal space of a surface has no orientation;
//! - `mixed_area`: the vertex area of `?area=`'s kind (triangles);
//! - `integrated_mean_curvature` (`mean_curvature` times the vertex area or volume),
//!   `integrated_mean_curvature_normal` (K times it, `(L x)_i`), `vertex_flags`, on request;
//! - `quantities` (the per-vertex arrays present) and a `summary` with the 3D summary's names
//!   ([`complex_summary_json`]).
//!
//! `normals`, `k1`, `k2` and the principal directions are undefined in R^n (they need the unit
//! normal of a surface in R^3), and so are `gaussian_curvature`, `angle_defect` and
//! `mixed_area` on tetrahedra: absent from the default result, a 422 `undefined-quantity`
//! naming the quantity and the dimension when `?quantities=` asks for one. With
//! `?quantities=` only the named arrays come back (and `vertex_status`), so the field route's
//! own `mean_curvature_norm`, `area` and `volume` are then left out. `?area=` is the field
//! route's area kind (tetrahedra always take barycentric volumes); complexes are not welded
//! (every row is its own vertex), so `?weld=` may only be `exact` (the default) or `none`;
//! `?color_by=`, `?color_range=`, `?colormap=` and `?plot_material=` only concern GLB.
//!
//! **Smoothing**: `method=implicit` (the default) is the isotropic nD flow
//! ([`crate::engine::nd::field_flow`]: backward Euler of the mean curvature flow,
//! `(M + dt L) x' = M x`, which is what the implicit method is in R^3), every coordinate moving,
//! with `steps` and `time_step` as in R^3: `dt = time_step * h^2` with `h` the input's mean
//! edge length (over the cells' edges, as for meshes). `rebuild_operator` and `solver`
//! (`auto`: Cholesky up to 20,000 vertices, conjugate gradients above; `direct`; `iterative`)
//! map to the flow's options. The nD flow keeps no enclosed volume and holds no boundary, so
//! `preserve_volume` and `fix_boundary` are ignored at their defaults (`true`) and accepted
//! as `false`; the anisotropic flow's `threshold`, `min_weight`, `mollify`, `mollifier`,
//! `estimator` and `straighten_features` are ignored at their defaults. Any of them set to a value the nD
//! flow cannot honour, and `method=anisotropic` (the feature-preserving flow of section 6.3
//! needs `k1`, `k2` of a surface in R^3), are a 422 `unsupported-parameter` naming the
//! parameter; the anisotropic one points to `/v1/fields/smooth?method=anisotropic` (the
//! section 7 edge-stopping flow). The result is the JSON complex with the new coordinates
//! (rows of length n, the same `faces` or `tets`); any other representation is a 406.

use std::borrow::Cow;
use std::io::Cursor;

use serde_json::{Map, Value, json};

use crate::engine::geometry::AreaKind;
use crate::engine::mesh::{TopologyCounts, WeldMode};
use crate::engine::nd::{
    AnyComplex, ComplexSummary, FlowMethod, FlowParams, LinearSolver, OperatorUpdate,
    TetTopologyCounts, surface_summary, volume_summary,
};
use crate::engine::operators::ring::RingParams;
use crate::engine::smoothing::{MeshSolver, SmoothMethod, WeightParams};
use crate::engine::status::VertexStatus;
use crate::formats::Quantity;
use crate::formats::ReadLimits;
use crate::formats::json::mesh::{Cells, JsonComplex};
use crate::formats::json::{
    Member, push_number, push_row, status_bits_column, status_counts_json, status_name_column,
    write_result,
};
use crate::formats::npz::{NpzArray, write_arrays_npz};
use crate::pipeline::error::ProblemType;
use crate::pipeline::{Error, Rejection, RejectionKind};

use crate::pipeline::field::{
    Connectivity, FieldCurvatures, FieldOutput, complex_curvatures, complex_of_json,
    curvature_members, render_field, smooth_complex, validate_complex,
};
use crate::pipeline::smooth::SmoothJobParams;
use crate::pipeline::{Control, CurvatureJobParams, Representation};

/// Where the section 7 edge-stopping flow is, for the anisotropic method's 422.
pub const ANISOTROPIC_ALTERNATIVE: &str = "/v1/fields/smooth?method=anisotropic";

/// The media types a complex's curvature is offered as (the mesh routes' 406 lists them).
pub const CURVATURE_MEDIA_TYPES: [&str; 2] = ["application/json", "application/x-npz"];

/// The media type a smoothed complex is offered as.
pub const SMOOTH_MEDIA_TYPES: [&str; 1] = ["application/json"];

/// The counts of a complex's connectivity.
#[derive(Debug, Clone, Copy)]
pub enum ComplexCounts {
    Triangles(TopologyCounts),
    Tetrahedra(TetTopologyCounts),
}

/// The curvature of a JSON complex, as `POST /v1/curvature` keeps it.
#[derive(Debug)]
pub struct ComplexCurvature {
    /// Tetrahedra count as the field route's `cell_count`; triangles likewise.
    pub cell_count: usize,
    pub curvatures: FieldCurvatures,
    pub summary: ComplexSummary,
    pub counts: ComplexCounts,
    /// The contract's quantities in the result, in output order.
    pub quantities: Vec<Quantity>,
    /// `?quantities=` was given: only those arrays come back.
    pub narrowed: bool,
    pub area: AreaKind,
}

impl ComplexCurvature {
    pub fn vertex_count(&self) -> usize {
        match &self.curvatures {
            FieldCurvatures::Surface(s) => s.areas.len(),
            FieldCurvatures::Volume(v) => v.volumes.len(),
        }
    }

    /// The ambient dimension n.
    pub fn dimension(&self) -> usize {
        match &self.curvatures {
            FieldCurvatures::Surface(s) => s.dimension,
            FieldCurvatures::Volume(v) => v.dimension,
        }
    }

    pub fn manifold_dimension(&self) -> usize {
        match &self.curvatures {
            FieldCurvatures::Surface(_) => 2,
            FieldCurvatures::Volume(_) => 3,
        }
    }

    /// Rough memory held, for the result budget.
    pub fn estimated_bytes(&self) -> usize {
        let n = self.dimension();
        self.vertex_count() * (8 * (5 + n) + 2)
    }
}

pub(crate) fn manifold_dimension_of(cells: &Cells) -> usize {
    match cells {
        Cells::Triangles(_) => 2,
        Cells::Tetrahedra(_) => 3,
    }
}

/// Why `q` is undefined on a `manifold`-manifold, or `None` where it is defined.
fn undefined_because(q: Quantity, manifold: usize) -> Option<&'static str> {
    use Quantity::*;
    match q {
        MeanCurvature
        | MeanCurvatureNormal
        | IntegratedMeanCurvature
        | IntegratedMeanCurvatureNormal
        | VertexStatus
        | VertexFlags => None,
        K1 | K2 | Normals | PrincipalDirection1 | PrincipalDirection2 => Some(
            "it needs the oriented unit normal of a surface in R^3 (a surface in R^n has an \
             (n - 2)-dimensional normal space without orientation, a 3-manifold none of that \
             kind); mean_curvature is the length of the mean curvature vector there",
        ),
        GaussianCurvature | AngleDefect if manifold == 2 => None,
        GaussianCurvature | AngleDefect => {
            Some("the angle defect is defined on triangles (2-manifolds), not tetrahedra")
        }
        MixedArea if manifold == 2 => None,
        MixedArea => Some(
            "a tetrahedral complex has vertex volumes (the `volume` array of the full result), \
             not areas",
        ),
    }
}

/// The quantities a complex's result carries: the requested ones, each of which must be
/// defined (else a 422 naming it), or the defined ones among the defaults.
fn resolve_quantities(
    params: &CurvatureJobParams,
    manifold: usize,
    dimension: usize,
) -> Result<Vec<Quantity>, Rejection> {
    if !params.quantities_given {
        return Ok(params
            .quantities
            .iter()
            .copied()
            .filter(|&q| undefined_because(q, manifold).is_none())
            .collect());
    }
    for &q in &params.quantities {
        if let Some(why) = undefined_because(q, manifold) {
            return Err(Rejection::new(
                RejectionKind::Unprocessable,
                "undefined-quantity",
                "Quantity undefined for this complex",
                format!(
                    "'{}' is undefined for a {manifold}-manifold in R^{dimension}: {why}",
                    q.name()
                ),
            )
            .with("parameter", "quantities")
            .with("quantity", q.name())
            .with("dimension", dimension)
            .with("manifold_dimension", manifold));
        }
    }
    Ok(params.quantities.clone())
}

/// 422 `unsupported-parameter`: `parameter` has no meaning for a complex in R^n.
fn unsupported(parameter: &str, dimension: usize, detail: String) -> Rejection {
    Rejection::new(
        RejectionKind::Unprocessable,
        "unsupported-parameter",
        "Parameter unsupported for this complex",
        detail,
    )
    .with("parameter", parameter)
    .with("dimension", dimension)
}

pub(crate) fn check_weld(
    weld: WeldMode,
    dimension: usize,
    manifold: usize,
) -> Result<(), Rejection> {
    match weld {
        WeldMode::Exact | WeldMode::None => Ok(()),
        WeldMode::Tolerance(_) => Err(unsupported(
            "weld",
            dimension,
            format!(
                "a {manifold}-manifold in R^{dimension} is not welded (every row of `vertices` \
                 is its own vertex); weld may only be exact (the default) or none here"
            ),
        )),
    }
}

/// Computes the curvature of a JSON complex that is not a triangle mesh in R^3.
pub fn compute_complex_curvature(
    complex: JsonComplex,
    params: &CurvatureJobParams,
    limits: &ReadLimits,
    control: &Control,
) -> Result<ComplexCurvature, Error> {
    let (dimension, manifold) = (complex.dimension, manifold_dimension_of(&complex.cells));
    check_weld(params.weld, dimension, manifold)?;
    let quantities = resolve_quantities(params, manifold, dimension)?;
    let complex = complex_of_json(complex, limits)?;
    control.set_progress(0.3);
    control.check()?;
    let ring = RingParams {
        area: params.area,
        ..RingParams::default()
    };
    let (curvatures, connectivity) = complex_curvatures(&complex, None, &ring);
    let (cell_count, summary, counts) = match (&complex, &connectivity, &curvatures) {
        (AnyComplex::Triangles(c), Connectivity::Triangles(t), FieldCurvatures::Surface(s)) => (
            c.cell_count(),
            surface_summary(c, t, s, &ring),
            ComplexCounts::Triangles(t.counts()),
        ),
        (AnyComplex::Tetrahedra(c), Connectivity::Tetrahedra(t), _) => (
            c.cell_count(),
            volume_summary(c, t, &ring),
            ComplexCounts::Tetrahedra(t.counts),
        ),
        _ => return Err(Rejection::internal("a complex without its kind's curvature").into()),
    };
    control.set_progress(1.0);
    Ok(ComplexCurvature {
        cell_count,
        curvatures,
        summary,
        counts,
        quantities,
        narrowed: params.quantities_given,
        area: params.area,
    })
}

/// The flow options of `POST /v1/smooth` for a complex, or the 422 of a parameter it cannot
/// honour (module docs).
fn flow_params(
    params: &SmoothJobParams,
    dimension: usize,
    manifold: usize,
) -> Result<FlowParams, Rejection> {
    let p = &params.smooth;
    let what = format!("a {manifold}-manifold in R^{dimension}");
    if p.method == SmoothMethod::Anisotropic {
        return Err(unsupported(
            "method",
            dimension,
            format!(
                "method=anisotropic is the feature-preserving flow of section 6.3, whose weights \
                 need the principal curvatures k1, k2 of a surface in R^3; {what} has none. \
                 Smooth it with the section 7 edge-stopping flow instead: \
                 POST {ANISOTROPIC_ALTERNATIVE}"
            ),
        )
        .with("alternative", ANISOTROPIC_ALTERNATIVE));
    }
    check_weld(params.weld, dimension, manifold)?;
    let w = WeightParams::default();
    let anisotropic_only = [
        ("threshold", p.weights.threshold != w.threshold),
        ("min_weight", p.weights.min_weight != w.min_weight),
        ("mollify", p.weights.mollify != w.mollify),
        ("mollifier", p.weights.mollifier != w.mollifier),
        ("estimator", p.weights.estimator != w.estimator),
        ("straighten_features", p.straighten_features),
    ];
    if let Some((name, _)) = anisotropic_only.iter().find(|(_, set)| *set) {
        return Err(unsupported(
            name,
            dimension,
            format!(
                "{name} belongs to method=anisotropic (section 6.3, surfaces in R^3); the \
                 implicit flow of {what} has no use for it: leave it at its default"
            ),
        ));
    }
    let mut flow = FlowParams::for_method(FlowMethod::Isotropic);
    flow.steps = p.steps as usize;
    flow.time_step = p.time_step;
    flow.operator = if p.rebuild_operator {
        OperatorUpdate::EveryStep
    } else {
        OperatorUpdate::Fixed
    };
    flow.solver = match p.solver {
        MeshSolver::Auto => LinearSolver::Auto,
        MeshSolver::Direct => LinearSolver::Cholesky,
        MeshSolver::Iterative(cg) => LinearSolver::ConjugateGradient(cg),
    };
    flow.ring = p.ring;
    Ok(flow)
}

/// Smooths a JSON complex that is not a triangle mesh in R^3 by the isotropic nD flow.
pub fn compute_complex_smooth(
    complex: JsonComplex,
    params: &SmoothJobParams,
    limits: &ReadLimits,
    control: &Control,
) -> Result<FieldOutput, Error> {
    let (dimension, manifold) = (complex.dimension, manifold_dimension_of(&complex.cells));
    let mut flow = flow_params(params, dimension, manifold)?;
    let (complex, cells) = validate_complex(complex, limits)?;
    let h = match &complex {
        AnyComplex::Triangles(c) => c.mean_edge_length(),
        AnyComplex::Tetrahedra(c) => c.mean_edge_length(),
    };
    if !(h.is_finite() && h > 0.0) {
        return Err(Rejection::of(
            ProblemType::DEGENERATE_MESH,
            "every edge of the complex has zero length, so it has no scale to smooth at",
        )
        .into());
    }
    // `time_step` in units of the mean edge length squared, as for meshes in R^3 (the field
    // flow's own default scale is the cells' mean measure per vertex).
    flow.length_scale = Some(h);
    control.set_progress(0.1);
    control.check()?;
    smooth_complex(&complex, cells, &flow, control)
}

/// 406 for a complex's result: what it is offered as, in the mesh routes' `supported`.
pub fn complex_not_acceptable(smooth: bool) -> Rejection {
    let (what, offered): (&str, &[&str]) = if smooth {
        ("a smoothed complex", &SMOOTH_MEDIA_TYPES)
    } else {
        ("the curvature of a complex", &CURVATURE_MEDIA_TYPES)
    };
    Rejection::of(
        ProblemType::NOT_ACCEPTABLE,
        format!(
            "{what} in R^n (or of tetrahedra) is available as {}; model/gltf-binary and the \
             mesh formats hold triangles in R^3 only",
            offered.join(", ")
        ),
    )
    .with("supported", offered)
}

/// One per-vertex array of a complex's result.
enum Column<'a> {
    Scalars(Cow<'a, [f64]>),
    /// `#V x n` row-major.
    Rows(Cow<'a, [f64]>),
    Status(&'a [VertexStatus]),
    Flags(&'a [VertexStatus]),
}

/// `name`'s array: a contract quantity or one of the field route's own arrays.
fn column<'a>(name: &str, c: &'a ComplexCurvature) -> Option<Column<'a>> {
    let (norms, normals, measures, status, n, m) = match &c.curvatures {
        FieldCurvatures::Surface(s) => (
            &s.mean_curvature_norms,
            &s.mean_curvature_normals,
            &s.areas,
            &s.status,
            s.dimension,
            2.0,
        ),
        FieldCurvatures::Volume(v) => (
            &v.mean_curvature_norms,
            &v.mean_curvature_normals,
            &v.volumes,
            &v.status,
            v.dimension,
            3.0,
        ),
    };
    let surface = match &c.curvatures {
        FieldCurvatures::Surface(s) => Some(s),
        FieldCurvatures::Volume(_) => None,
    };
    let borrowed = |v: &'a [f64]| Column::Scalars(Cow::Borrowed(v));
    Some(match name {
        "mean_curvature" => Column::Scalars(norms.iter().map(|k| k / m).collect()),
        "mean_curvature_norm" => borrowed(norms),
        "mean_curvature_normal" => Column::Rows(Cow::Borrowed(normals)),
        "gaussian_curvature" => borrowed(&surface?.gaussian_curvatures),
        "angle_defect" => borrowed(&surface?.angle_defects),
        "mixed_area" | "area" => borrowed(&surface?.areas),
        "volume" if surface.is_none() => borrowed(measures),
        "integrated_mean_curvature" => {
            Column::Scalars(norms.iter().zip(measures).map(|(k, a)| k / m * a).collect())
        }
        "integrated_mean_curvature_normal" => Column::Rows(
            normals
                .chunks_exact(n.max(1))
                .zip(measures)
                .flat_map(|(k, a)| k.iter().map(move |x| x * a))
                .collect(),
        ),
        "vertex_status" => Column::Status(status),
        "vertex_flags" => Column::Flags(status),
        _ => return None,
    })
}

/// The per-vertex arrays of the result, in output order: the quantities, then (without
/// `?quantities=`) the field route's arrays that are not among them.
fn array_names(c: &ComplexCurvature) -> Vec<&'static str> {
    let mut names: Vec<&'static str> = c.quantities.iter().map(|q| q.name()).collect();
    if !c.narrowed {
        let extra: &[&'static str] = match c.curvatures {
            FieldCurvatures::Surface(_) => &[
                "mean_curvature_norm",
                "mean_curvature_normal",
                "gaussian_curvature",
                "angle_defect",
                "area",
                "vertex_status",
            ],
            FieldCurvatures::Volume(_) => &[
                "mean_curvature_norm",
                "mean_curvature_normal",
                "volume",
                "vertex_status",
            ],
        };
        for name in extra {
            if !names.contains(name) {
                names.push(name);
            }
        }
    }
    names
}

fn number(x: f64) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

/// The `summary` of a complex's result, with the 3D summary's names
/// ([`crate::formats::json::summary_json`]) where they apply: triangles `total_area`,
/// `euler_characteristic`, `total_gaussian_curvature` (the angle defects of the interior
/// vertices), `total_boundary_turning`, `gauss_bonnet_residual` (null on a non-manifold
/// complex), `mean_edge_length`, `area_kind`, the topology counts, `status_counts` and
/// `flag_counts`; tetrahedra `total_volume`, `euler_characteristic` (`V - E + F - T`),
/// `mean_edge_length`, `degenerate_cells`, the counts of edges, faces, boundary and
/// non-manifold faces and vertex kinds, and the status counts. Complexes are not welded:
/// `welded_vertex_count` is the vertex count and `merged_vertices` 0.
pub fn complex_summary_json(c: &ComplexCurvature) -> Value {
    let s = &c.summary;
    let (primary, flags) = status_counts_json(c.curvatures.columns().status.iter().copied());
    let parse = |bytes: Vec<u8>| serde_json::from_slice::<Value>(&bytes).unwrap_or(Value::Null);
    let optional = |x: Option<f64>| x.map_or(Value::Null, number);
    let mut out = Map::new();
    let mut put = |k: &str, v: Value| {
        out.insert(k.to_string(), v);
    };
    match c.counts {
        ComplexCounts::Triangles(t) => {
            put("total_area", number(s.total_measure));
            put(
                "total_gaussian_curvature",
                optional(s.total_gaussian_curvature),
            );
            put("total_boundary_turning", optional(s.total_boundary_turning));
            put("gauss_bonnet_residual", optional(s.gauss_bonnet_residual));
            put(
                "area_kind",
                json!(match c.area {
                    AreaKind::Mixed => "mixed",
                    AreaKind::Voronoi => "voronoi",
                    AreaKind::Barycentric => "barycentric",
                }),
            );
            put("collapsed_faces", json!(0));
            put("degenerate_faces", json!(s.degenerate_cells));
            put("boundary_edges", json!(t.boundary_edges));
            put("boundary_loops", json!(t.boundary_loops));
            put("components", json!(t.components));
            put("non_manifold_edges", json!(t.non_manifold_edges));
            put("inconsistent_edges", json!(t.inconsistent_edges));
        }
        ComplexCounts::Tetrahedra(t) => {
            put("total_volume", number(s.total_measure));
            put("degenerate_cells", json!(s.degenerate_cells));
            put("faces", json!(t.faces));
            put("boundary_faces", json!(t.boundary_faces));
            put("non_manifold_faces", json!(t.non_manifold_faces));
            put("boundary_vertices", json!(t.boundary_vertices));
        }
    }
    // The members both kinds of cell have. (`Map` keeps its keys sorted, so the order of the
    // `put`s does not change the output.)
    let (edges, non_manifold_vertices, isolated_vertices) = match c.counts {
        ComplexCounts::Triangles(t) => (t.edges, t.non_manifold_vertices, t.isolated_vertices),
        ComplexCounts::Tetrahedra(t) => (t.edges, t.non_manifold_vertices, t.isolated_vertices),
    };
    put("euler_characteristic", json!(s.euler_characteristic));
    put("mean_edge_length", number(s.mean_edge_length));
    put("welded_vertex_count", json!(c.vertex_count()));
    put("merged_vertices", json!(0));
    put("edges", json!(edges));
    put("non_manifold_vertices", json!(non_manifold_vertices));
    put("isolated_vertices", json!(isolated_vertices));
    put("status_counts", parse(primary));
    put("flag_counts", parse(flags));
    Value::Object(out)
}

/// The triangles of the result's `face_count` (module docs).
fn face_count(c: &ComplexCurvature) -> usize {
    match c.counts {
        ComplexCounts::Triangles(_) => c.cell_count,
        ComplexCounts::Tetrahedra(t) => t.faces,
    }
}

/// The per-vertex arrays of the field result that a complex's result keeps only when named.
const FIELD_COLUMNS: [&str; 7] = [
    "mean_curvature_norm",
    "mean_curvature_normal",
    "gaussian_curvature",
    "angle_defect",
    "area",
    "volume",
    "vertex_status",
];

/// A column of the result as a JSON member.
fn column_member(column: Column<'_>, n: usize) -> Member<'_> {
    let width = n.max(1);
    match column {
        Column::Scalars(v) => Member::Column {
            len: v.len(),
            push: Box::new(move |out, i| push_number(out, v[i])),
        },
        Column::Rows(v) => Member::Column {
            len: v.len() / width,
            push: Box::new(move |out, i| push_row(out, &v[i * width..(i + 1) * width])),
        },
        Column::Status(s) => status_name_column(s),
        Column::Flags(s) => status_bits_column(s),
    }
}

/// The JSON result of a complex's curvature (module docs): the field result's members that
/// apply, the mesh result's counts, quantities and summary, and every named array; keys
/// sorted, as the result has always been written.
fn curvature_result_json(c: &ComplexCurvature) -> Vec<u8> {
    let names = array_names(c);
    let mut members: Vec<(&str, Member)> = curvature_members(&None, c.cell_count, &c.curvatures)
        .into_iter()
        .filter(|(key, _)| !FIELD_COLUMNS.contains(key) || names.contains(key))
        .collect();
    members.push(("face_count", Member::Value(json!(face_count(c)))));
    members.push(("quantities", Member::Value(json!(names))));
    members.push(("summary", Member::Value(complex_summary_json(c))));
    for name in &names {
        if !members.iter().any(|(key, _)| key == name)
            && let Some(col) = column(name, c)
        {
            members.push((name, column_member(col, c.dimension())));
        }
    }
    members.sort_by_key(|(key, _)| *key);
    let mut out = Vec::new();
    write_result(&mut out, &members).expect("writing to memory does not fail");
    out
}

/// The `.npz` of a complex's curvature: the JSON result's per-vertex arrays, same names.
fn curvature_result_npz(c: &ComplexCurvature) -> Result<Vec<u8>, Rejection> {
    let (v, n) = (c.vertex_count(), c.dimension());
    let columns: Vec<(&str, Column)> = array_names(c)
        .into_iter()
        .filter_map(|name| column(name, c).map(|col| (name, col)))
        .collect();
    let shapes: Vec<Vec<usize>> = columns
        .iter()
        .map(|(_, col)| match col {
            Column::Rows(_) => vec![v, n],
            _ => vec![v],
        })
        .collect();
    let arrays: Vec<(&str, NpzArray)> = columns
        .iter()
        .zip(&shapes)
        .map(|((name, col), shape)| {
            let array = match col {
                Column::Scalars(x) | Column::Rows(x) => NpzArray::F64 {
                    shape,
                    values: x.as_ref(),
                },
                Column::Status(s) => NpzArray::Status(s),
                Column::Flags(s) => NpzArray::Flags(s),
            };
            (*name, array)
        })
        .collect();
    let mut out = Cursor::new(Vec::new());
    write_arrays_npz(&mut out, &arrays)
        .map_err(|e| Rejection::internal(format!("writing the result: {e}")))?;
    Ok(out.into_inner())
}

/// Renders a complex's curvature: JSON or `.npz`; anything else is the 406.
pub fn render_complex_curvature(
    c: &ComplexCurvature,
    representation: Representation,
) -> Result<Vec<u8>, Rejection> {
    match representation {
        Representation::Json => Ok(curvature_result_json(c)),
        Representation::Npz => curvature_result_npz(c),
        _ => Err(complex_not_acceptable(false)),
    }
}

/// Renders a smoothed complex on the mesh route: the JSON complex; anything else is the 406.
pub fn render_complex_smooth(
    output: &FieldOutput,
    representation: Representation,
) -> Result<Vec<u8>, Rejection> {
    match representation {
        Representation::Json | Representation::Mesh(crate::formats::MeshFormat::Json) => {
            render_field(output, Representation::Json)
        }
        _ => Err(complex_not_acceptable(true)),
    }
}

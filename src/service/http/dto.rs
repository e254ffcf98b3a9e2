//! The wire types of the service (the only `Serialize` types of the HTTP layer) and the
//! schemas the OpenAPI document shows for them.

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::service::jobs::{JobKind, JobSnapshot, JobStatus, rfc3339};

/// A job (`GET /v1/jobs/{id}`).
#[derive(Debug, Serialize, utoipa::ToSchema)]
#[schema(as = Job)]
pub struct JobView {
    /// Opaque job id (32 lower-case hex digits).
    pub id: String,
    /// What the job computes: `curvature`, `smooth`, `field-curvature`, `field-smooth` or
    /// `operators` (the POST route that made it).
    pub kind: JobKind,
    pub status: JobStatus,
    /// Fraction done, 0 to 1 (coarse: reading, then per mesh).
    pub progress: f64,
    /// RFC 3339 UTC timestamp.
    pub created_at: String,
    /// RFC 3339 UTC timestamp; null until the job starts.
    pub started_at: Option<String>,
    /// RFC 3339 UTC timestamp; null until the job finishes.
    pub finished_at: Option<String>,
    /// The problem that failed the job (same shape as any error response); null unless failed.
    #[schema(value_type = Option<crate::service::problem::ProblemSchema>)]
    pub error: Option<Value>,
    /// `/v1/jobs/{id}/result` once the job succeeded, else null.
    pub result: Option<String>,
    /// Attempts started: 0 while queued, 1 once running; more when a crash of the server
    /// interrupted an attempt and a restart ran the job again (`--data-dir`).
    pub attempt: u32,
    /// The name of the server process (`--replica-name`, default the host name) that runs or
    /// ran the job; null while queued.
    pub replica: Option<String>,
}

impl JobView {
    pub fn from_snapshot(s: &JobSnapshot) -> Self {
        JobView {
            id: s.id.clone(),
            kind: s.kind,
            status: s.status,
            progress: s.progress,
            created_at: rfc3339(s.created_at),
            started_at: s.started_at.map(rfc3339),
            finished_at: s.finished_at.map(rfc3339),
            error: s.error.as_ref().map(|p| p.body()),
            result: (s.status == JobStatus::Succeeded).then(|| format!("/v1/jobs/{}/result", s.id)),
            attempt: s.attempt,
            replica: s.replica.clone(),
        }
    }
}

/// `GET /healthz` and `GET /readyz`.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Health {
    /// `ok`; `draining` while the server shuts down, `store-unavailable` while the job
    /// store's database is unreachable (`/readyz` only).
    pub status: String,
}

/// The JSON curvature result (`Accept: application/json`). Every per-vertex array has one entry
/// per input vertex in the client's own vertex order; `null` where a value is undefined (the
/// vertex's `vertex_status` says why). Only the requested `quantities` are present. Curvatures
/// are in 1/length (Gaussian: 1/length^2) of the mesh's units, areas in length^2.
///
/// A JSON complex in R^n (rows of length n != 3) or of tetrahedra (`tets`) gets the document
/// `/v1/fields/curvature` gives for it (`manifold_dimension`, `cell_count`, `grid`,
/// `status_counts`, `mean_curvature_norm`, `area` or `volume`, ...) plus the fields below that
/// R^n defines: `mean_curvature` (unsigned), `gaussian_curvature`, `angle_defect` and
/// `mixed_area` (triangles), `mean_curvature_normal` and `integrated_mean_curvature_normal`
/// with rows of length n, `integrated_mean_curvature`, `vertex_status`, `vertex_flags`.
/// `normals`, `k1`, `k2` and the principal directions are undefined in R^n and absent (a 422
/// `undefined-quantity` when `quantities` names one).
#[derive(Debug, Serialize, Deserialize, utoipa::ToSchema)]
pub struct CurvatureResult {
    /// Input vertices (for glTF: all meshes' vertices, concatenated in document order).
    pub vertex_count: u64,
    /// Input triangles (polygons fan-triangulated); for a tetrahedral complex the distinct
    /// triangles of its tetrahedra (a triangle shared by two counts once; the tetrahedra are
    /// `cell_count`).
    pub face_count: u64,
    /// Ambient dimension: 3 for meshes, n for a JSON complex in R^n.
    pub dimension: u64,
    /// The per-vertex arrays present, in output order (for a complex without `?quantities=`
    /// also the field route's `mean_curvature_norm`, `angle_defect` and `area` or `volume`).
    pub quantities: Vec<String>,
    /// Totals: `total_area`, `euler_characteristic`, `total_gaussian_curvature`,
    /// `total_boundary_turning`, `gauss_bonnet_residual`, `mean_edge_length`, `area_kind`,
    /// topology counts, `status_counts` (by primary status) and `flag_counts`. A complex in
    /// R^n has the same names (not welded: `merged_vertices` 0); a tetrahedral one
    /// `total_volume`, `euler_characteristic` (`V - E + F - T`), `mean_edge_length`,
    /// `degenerate_cells`, `edges`, `faces`, `boundary_faces`, `non_manifold_faces`, the vertex
    /// kinds' counts, `status_counts` and `flag_counts`.
    #[schema(value_type = Object)]
    pub summary: Value,
    /// Complexes only: 2 (triangles) or 3 (tetrahedra).
    pub manifold_dimension: Option<u64>,
    /// Complexes only: triangles or tetrahedra.
    pub cell_count: Option<u64>,
    /// Complexes only: `|K|`, the length of the mean curvature normal (2 `mean_curvature` on
    /// triangles, 3 on tetrahedra), 1/length.
    pub mean_curvature_norm: Option<Vec<Option<f64>>>,
    /// Complexes of tetrahedra only: barycentric vertex volumes, length^3.
    pub volume: Option<Vec<Option<f64>>>,
    /// glTF input only: per mesh (document order) `mesh`, `name`, `first_vertex`,
    /// `vertex_count`, `face_count`, `primitives` and its own `summary`.
    #[schema(value_type = Option<Vec<Object>>)]
    pub meshes: Option<Value>,
    /// Signed mean curvature H = (k1 + k2) / 2 (positive on a CCW-wound sphere), 1/length. For
    /// a complex in R^n the length of the mean curvature vector, `|K| / 2` (triangles) or
    /// `|K| / 3` (tetrahedra): unsigned, since the normal space of a surface in R^n, n != 3,
    /// has no orientation.
    pub mean_curvature: Option<Vec<Option<f64>>>,
    /// Gaussian curvature K = (2 pi - sum of angles) / A_mixed (eq. 9), 1/length^2.
    pub gaussian_curvature: Option<Vec<Option<f64>>>,
    /// Larger principal curvature H + sqrt(max(0, H^2 - K)), 1/length.
    pub k1: Option<Vec<Option<f64>>>,
    /// Smaller principal curvature H - sqrt(max(0, H^2 - K)), 1/length.
    pub k2: Option<Vec<Option<f64>>>,
    /// Unit normals oriented with the faces' winding.
    pub normals: Option<Vec<Option<[f64; 3]>>>,
    /// Unit tangent of k1 (section 5.3).
    pub principal_direction_1: Option<Vec<Option<[f64; 3]>>>,
    /// Unit tangent of k2.
    pub principal_direction_2: Option<Vec<Option<[f64; 3]>>>,
    /// Mean curvature normal K(x_i) of eq. (8), length 2|H|, 1/length; rows of n for a complex
    /// in R^n (`K = M^-1 L x`, section 7).
    pub mean_curvature_normal: Option<Vec<Option<Vec<f64>>>>,
    /// A_mixed (section 3.4), length^2 (or the `?area=` kind); complexes of triangles too.
    pub mixed_area: Option<Vec<Option<f64>>>,
    /// `ok`, `boundary`, `degenerate`, `non_manifold`, `isolated`, `umbilic`, `clamped`, ...
    pub vertex_status: Option<Vec<String>>,
    /// Integrated Gaussian curvature (angle defect), radians.
    pub angle_defect: Option<Vec<Option<f64>>>,
    /// H * A, length.
    pub integrated_mean_curvature: Option<Vec<Option<f64>>>,
    /// K(x_i) * A = (L x)_i, length (rows of n for a complex in R^n; A the vertex volume on
    /// tetrahedra).
    pub integrated_mean_curvature_normal: Option<Vec<Option<Vec<f64>>>>,
    /// Every status flag of the vertex as a bit mask.
    pub vertex_flags: Option<Vec<u16>>,
}

/// Input format names of `?format=`.
#[derive(Debug, Clone, Copy, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum FormatName {
    Obj,
    Glb,
    Gltf,
    Stl,
    Ply,
    Off,
    Json,
}

/// Vertex area kinds of `?area=`, `mixed` by default.
#[derive(Debug, Clone, Copy, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
#[schema(default = "mixed")]
pub enum AreaName {
    Mixed,
    Voronoi,
    Barycentric,
}

/// Curvature estimators of `?estimator=`, `meyer` by default.
#[derive(Debug, Clone, Copy, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
#[schema(default = "meyer")]
pub enum EstimatorName {
    Meyer,
    Rusinkiewicz,
    Jet,
    Icc,
}

/// Colormaps of `?colormap=` (the default is by quantity).
#[derive(Debug, Clone, Copy, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ColormapName {
    Viridis,
    Cividis,
    CoolWarm,
    Rainbow,
}

/// Plot materials of `?plot_material=`, `variants` by default.
#[derive(Debug, Clone, Copy, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
#[schema(default = "variants")]
pub enum PlotMaterialName {
    Variants,
    Replace,
    Keep,
}

/// Query parameters of `POST /v1/curvature`.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[allow(dead_code)]
pub struct CurvatureQuery {
    /// Input format. Default: from `Content-Type`; with none, or `application/octet-stream`,
    /// the bytes are sniffed (an unrecognised body is 415 listing the formats tried).
    pub format: Option<FormatName>,
    /// Comma-separated quantities. Default: `mean_curvature, gaussian_curvature, k1, k2,
    /// normals, principal_direction_1, principal_direction_2, mean_curvature_normal,
    /// mixed_area, vertex_status`. Also available: `angle_defect`, `integrated_mean_curvature`,
    /// `integrated_mean_curvature_normal`, `vertex_flags`. `vertex_status` is always added, so
    /// that every `null` stays explained. A JSON complex in R^n (n != 3) or of tetrahedra has
    /// no `normals`, `k1`, `k2` or principal directions (nor `gaussian_curvature`,
    /// `angle_defect`, `mixed_area` on tetrahedra): its default leaves them out, and naming
    /// one is a 422 `undefined-quantity` with `quantity` and `dimension`.
    #[param(example = "mean_curvature,k1,k2")]
    pub quantities: Option<String>,
    /// Scalar quantity shown by the false-colour `COLOR_0` of a GLB result.
    #[param(default = "mean_curvature")]
    pub color_by: Option<String>,
    /// `lo,hi`: the values at the colormap's first and last colour (units of `color_by`); a
    /// reversed range (`hi,lo`) reverses the map, equal ends give every defined vertex the
    /// middle colour. Default: the 2nd to 98th percentile of the defined values (over all of a
    /// glTF's meshes), made symmetric about 0 (`-m,m`, `m` the larger magnitude) for a signed
    /// quantity (every curvature, `angle_defect`, `integrated_mean_curvature`).
    #[param(example = "-1,1")]
    pub color_range: Option<String>,
    /// Colormap of a GLB result's `COLOR_0`. Default: `cool_warm` (diverging) for a signed
    /// quantity, `viridis` (sequential) for an unsigned one (`mixed_area`, `vertex_flags`).
    #[param(inline)]
    pub colormap: Option<ColormapName>,
    /// Material of a GLB result's plotted primitives: `variants` (the unlit, white, untextured
    /// plot material, `KHR_materials_unlit`, with each original material kept as the
    /// `original` variant of `KHR_materials_variants`), `replace` (the plot material only) or
    /// `keep` (the original materials, which tint or texture the plot).
    #[param(inline)]
    pub plot_material: Option<PlotMaterialName>,
    /// Welding of coincident vertices: `exact` (bit-identical positions), `none`, or a positive
    /// distance in mesh units (e.g. `1e-6`). glTF meshes are welded within each mesh, across
    /// its primitives. A JSON complex in R^n or of tetrahedra is never welded (every row is its
    /// own vertex, as on `/v1/fields/curvature`): `exact` and `none` change nothing there, a
    /// distance is a 422 `unsupported-parameter`.
    #[param(default = "exact")]
    pub weld: Option<String>,
    /// Vertex area the curvature averages are taken over (Meyer et al. section 3.4); for a
    /// complex of tetrahedra ignored (barycentric vertex volumes).
    // The default is the enum's own: a `default` here came out as `allOf` of the enum and
    // `{type: object, default: "mixed"}`, which no string satisfies (invalid OpenAPI).
    #[param(inline)]
    pub area: Option<AreaName>,
    /// What gives `mean_curvature`, `gaussian_curvature`, `k1`, `k2` and the principal
    /// directions: `meyer` (the paper's one-ring operators), `rusinkiewicz` (per-face second
    /// fundamental forms, Rusinkiewicz 2004), `jet` (osculating jets, Cazals and Pouget 2005) or
    /// `icc` (interpolated corrected curvature measures, Lachaud et al. 2020). `mixed_area`,
    /// `normals` and `mean_curvature_normal` stay the paper's. A result of another estimator
    /// than `meyer` has `summary.estimator` (name, `radius_h`, `radius`, `h`, neighbourhood
    /// sizes). Triangle meshes in R^3 only (a JSON complex is a 400).
    #[param(inline)]
    pub estimator: Option<EstimatorName>,
    /// The estimator's neighbourhood radius in units of the mesh's mean edge length `h`, from 0
    /// (the one-ring) to 16. Default: `rusinkiewicz` 0, `jet` 2, `icc` 1. Not with `meyer`.
    #[param(minimum = 0, maximum = 16)]
    pub radius: Option<f64>,
    /// The degree of the fitted jet, 2 to 4 (`estimator=jet` only).
    #[param(default = 2, minimum = 2, maximum = 4)]
    pub jet_degree: Option<u8>,
}

/// The matrices of `?matrix=`.
#[derive(Debug, Clone, Copy, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
#[schema(default = "laplacian")]
pub enum OperatorMatrixName {
    Laplacian,
    Mass,
}

/// Query parameters of `POST /v1/operators`.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[allow(dead_code)] // documents the query; the handler parses it itself to name bad values
pub struct OperatorsQuery {
    /// Input format, as for /v1/curvature.
    pub format: Option<FormatName>,
    /// `laplacian`: the cotangent stiffness `L` (positive semi-definite, `L_ij = -(cot a_ij +
    /// cot b_ij) / 2`, `L_ii = -sum_j L_ij`, dimensionless; libigl's `cotmatrix` is `-L`).
    /// `mass`: the diagonal mass `M = diag(A_i)` of `area`'s vertex areas, length^2 (tetrahedra:
    /// barycentric volumes, length^3).
    #[param(inline)]
    pub matrix: Option<OperatorMatrixName>,
    /// Vertex areas of the mass matrix (ignored by `laplacian`; tetrahedra always take
    /// barycentric volumes).
    #[param(inline)]
    pub area: Option<AreaName>,
    /// Welding of coincident vertices, as for /v1/curvature: the matrix is over the welded
    /// vertices, `vertex_map` maps each input vertex to its row. A JSON complex in R^n or of
    /// tetrahedra is never welded (a distance is a 422 `unsupported-parameter`).
    #[param(default = "exact")]
    pub weld: Option<String>,
}

/// An operator as COO triplets (`Accept: application/json`): entry `k` is
/// `values[k]` at (`rows[k]`, `cols[k]`), 0-based, in CSR order (rows ascending, columns
/// ascending within a row), every stored entry of the symmetric matrix (both triangles).
#[derive(Debug, Serialize, Deserialize, utoipa::ToSchema)]
pub struct OperatorResult {
    /// `laplacian` or `mass`.
    pub matrix: String,
    /// The vertex areas of `mass` (`mixed`, `voronoi`, `barycentric`; `barycentric` volumes
    /// for tetrahedra); null for `laplacian`.
    pub area: Option<String>,
    /// `mesh` (triangles in R^3, welded), `triangles` or `tetrahedra` (a JSON complex in R^n).
    pub cells: String,
    /// Ambient dimension n (3 for meshes).
    pub dimension: u64,
    /// Input vertices (the length of `vertex_map`; glTF: all meshes' vertices in document
    /// order).
    pub input_vertex_count: u64,
    /// `[n, n]`, n the welded vertex count (a glTF's meshes block-diagonally, in order).
    pub shape: Vec<u64>,
    pub rows: Vec<u64>,
    pub cols: Vec<u64>,
    pub values: Vec<f64>,
    /// `vertex_map[v]`: the row (welded vertex) of input vertex `v`.
    pub vertex_map: Vec<u64>,
}

/// Query parameters of `POST /v1/smooth`. Lengths are relative to the input's mean edge length
/// `h` (so the defaults work at any scale). For a JSON complex in R^n (n != 3) or of
/// tetrahedra, `method`, `steps`, `time_step`, `rebuild_operator` and `solver` apply (to the
/// isotropic nD flow); the others are ignored at their defaults and a 422
/// `unsupported-parameter` at a value the nD flow cannot honour (see each).
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[allow(dead_code)] // documents the query; the handler parses it itself to name bad values
pub struct SmoothQuery {
    /// Input format, as for /v1/curvature.
    pub format: Option<FormatName>,
    /// `implicit`: mean curvature flow (implicit fairing), every vertex at full speed; for a
    /// complex in R^n the same flow in R^n (the isotropic field flow of section 7).
    /// `anisotropic`: the weighted flow of section 6.3 (flat regions isotropically, edges along
    /// their length only, corners fixed); it needs k1, k2 of a surface in R^3, so a complex
    /// in R^n gets a 422 pointing to `/v1/fields/smooth?method=anisotropic`.
    #[param(default = "implicit")]
    pub method: Option<String>,
    /// Number of backward-Euler steps, 1 to 1000.
    #[param(default = 5, minimum = 1, maximum = 1000)]
    pub steps: Option<u32>,
    /// Time step per step in units of `h^2` (dimensionless): `dt = time_step * h^2`, `h` the
    /// input's mean edge length (over the faces' edges, or a complex's cells' edges).
    #[param(default = 1.0, exclusive_minimum = 0)]
    pub time_step: Option<f64>,
    /// Anisotropic only: the feature threshold `T` in units of `1 / h`; a vertex is on an edge
    /// or corner where a principal curvature of the pre-mollified surface exceeds
    /// `threshold / h`.
    /// A complex in R^n takes only the default (else a 422 `unsupported-parameter`).
    #[param(default = 0.5, exclusive_minimum = 0)]
    pub threshold: Option<f64>,
    /// Anisotropic only: lower clamp of the weights (the paper's -0.1; negative weights sharpen
    /// edges by inverse diffusion).
    /// A complex in R^n takes only the default (else a 422 `unsupported-parameter`).
    #[param(default = -0.1, minimum = -1, maximum = 1)]
    pub min_weight: Option<f64>,
    /// Anisotropic only: time step, in units of `h^2`, of the isotropic pre-mollification that
    /// classifies the vertices (`mollifier=linear`) or guides the normal filter
    /// (`mollifier=guided`); 0 classifies the current surface as the paper does.
    /// A complex in R^n takes only the default (else a 422 `unsupported-parameter`).
    #[param(default = 8.0, minimum = 0)]
    pub mollify: Option<f64>,
    /// Anisotropic only: how the classification's copy of the surface is mollified. `guided`:
    /// face normals filtered by a bilateral filter guided by the isotropic step, then the
    /// vertices fitted to them (keeps sharp features under noise larger than an edge);
    /// `linear`: the isotropic step alone. Only the classification reads it; the flow moves
    /// the actual surface.
    /// A complex in R^n takes only the default (else a 422 `unsupported-parameter`).
    #[param(default = "guided", pattern = "^(guided|linear)$")]
    pub mollifier: Option<String>,
    /// Anisotropic only: the estimator of the principal curvatures and directions that
    /// classify the vertices (read on the mollified copy, each at its default radius, as
    /// `/v1/curvature?estimator=`): `meyer`, the paper's one-ring operators, or `icc`, `jet`,
    /// `rusinkiewicz`. The edge speeds `k / H` stay the paper's on the actual surface.
    /// A complex in R^n takes only the default (else a 422 `unsupported-parameter`).
    #[param(default = "meyer", pattern = "^(meyer|rusinkiewicz|jet|icc)$")]
    pub estimator: Option<String>,
    /// Rebuild `L` and `M` from the current positions every step; `false` keeps the input's.
    /// A boolean: `true` or `false` in any case, or `1` or `0`.
    #[param(default = true)]
    pub rebuild_operator: Option<bool>,
    /// Give each closed component its initial enclosed volume back after every step (a
    /// uniform offset along its vertex normals; a step that would take half of it is split or,
    /// for a small part, held). A complex in R^n encloses no volume: there the flow shrinks it
    /// whatever this says.
    /// A boolean: `true` or `false` in any case, or `1` or `0`.
    #[param(default = true)]
    pub preserve_volume: Option<bool>,
    /// Keep boundary vertices in place. The nD flow of a complex in R^n moves every vertex,
    /// boundary ones included, whatever this says (as `/v1/fields/smooth` does).
    /// A boolean: `true` or `false` in any case, or `1` or `0`.
    #[param(default = true)]
    pub fix_boundary: Option<bool>,
    /// Anisotropic only: straighten feature curves afterwards with a 1D implicit curvature flow.
    /// A boolean: `true` or `false` in any case, or `1` or `0`.
    /// A complex in R^n takes only the default (else a 422 `unsupported-parameter`).
    #[param(default = false)]
    pub straighten_features: Option<bool>,
    /// Linear solves: `auto` factors the systems up to 200,000 welded vertices and above tries
    /// an iteration first (5 to 8x faster on regular meshes, the same result to about 1e-7 of
    /// an edge length; after a failed iteration, at most 150, the flow solves directly);
    /// `direct` always factors (sparse Cholesky / LU); `iterative` always iterates
    /// (Jacobi-preconditioned conjugate gradients / BiCGSTAB to a relative residual of 1e-8 on
    /// each step's displacement, up to 1000 iterations; slow on irregular meshes). For a complex
    /// in R^n: `auto` is Cholesky up to 20,000 vertices and conjugate gradients above, `direct`
    /// Cholesky, `iterative` conjugate gradients, without fallback.
    #[param(default = "auto", pattern = "^(auto|direct|iterative)$")]
    pub solver: Option<String>,
    /// Welding before smoothing: `exact`, `none` or a distance in mesh units. A complex in R^n
    /// is never welded: `exact` and `none` change nothing, a distance is a 422.
    #[param(default = "exact")]
    pub weld: Option<String>,
}

/// Query parameters shared by `POST /v1/fields/curvature` and `POST /v1/fields/smooth`: how an
/// image or array becomes a complex. A grid sample at `(x, y)` (or `(x, y, z)`) with values
/// `f_1..f_C` is the point `(x s, y s, beta f_1, ..., beta f_C)`, `s` the spacing, `beta` the
/// value scale.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[allow(dead_code)] // documents the query; the handler parses it itself to name bad values
pub struct FieldInputQuery {
    /// Input format when the Content-Type does not say: `png`, `npy` or `json`.
    pub format: Option<String>,
    /// How a 3-D `.npy` is read: `auto` ((H, W, C) when the last axis has at most 4 entries,
    /// else (D, H, W)), `hwc` or `dhw`. 2-D arrays are (H, W), 4-D ones (D, H, W, C).
    #[param(default = "auto")]
    pub layout: Option<String>,
    /// Grid spacing `s` in coordinate units (lengths are then in pixels or voxels).
    #[param(default = 1.0, exclusive_minimum = 0)]
    pub spacing: Option<f64>,
    /// `beta`, coordinate units per value unit (PNG: per 8- or 16-bit sample unit), or `auto`:
    /// the data's full value range spans `value_range` grid spacings.
    #[param(default = "auto")]
    pub value_scale: Option<String>,
    /// With `value_scale=auto`: how many grid spacings the value range spans.
    #[param(default = 16.0, exclusive_minimum = 0)]
    pub value_range: Option<f64>,
}

/// Query parameters of `POST /v1/fields/curvature` beside [`FieldInputQuery`].
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[allow(dead_code)] // documents the query; the handler parses it itself to name bad values
pub struct FieldCurvatureQuery {
    /// Vertex areas of triangle complexes (tetrahedra always take barycentric volumes).
    #[param(value_type = Option<AreaName>, inline)]
    pub area: Option<String>,
}

/// Query parameters of `POST /v1/fields/smooth` beside [`FieldInputQuery`]: the flow's. Times
/// are dimensionless: `dt = time_step * h^2` with `h` the grid spacing (JSON complexes:
/// `(measure / #V)^(1/d)`); one step of `time_step = t` blurs a flat region like a heat kernel
/// of about `sqrt(2 t)` spacings.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[allow(dead_code)] // documents the query; the handler parses it itself to name bad values
pub struct FieldSmoothQuery {
    /// `isotropic`: Beltrami (mean curvature) flow, implicit. `anisotropic`: the same with
    /// per-cell edge stopping, so that discontinuities do not diffuse.
    #[param(default = "isotropic")]
    pub method: Option<String>,
    /// Number of implicit steps, 1 to 1000.
    #[param(default = 5, minimum = 1, maximum = 1000)]
    pub steps: Option<u32>,
    /// Dimensionless step in units of `h^2`; default 1 (isotropic) or 2 (anisotropic).
    #[param(exclusive_minimum = 0)]
    pub time_step: Option<f64>,
    /// Anisotropic: the edge threshold `lambda` as a multiple of the median cell's edge
    /// indicator (dimensionless).
    #[param(default = 2.5, exclusive_minimum = 0)]
    pub edge_threshold: Option<f64>,
    /// Anisotropic: `lambda` in the indicator's own units instead (overrides
    /// `edge_threshold`).
    #[param(minimum = 0)]
    pub edge_threshold_absolute: Option<f64>,
    /// Anisotropic: the conductance, `tukey` (0 beyond the threshold) or `perona_malik`
    /// (`1 / (1 + t^2)`).
    #[param(default = "tukey")]
    pub edge_stopping: Option<String>,
    /// Anisotropic: `auto` (`value_gradient` on grids, else `mean_curvature`),
    /// `value_gradient` (`|J|_F` of the values over the grid) or `mean_curvature` (`|K|`).
    #[param(default = "auto")]
    pub edge_indicator: Option<String>,
    /// Rebuild `L` and `M` every step (the nonlinear flow); `false` keeps the input's (linear).
    /// A boolean: `true` or `false` in any case, or `1` or `0`.
    #[param(default = true)]
    pub rebuild_operator: Option<bool>,
}

/// The JSON mesh input: `{"vertices": [[x, y, z], ...], "faces": [[i, j, k], ...]}`, 0-based
/// indices; polygon rows are fan-triangulated. Rows of `vertices` may have any length n >= 2
/// (a 2-manifold in R^n), and `tets` instead of `faces` is a tetrahedral 3-manifold in R^n
/// (n >= 3); anything but triangles in R^3 is computed by the nD operators (section 7).
#[derive(utoipa::ToSchema)]
#[allow(dead_code)]
pub struct CurvatureMeshJson {
    /// Vertex rows `[x, y, z]`, or `[x1, ..., xn]` all of one length n >= 2 (their order is
    /// the order of every result array).
    pub vertices: Vec<Vec<f64>>,
    /// Faces: rows of at least 3 vertex indices. Exactly one of `faces` and `tets`.
    pub faces: Option<Vec<Vec<u32>>>,
    /// Tetrahedra: rows of 4 vertex indices (instead of `faces`).
    pub tets: Option<Vec<[u32; 4]>>,
}

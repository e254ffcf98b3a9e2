//! The OpenAPI 3.1 document, derived from the handlers' annotations. It is served at
//! `/openapi.json` and committed as `openapi/openapi.json`; a test fails when they differ
//! (regenerate with `BELTRAMI_UPDATE_OPENAPI=1 cargo test --release openapi`).

use utoipa::OpenApi;

use super::dto::{AreaName, CurvatureResult, FormatName, Health, JobView};
use super::routes;
use crate::service::jobs::{JobKind, JobStatus};
use crate::service::problem::ProblemSchema;

#[derive(OpenApi)]
#[openapi(
    info(
        title = "Beltrami",
        description = "Discrete differential-geometry operators of Meyer, Desbrun, Schröder and Barr (2002) as a service: per-vertex mean, Gaussian and principal curvatures, principal directions, normals, mean curvature normals and mixed areas of triangle meshes (OBJ, PLY, STL, OFF, JSON, glTF), their smoothing by implicit and anisotropic curvature flows, and the same operators on fields (PNG images, NumPy arrays, complexes in R^n) with Beltrami-flow denoising. Errors are RFC 9457 `application/problem+json`.",
        license(name = "MIT OR Apache-2.0", identifier = "MIT OR Apache-2.0"),
    ),
    paths(
        routes::post_curvature,
        routes::post_smooth,
        routes::post_field_curvature,
        routes::post_field_smooth,
        routes::get_job,
        routes::delete_job,
        routes::get_result,
        routes::healthz,
        routes::readyz,
        routes::metrics_text,
        routes::openapi_json,
        routes::docs_page,
    ),
    components(schemas(
        ProblemSchema, JobView, JobStatus, JobKind, Health, CurvatureResult, FormatName, AreaName,
        routes::CurvatureMeshJson
    )),
    tags(
        (name = "curvature", description = "Per-vertex curvature of triangle meshes"),
        (name = "smoothing", description = "Implicit mean curvature flow and the anisotropic, feature-preserving flow (section 6.3)"),
        (name = "fields", description = "Fields as manifolds (section 7): curvature and Beltrami-flow denoising of images, volumes and complexes in R^n"),
        (name = "jobs", description = "Asynchronous jobs: state, result, cancellation"),
        (name = "service", description = "Health, readiness, metrics, this document and its HTML rendering at /docs"),
    )
)]
pub struct ApiDoc;

/// The document as served: pretty JSON with a final newline.
pub fn document() -> String {
    let mut s = ApiDoc::openapi()
        .to_pretty_json()
        .expect("the OpenAPI document serialises");
    s.push('\n');
    s
}

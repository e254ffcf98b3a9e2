//! The OpenAPI 3.1 document, derived from the handlers' annotations, and its route: it is
//! served at `/openapi.json` and committed as `openapi/openapi.json`; a test fails when they
//! differ (regenerate with `BELTRAMI_UPDATE_OPENAPI=1 cargo test --release openapi`).

use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use utoipa::OpenApi;

use super::dto::{AreaName, CurvatureMeshJson, CurvatureResult, FormatName, Health, JobView};
use super::routes::{curvature, fields, jobs, meta, operators, smooth, viewer};
use crate::service::jobs::{JobKind, JobStatus};
use crate::service::problem::ProblemSchema;

#[derive(OpenApi)]
#[openapi(
    info(
        title = "Beltrami",
        description = "Discrete differential-geometry operators of Meyer, Desbrun, Schröder and \
                       Barr (2002) as a service: per-vertex mean, Gaussian and principal \
                       curvatures, principal directions, normals, mean curvature normals and \
                       mixed areas of triangle meshes (OBJ, PLY, STL, OFF, JSON, glTF), their \
                       smoothing by implicit and anisotropic curvature flows, and the same \
                       operators on fields (PNG images, NumPy arrays, complexes in R^n) with \
                       Beltrami-flow denoising. Errors are RFC 9457 `application/problem+json`.",
        license(name = "MIT OR Apache-2.0", identifier = "MIT OR Apache-2.0"),
    ),
    paths(
        curvature::post_curvature,
        smooth::post_smooth,
        fields::post_field_curvature,
        fields::post_field_smooth,
        operators::post_operators,
        jobs::get_job,
        jobs::delete_job,
        jobs::get_result,
        meta::healthz,
        meta::readyz,
        meta::metrics_text,
        openapi_json,
        meta::docs_page,
        viewer::root,
        viewer::viewer_page,
        viewer::viewer_file,
    ),
    components(
        schemas(
            ProblemSchema, JobView, JobStatus, JobKind, Health, CurvatureResult, FormatName,
            AreaName, CurvatureMeshJson
        )
    ),
    tags(
        (name = "curvature", description = "Per-vertex curvature of triangle meshes"),
        (
            name = "smoothing",
            description = "Implicit mean curvature flow and the anisotropic, feature-preserving \
                           flow (section 6.3)"
        ),
        (
            name = "fields",
            description = "Fields as manifolds (section 7): curvature and Beltrami-flow denoising \
                           of images, volumes and complexes in R^n"
        ),
        (
            name = "operators",
            description = "The cotangent stiffness and mass matrices as data (scipy .npz, \
                           MatrixMarket, JSON)"
        ),
        (name = "jobs", description = "Asynchronous jobs: state, result, cancellation"),
        (
            name = "service",
            description = "Health, readiness, metrics, this document and its HTML rendering at \
                           /docs, the browser viewer at /viewer and the index at /"
        ),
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

/// This document (OpenAPI 3.1), byte-identical to `openapi/openapi.json` in the repository.
#[utoipa::path(
    get,
    path = "/openapi.json",
    tag = "service",
    responses(
        (status = 200, description = "The OpenAPI document", content_type = "application/json"),
    )
)]
pub async fn openapi_json() -> Response {
    let mut response = document().into_response();
    response.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    response
}

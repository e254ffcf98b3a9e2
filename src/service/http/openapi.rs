//! The OpenAPI 3.1 document, derived from the handlers' annotations, and the two routes read
//! from it: `/openapi.json` (committed as `openapi/openapi.json`; a test fails when they differ,
//! regenerate with `BELTRAMI_UPDATE_OPENAPI=1 cargo test --release openapi`) and `GET /`, a
//! redirect to the viewer for a browser (`Accept` naming `text/html`), else a JSON index of
//! the document's routes. They live here, not in `routes/`, because the document lists every
//! route: a route that read it from there would import its own importer.

use std::sync::LazyLock;

use axum::Json;
use axum::http::{HeaderMap, HeaderValue, header};
use axum::response::{IntoResponse, Redirect, Response};
use serde_json::{Value, json};
use utoipa::openapi::request_body::{RequestBody, RequestBodyBuilder};
use utoipa::openapi::{Content, Header, HeaderBuilder, Ref, RefOr, Required};
use utoipa::{Modify, OpenApi, PartialSchema, ToSchema};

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
    modifiers(&SharedJobParts),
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
        root,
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

/// The parts of the job routes' documents that several routes share, written once here and
/// added to the document after the annotations: each route's request body (a mesh or a field
/// upload, with the route's own description) and the headers of its 200.
struct SharedJobParts;

/// What a job route's request body takes, with the route's description of it.
enum Upload {
    /// A mesh in any format: [`MESH_UPLOAD_TYPES`] or a [`CurvatureMeshJson`].
    Mesh(&'static str),
    /// A field: [`FIELD_UPLOAD_TYPES`].
    Field(&'static str),
}

/// The job routes: path, request body, and whether its 200 may carry `Beltrami-Missing-Images`
/// (a GLB of a glTF upload).
const JOB_ROUTES: [(&str, Upload, bool); 5] = [
    ("/v1/curvature", Upload::Mesh(curvature::UPLOAD), true),
    ("/v1/smooth", Upload::Mesh(smooth::UPLOAD), true),
    ("/v1/operators", Upload::Mesh(operators::UPLOAD), false),
    (
        "/v1/fields/curvature",
        Upload::Field(fields::CURVATURE_UPLOAD),
        false,
    ),
    (
        "/v1/fields/smooth",
        Upload::Field(fields::SMOOTH_UPLOAD),
        false,
    ),
];

/// The media types of a mesh upload besides `application/json`: each format's own, a form
/// (`multipart/form-data`: one mesh file, or a `.gltf` with its external files) and bytes to
/// sniff.
const MESH_UPLOAD_TYPES: [&str; 8] = [
    "model/obj",
    "application/ply",
    "model/stl",
    "model/x-off",
    "model/gltf-binary",
    "model/gltf+json",
    "multipart/form-data",
    "application/octet-stream",
];

/// The media types of a field upload: a PNG, a `.npy`, a JSON complex, or bytes to sniff.
const FIELD_UPLOAD_TYPES: [&str; 4] = [
    "image/png",
    "application/x-npy",
    "application/json",
    "application/octet-stream",
];

/// The `Content-Location` of every job route's 200 (`routes::answer` writes it).
const CONTENT_LOCATION: &str =
    "`/v1/jobs/{id}/result`, where the same result can be fetched again until it expires";

/// `Beltrami-Missing-Images` (`routes::MISSING_IMAGES_HEADER`) of a GLB result.
const MISSING_IMAGES: &str = "GLB of a glTF upload only, when images it references were not \
                              uploaded: their URIs as a structured-field list of strings \
                              (`\"textures/duck.png\", \"sky.png\"`). Each is a 1 x 1 white \
                              PNG in the GLB, which lists them in \
                              `asset.extras.beltrami_missing_images`";

impl Upload {
    /// The request body. A mesh upload is marked required, as utoipa marks a body with a typed
    /// content (the JSON mesh's schema); a field upload, untyped, is not.
    fn request_body(&self) -> RequestBody {
        let untyped = |media_types: &[&str], description| {
            media_types.iter().fold(
                RequestBodyBuilder::new().description(Some(description)),
                |body, media_type| body.content(*media_type, Content::default()),
            )
        };
        match *self {
            Upload::Mesh(description) => {
                let json_mesh = Ref::from_schema_name(CurvatureMeshJson::name());
                untyped(&MESH_UPLOAD_TYPES, description)
                    .content("application/json", Content::new(Some(json_mesh)))
                    .required(Some(Required::True))
                    .build()
            }
            Upload::Field(description) => untyped(&FIELD_UPLOAD_TYPES, description).build(),
        }
    }
}

/// A string-valued response header.
fn string_header(description: &str) -> RefOr<Header> {
    let header = HeaderBuilder::new()
        .schema(Some(String::schema()))
        .description(Some(description))
        .build();
    RefOr::T(header)
}

impl Modify for SharedJobParts {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        for (path, upload, missing_images) in &JOB_ROUTES {
            let operation = openapi
                .paths
                .paths
                .get_mut(*path)
                .and_then(|item| item.post.as_mut())
                .unwrap_or_else(|| panic!("{path} is a POST route of the document"));
            operation.request_body = Some(RefOr::T(upload.request_body()));
            let Some(RefOr::T(ok)) = operation.responses.responses.get_mut("200") else {
                panic!("{path} documents its 200 inline");
            };
            ok.headers
                .insert("Content-Location".into(), string_header(CONTENT_LOCATION));
            if *missing_images {
                ok.headers.insert(
                    "Beltrami-Missing-Images".into(),
                    string_header(MISSING_IMAGES),
                );
            }
        }
    }
}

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

/// Whether `Accept` names `text/html` itself (browsers do; `*/*` alone, as curl sends, does
/// not) with a non-zero q-value.
fn wants_html(headers: &HeaderMap) -> bool {
    headers
        .get_all(header::ACCEPT)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|range| {
            let mut parts = range.split(';');
            let media = parts.next().unwrap_or("").trim();
            let refused = parts.any(|p| {
                p.trim()
                    .strip_prefix("q=")
                    .and_then(|q| q.trim().parse::<f32>().ok())
                    .is_some_and(|q| q <= 0.0)
            });
            media.eq_ignore_ascii_case("text/html") && !refused
        })
}

/// The index an API client gets at `/`: the service's name and version, where its
/// documentation and viewer are, and every route of the OpenAPI document with its summary.
static ROOT_INDEX: LazyLock<Value> = LazyLock::new(|| {
    let doc: Value = serde_json::from_str(&document()).expect("the document is JSON");
    let mut routes = Vec::new();
    for (path, item) in doc["paths"].as_object().into_iter().flatten() {
        for (method, operation) in item.as_object().into_iter().flatten() {
            let summary = operation["summary"].as_str().unwrap_or("");
            routes.push(json!({
                "method": method.to_ascii_uppercase(),
                "path": path,
                "summary": summary.split_whitespace().collect::<Vec<_>>().join(" "),
            }));
        }
    }
    json!({
        "name": "beltrami",
        "version": env!("CARGO_PKG_VERSION"),
        "openapi": "/openapi.json",
        "docs": "/docs",
        "viewer": "/viewer",
        "routes": routes,
    })
});

/// The root: a browser is sent to the viewer, an API client gets an index of the routes.
///
/// With an `Accept` that names `text/html` (what browsers send): 303 to `/viewer`. Otherwise
/// (`*/*`, `application/json`, none): `{"name", "version", "openapi", "docs", "viewer",
/// "routes": [{"method", "path", "summary"}]}`, the routes of the OpenAPI document.
#[utoipa::path(
    get,
    path = "/",
    tag = "service",
    responses(
        (
            status = 200,
            description = "The index of the routes (API clients)",
            content_type = "application/json"
        ),
        (
            status = 303,
            description = "A browser (`Accept: text/html`): to the viewer",
            headers(("Location" = String, description = "`/viewer`"))
        ),
    )
)]
pub async fn root(headers: HeaderMap) -> Response {
    if wants_html(&headers) {
        let mut r = Redirect::to("/viewer").into_response();
        r.headers_mut()
            .insert(header::VARY, HeaderValue::from_static("accept"));
        r
    } else {
        let mut r = Json(&*ROOT_INDEX).into_response();
        r.headers_mut()
            .insert(header::VARY, HeaderValue::from_static("accept"));
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn accept(value: &str) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert(header::ACCEPT, HeaderValue::from_str(value).unwrap());
        h
    }

    /// A new job route (one answering 202) gets its upload body and `Content-Location` only
    /// from a row of [`JOB_ROUTES`].
    #[test]
    fn every_job_route_has_its_row() {
        let document = ApiDoc::openapi();
        for (path, item) in &document.paths.paths {
            let Some(operation) = &item.post else {
                continue;
            };
            if operation.responses.responses.contains_key("202") {
                let row = JOB_ROUTES.iter().find(|(route, ..)| route == path);
                assert!(
                    row.is_some(),
                    "{path} answers 202 but has no row in JOB_ROUTES"
                );
            }
        }
    }

    #[test]
    fn browsers_want_html_and_api_clients_do_not() {
        let browser = "text/html,application/xhtml+xml,application/xml;q=0.9,*/*;q=0.8";
        assert!(wants_html(&accept(browser)));
        assert!(wants_html(&accept("TEXT/HTML")));
        for api_client in ["*/*", "application/json", "text/*", "text/html;q=0", ""] {
            assert!(!wants_html(&accept(api_client)), "{api_client:?}");
        }
        assert!(!wants_html(&HeaderMap::new()));
    }
}

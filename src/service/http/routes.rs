//! The handlers.

use std::collections::HashMap;
use std::sync::Arc;

use axum::Json;
use axum::body::Bytes;
use axum::extract::{FromRequest, Multipart, Path, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

use super::AppState;
use super::dto::{
    CurvatureQuery, CurvatureResult, FieldCurvatureQuery, FieldSmoothQuery, Health, JobView,
    SmoothQuery,
};
use super::negotiate::{
    FormatChoice, Preferences, choose_complex_representation, choose_field_format,
    choose_field_representation, choose_format, choose_representation,
    choose_smooth_representation, field_curvature_params, field_smooth_params, job_params,
    preferences, query_parameters, smooth_params, unrecognised,
};
use crate::formats::{MeshFormat, sniff::sniff};
use crate::pipeline::{Input, Output, Representation, Resources, Task, render};
use crate::service::jobs::{
    JobKind, JobManager, JobSnapshot, JobStatus, Lookup, SHUTDOWN_RETRY_AFTER_S, shutting_down,
};
use crate::service::problem::{Problem, ProblemSchema};

fn job_location(id: &str) -> String {
    format!("/v1/jobs/{id}")
}

fn header_value(s: &str) -> HeaderValue {
    HeaderValue::from_str(s).unwrap_or_else(|_| HeaderValue::from_static("invalid"))
}

fn gone(id: &str) -> Problem {
    Problem::new(
        StatusCode::GONE,
        "job-expired",
        "Job expired",
        format!("job {id} finished and its result was removed after the retention time"),
    )
}

fn unknown(id: &str) -> Problem {
    Problem::not_found(format!("there is no job {id}"))
}

/// Reads the body: the raw bytes, or for `multipart/form-data` the glTF document part and the
/// other parts by file name.
async fn read_upload(
    request: Request,
    choice: FormatChoice,
    limit: usize,
) -> Result<Input, Problem> {
    if choice == FormatChoice::Multipart {
        let mut multipart = Multipart::from_request(request, &()).await.map_err(|e| {
            Problem::new(
                StatusCode::BAD_REQUEST,
                "invalid-mesh",
                "Invalid mesh",
                e.body_text(),
            )
        })?;
        let mut document: Option<(MeshFormat, Bytes)> = None;
        let mut resources = Resources::new();
        let mut others: Vec<(Option<String>, Bytes)> = Vec::new();
        loop {
            let field = match multipart.next_field().await {
                Ok(Some(f)) => f,
                Ok(None) => break,
                Err(e) => return Err(multipart_error(e.status(), e.body_text(), limit)),
            };
            let file_name = field.file_name().map(str::to_string);
            let name = field.name().map(str::to_string);
            let content_type = field.content_type().map(str::to_ascii_lowercase);
            let bytes = field
                .bytes()
                .await
                .map_err(|e| multipart_error(e.status(), e.body_text(), limit))?;
            let lower = file_name.as_deref().unwrap_or("").to_ascii_lowercase();
            let doc_format =
                if content_type.as_deref() == Some("model/gltf+json") || lower.ends_with(".gltf") {
                    Some(MeshFormat::Gltf)
                } else if content_type.as_deref() == Some("model/gltf-binary")
                    || lower.ends_with(".glb")
                {
                    Some(MeshFormat::Glb)
                } else {
                    None
                };
            match (doc_format, &document) {
                (Some(f), None) => document = Some((f, bytes)),
                _ => {
                    if let Some(n) = &file_name {
                        resources.insert(n.clone(), bytes.to_vec());
                    }
                    if let Some(n) = &name {
                        resources.entry(n.clone()).or_insert_with(|| bytes.to_vec());
                    }
                    others.push((file_name, bytes));
                }
            }
        }
        let (format, body) = match document {
            Some(d) => d,
            None => {
                // No part is marked as glTF: take the first part that sniffs as one.
                let found = others.iter().find_map(|(_, b)| match sniff(b) {
                    Some(f @ (MeshFormat::Gltf | MeshFormat::Glb)) => Some((f, b.clone())),
                    _ => None,
                });
                found.ok_or_else(|| {
                    Problem::new(
                        StatusCode::BAD_REQUEST,
                        "invalid-mesh",
                        "Invalid mesh",
                        "a multipart upload needs a glTF part (a .gltf or .glb file name, or \
                         Content-Type model/gltf+json); its other parts are the files it names by uri",
                    )
                })?
            }
        };
        return Ok(Input {
            body,
            format,
            resources: Arc::new(resources),
        });
    }
    let body = Bytes::from_request(request, &()).await.map_err(|e| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            Problem::payload_too_large(limit)
        } else {
            Problem::new(
                StatusCode::BAD_REQUEST,
                "invalid-mesh",
                "Invalid mesh",
                e.body_text(),
            )
        }
    })?;
    let format = match choice {
        FormatChoice::Known(f) => {
            // A glTF JSON document sent as application/json is still glTF.
            if f == MeshFormat::Json && sniff(&body) == Some(MeshFormat::Gltf) {
                MeshFormat::Gltf
            } else {
                f
            }
        }
        _ => sniff(&body).ok_or_else(unrecognised)?,
    };
    Ok(Input {
        body,
        format,
        resources: Arc::new(HashMap::new()),
    })
}

fn multipart_error(status: StatusCode, text: String, limit: usize) -> Problem {
    if status == StatusCode::PAYLOAD_TOO_LARGE {
        Problem::payload_too_large(limit)
    } else {
        Problem::new(
            StatusCode::BAD_REQUEST,
            "invalid-mesh",
            "Invalid mesh",
            format!("malformed multipart body: {text}"),
        )
    }
}

/// Renders a finished job's result as `Accept` asks (negotiated again with the result known:
/// a JSON body on a mesh route may turn out to be a complex in R^n), or the problem that
/// explains why there is none.
async fn result_response(state: &AppState, snapshot: JobSnapshot, headers: &HeaderMap) -> Response {
    match snapshot.status {
        JobStatus::Queued | JobStatus::Running => Problem::new(
            StatusCode::CONFLICT,
            "result-not-ready",
            "Result not ready",
            format!(
                "job {} is {}; poll {} until it finishes",
                snapshot.id,
                status_name(snapshot.status),
                job_location(&snapshot.id)
            ),
        )
        .retry_after(1)
        .into_response(),
        JobStatus::Failed => snapshot
            .error
            .unwrap_or_else(|| Problem::internal("the job failed"))
            .into_response(),
        JobStatus::Cancelled => {
            if state.jobs.is_draining() {
                Problem::new(
                    StatusCode::SERVICE_UNAVAILABLE,
                    "shutting-down",
                    "Shutting down",
                    format!(
                        "job {} was cancelled because the server is shutting down",
                        snapshot.id
                    ),
                )
                .retry_after(SHUTDOWN_RETRY_AFTER_S)
                .into_response()
            } else {
                Problem::new(
                    StatusCode::CONFLICT,
                    "job-cancelled",
                    "Job cancelled",
                    format!("job {} was cancelled; it has no result", snapshot.id),
                )
                .into_response()
            }
        }
        JobStatus::Succeeded => {
            let Some(output) = snapshot.output else {
                return Problem::internal("the job has no stored result").into_response();
            };
            let representation = match job_representation(headers, &snapshot.params, Some(&output))
            {
                Ok(r) => r,
                Err(p) => return p.into_response(),
            };
            let params = snapshot.params;
            let rendered = state
                .jobs
                .on_pool(move || render(&output, &params, representation))
                .await;
            match rendered.and_then(|r| r.map_err(Problem::from)) {
                Ok(bytes) => {
                    let mut response = (StatusCode::OK, bytes).into_response();
                    let h = response.headers_mut();
                    h.insert(
                        header::CONTENT_TYPE,
                        HeaderValue::from_static(representation.media_type()),
                    );
                    h.insert(
                        header::CONTENT_LOCATION,
                        header_value(&format!("/v1/jobs/{}/result", snapshot.id)),
                    );
                    h.insert(header::VARY, HeaderValue::from_static("accept"));
                    response
                }
                Err(p) => p.into_response(),
            }
        }
    }
}

fn status_name(s: JobStatus) -> &'static str {
    match s {
        JobStatus::Queued => "queued",
        JobStatus::Running => "running",
        JobStatus::Succeeded => "succeeded",
        JobStatus::Failed => "failed",
        JobStatus::Cancelled => "cancelled",
    }
}

fn accepted(snapshot: &JobSnapshot, preference_applied: bool) -> Response {
    let mut response =
        (StatusCode::ACCEPTED, Json(JobView::from_snapshot(snapshot))).into_response();
    let h = response.headers_mut();
    h.insert(header::LOCATION, header_value(&job_location(&snapshot.id)));
    h.insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
    if preference_applied {
        h.insert(
            "preference-applied",
            HeaderValue::from_static("respond-async"),
        );
    }
    response
}

/// Curvature of a triangle mesh.
///
/// The body is the mesh (raw bytes; a glTF with external files as `multipart/form-data`). By
/// default the request waits for the result up to the server's default wait (30 s unless
/// configured) and answers 200; if the job is not done by then, or with
/// `Prefer: respond-async`, it answers 202 with `Location: /v1/jobs/{id}`. `Prefer: wait=N`
/// sets the wait in seconds (capped by the server's maximum). For glTF input, each glTF mesh is
/// analysed separately (welded within the mesh, across its primitives); the JSON result
/// concatenates all meshes' vertices in document order (accessor order, primitives in document
/// order) and lists where each mesh starts in `meshes`; `model/gltf-binary` returns the input
/// document with the values added as custom attributes (`_MEAN_CURVATURE`, ...) and a
/// false-colour `COLOR_0`. Other inputs asking for GLB get a minimal GLB of the mesh. A GLB
/// cannot carry NaN (glTF forbids NaN and infinity in accessors), so undefined values are
/// written as 0 there, and an attribute with any undefined vertex in a mesh gets a companion
/// `_<NAME>_VALID` attribute (UNSIGNED_BYTE scalar, 1 where defined, 0 where not; e.g.
/// `_MEAN_CURVATURE_VALID`) on that mesh's primitives.
/// `application/x-npz` has one array per quantity named like the JSON field
/// (`mean_curvature.npy`, ...); for a glTF with several meshes it has one set per mesh, named
/// `mesh{i}/{quantity}.npy` with `i` the glTF mesh index (`numpy.load(f)["mesh0/k1"]`), each
/// array in that mesh's vertex order (the slice the JSON result's `meshes[...]` describes).
///
/// A JSON mesh whose rows have a length n != 3 (a 2-manifold in R^n) or with `tets` (a
/// tetrahedral 3-manifold in R^n) is computed as `/v1/fields/curvature` computes it (section
/// 7): the answer is that route's document for the complex plus the fields of this result that
/// R^n defines (`face_count`, `mean_curvature` = the length of the mean curvature vector, |K|/2
/// on triangles and |K|/3 on tetrahedra, unsigned since the normal space in R^n has no
/// orientation; `mixed_area`, `quantities`, a `summary` with the same names); `normals`, `k1`,
/// `k2` and the principal directions are absent (see `CurvatureResult`). It is never welded.
/// JSON and `application/x-npz` (arrays of shape (V,) or (V, n)) are offered; GLB cannot hold
/// points in R^n or tetrahedra, so `model/gltf-binary` is a 406 (also from
/// `/v1/jobs/{id}/result`: the body is read after `Accept` is checked against this route's
/// offers).
#[utoipa::path(
    post,
    path = "/v1/curvature",
    tag = "curvature",
    params(
        CurvatureQuery,
        ("Prefer" = Option<String>, Header, description = "RFC 7240: `respond-async` (answer 202 at once) and/or `wait=N` (seconds to wait for the result before answering 202)", example = "wait=10"),
        ("Accept" = Option<String>, Header, description = "Result representation: `application/json` (default), `application/x-npz` (one array per quantity, float64 with NaN where undefined; `mesh{i}/{quantity}` per mesh for a glTF with several meshes) or `model/gltf-binary` (undefined values written as 0, flagged by a uint8 `_<NAME>_VALID` attribute: glTF forbids NaN). Wildcards (`application/*`, `*/*`) and q-values are honoured. A JSON complex in R^n or of tetrahedra is offered as `application/json` and `application/x-npz` only (`model/gltf-binary` alone is then a 406 with `supported`)"),
    ),
    request_body(
        description = "The mesh. Format from `Content-Type`, `?format=`, or sniffed. A `.gltf` body may only use `data:` URIs; with external buffers or images send `multipart/form-data` with the `.gltf` part (file name `*.gltf` or Content-Type `model/gltf+json`) and each referenced file as a part whose file name is the URI. A JSON mesh may have rows of any length n >= 2 (a 2-manifold in R^n) and `tets` instead of `faces` (a 3-manifold in R^n, n >= 3): anything but triangles in R^3 is computed by the nD operators of section 7.",
        content(
            ("model/obj"), ("application/ply"), ("model/stl"), ("model/x-off"),
            ("model/gltf-binary"), ("model/gltf+json"),
            (CurvatureMeshJson = "application/json"),
            ("multipart/form-data"), ("application/octet-stream"),
        )
    ),
    responses(
        (status = 200, description = "The result, as chosen by `Accept`", headers(("Content-Location" = String, description = "`/v1/jobs/{id}/result`, where the same result can be fetched again until it expires")), content(
            (CurvatureResult = "application/json"),
            ("application/x-npz"),
            ("model/gltf-binary"),
        )),
        (status = 202, description = "Accepted: poll the job", body = JobView, headers(
            ("Location" = String, description = "`/v1/jobs/{id}`"),
            ("Retry-After" = u64, description = "Seconds until the next poll is useful"),
            ("Preference-Applied" = String, description = "`respond-async` when it was asked for"),
        )),
        (status = 400, description = "Malformed mesh (`invalid-mesh`, with `line`/`offset`/element) or bad parameter (`invalid-parameter`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 406, description = "No acceptable representation (`not-acceptable`, with `supported`; a JSON complex in R^n or of tetrahedra asked for as `model/gltf-binary`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 408, description = "The body did not arrive within `body_read_timeout_s` (`request-timeout`, with `limit_s`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 413, description = "Body, vertex or face count over the configured limit (`limit-exceeded`, with `limit`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 415, description = "Unknown Content-Type or unrecognised bytes (`unsupported-media-type`, with `tried` or `supported`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 422, description = "Well-formed but unusable mesh: `index-out-of-range`, `non-finite-coordinate`, `repeated-vertex`, `empty-mesh`, `unsupported-feature`, `unsupported-shape` (a JSON complex's dimension); for a JSON complex in R^n or of tetrahedra also `undefined-quantity` (a `quantities` entry R^n does not define, with `quantity`, `dimension`, `manifold_dimension`) and `unsupported-parameter` (`weld` as a distance, with `parameter`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 503, description = "Queue full (`queue-full`) or shutting down (`shutting-down`); see `Retry-After`", body = ProblemSchema, content_type = "application/problem+json", headers(("Retry-After" = u64, description = "Seconds"))),
    )
)]
pub async fn post_curvature(
    State(state): State<AppState>,
    request: Request,
) -> Result<Response, Problem> {
    run_job(
        state,
        request,
        JobKind::Curvature,
        |query| job_params(query).map(Task::Curvature),
        |headers, _| choose_representation(headers),
    )
    .await
}

/// The shared body of the job routes: parse the parameters (`params`) and the wanted
/// representation (`represent`, which may depend on the upload's format), read the upload,
/// queue the job, then wait for it or answer 202.
async fn run_job(
    state: AppState,
    request: Request,
    kind: JobKind,
    params: impl FnOnce(&[(String, String)]) -> Result<Task, Problem>,
    represent: impl FnOnce(&HeaderMap, MeshFormat) -> Result<Representation, Problem>,
) -> Result<Response, Problem> {
    if state.jobs.is_draining() {
        return Err(shutting_down());
    }
    let query = query_parameters(request.uri())?;
    let headers: HeaderMap = request.headers().clone();
    let mut params = params(&query)?;
    let field_smooth = match &params {
        Task::FieldSmooth(_) => Some(true),
        Task::FieldCurvature(_) => Some(false),
        _ => None,
    };
    if let Some(smooth) = field_smooth {
        let prefs = preferences(&headers);
        let body = within_body_timeout(
            &state,
            read_field_body(request, state.config.body_limit_bytes),
        )
        .await?;
        let format = choose_field_format(&query, &headers, &body)?;
        match &mut params {
            Task::FieldSmooth(p) => p.input.format = format,
            Task::FieldCurvature(p) => p.input.format = format,
            _ => {}
        }
        choose_field_representation(&headers, smooth, format)?;
        let input = Input {
            body,
            format: MeshFormat::Json,
            resources: Arc::new(HashMap::new()),
        };
        return submit_and_answer(state, kind, input, params, prefs, &headers).await;
    }
    let query_format = query
        .iter()
        .find(|(k, _)| k == "format")
        .map(|(_, v)| v.as_str());
    let choice = choose_format(query_format, &headers)?;
    // A declared format already decides the representations on offer: refuse an
    // unacceptable Accept before reading the body.
    if let FormatChoice::Known(f) = choice {
        represent_check(&headers, f, &params)?;
    }
    let prefs = preferences(&headers);
    let input = within_body_timeout(
        &state,
        read_upload(request, choice, state.config.body_limit_bytes),
    )
    .await?;
    if let Task::Smooth(p) = &mut params {
        p.input_format = input.format;
    }
    // Refuse an unacceptable Accept before computing; the result's own negotiation
    // (`result_response`) may still refuse more once the body is parsed (a complex in R^n).
    represent(&headers, input.format)?;
    submit_and_answer(state, kind, input, params, prefs, &headers).await
}

/// Bounds the time a client may take to send its body (slow uploads hold a connection and a
/// growing buffer): past `body_read_timeout_s` the request is answered 408.
async fn within_body_timeout<T>(
    state: &AppState,
    read: impl Future<Output = Result<T, Problem>>,
) -> Result<T, Problem> {
    let limit = state.config.body_read_timeout();
    tokio::time::timeout(limit, read)
        .await
        .unwrap_or_else(|_| Err(Problem::body_timeout(limit.as_secs())))
}

/// Reads a field upload's bytes.
async fn read_field_body(request: Request, limit: usize) -> Result<Bytes, Problem> {
    Bytes::from_request(request, &()).await.map_err(|e| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            Problem::payload_too_large(limit)
        } else {
            Problem::new(
                StatusCode::BAD_REQUEST,
                "invalid-field",
                "Invalid field",
                e.body_text(),
            )
        }
    })
}

/// Queues the job, then waits for it or answers 202.
async fn submit_and_answer(
    state: AppState,
    kind: JobKind,
    input: Input,
    params: Task,
    prefs: Preferences,
    headers: &HeaderMap,
) -> Result<Response, Problem> {
    let id = state.jobs.submit(kind, input, params)?;
    // Until the client has the job's id (a 202's Location, or the result), a client that goes
    // away leaves a job nobody can fetch: cancel it rather than let it take a worker.
    let abandoned = CancelOnDrop {
        jobs: &state.jobs,
        id: (!prefs.respond_async).then_some(id.as_str()),
    };
    if prefs.respond_async {
        return match state.jobs.get(&id) {
            Lookup::Found(s) => Ok(accepted(&s, true)),
            Lookup::Expired => Err(gone(&id)),
            Lookup::NotFound => Err(unknown(&id)),
        };
    }
    let wait = prefs
        .wait
        .unwrap_or(state.config.default_wait())
        .min(state.config.max_wait());
    let snapshot = state.jobs.wait(&id, wait).await;
    abandoned.disarm();
    let snapshot = match snapshot {
        Lookup::Found(s) => s,
        Lookup::Expired => return Err(gone(&id)),
        Lookup::NotFound => return Err(unknown(&id)),
    };
    if !snapshot.status.is_finished() {
        return Ok(accepted(&snapshot, false));
    }
    Ok(result_response(&state, snapshot, headers).await)
}

/// The representation a job's result is rendered as, from `Accept`, the job's kind and, once
/// it has one, its result (`None` before: the route's own offers).
fn job_representation(
    headers: &HeaderMap,
    params: &Task,
    output: Option<&Output>,
) -> Result<Representation, Problem> {
    match (params, output) {
        (Task::Curvature(_), Some(Output::ComplexCurvature(_))) => {
            return choose_complex_representation(headers, false);
        }
        (Task::Smooth(_), Some(Output::Field(_))) => {
            return choose_complex_representation(headers, true);
        }
        _ => {}
    }
    match params {
        Task::Curvature(_) => choose_representation(headers),
        Task::Smooth(p) => choose_smooth_representation(headers, p.input_format),
        Task::FieldCurvature(p) => choose_field_representation(headers, false, p.input.format),
        Task::FieldSmooth(p) => choose_field_representation(headers, true, p.input.format),
    }
}

fn represent_check(headers: &HeaderMap, format: MeshFormat, params: &Task) -> Result<(), Problem> {
    match params {
        Task::Curvature(_) => choose_representation(headers).map(|_| ()),
        Task::Smooth(_) => choose_smooth_representation(headers, format).map(|_| ()),
        Task::FieldCurvature(_) | Task::FieldSmooth(_) => Ok(()),
    }
}

/// Smoothing of a triangle mesh (Meyer et al. 2002, section 6.3).
///
/// `method=implicit` (default) integrates mean curvature flow by backward Euler
/// (`(M + dt L) x' = M x`, implicit fairing); `method=anisotropic` the paper's
/// curvature-weighted flow, which smooths flat noisy regions isotropically, edges only along
/// their length and keeps corners. Each mesh is welded first (`weld`), so copies of a vertex
/// move together and seams never open; results come back for every input vertex in input
/// order. Lengths are relative to the input's mean edge length `h`: the time step is in units
/// of `h^2`, the threshold in units of `1 / h`, so the same parameters act the same at any
/// scale. Answers like `/v1/curvature`: it waits for the result, or answers 202 with a job.
///
/// A JSON mesh in R^n (rows of length n != 3) or with `tets` is smoothed by the isotropic nD
/// flow of section 7 (`method=implicit`, the default: backward Euler of the mean curvature flow
/// in R^n, `(M + dt L) x' = M x`, every coordinate moving), with `steps` and `time_step` as
/// here (`h` its mean edge length), `rebuild_operator` and `solver`; it is not welded, keeps no
/// volume and holds no boundary (`preserve_volume` and `fix_boundary` are ignored). The
/// answer is the JSON complex with the new coordinates (rows of length n, the same `faces` or
/// `tets`); any `Accept` but JSON is a 406. `method=anisotropic` (section 6.3 needs k1, k2 of
/// a surface in R^3) is a 422 `unsupported-parameter` pointing to
/// `/v1/fields/smooth?method=anisotropic` (the section 7 edge-stopping flow), and so is any
/// anisotropic-only parameter off its default or `weld` as a distance.
#[utoipa::path(
    post,
    path = "/v1/smooth",
    tag = "smoothing",
    params(
        SmoothQuery,
        ("Prefer" = Option<String>, Header, description = "RFC 7240: `respond-async` and/or `wait=N` (seconds), as for /v1/curvature", example = "wait=10"),
        ("Accept" = Option<String>, Header, description = "Result format: `model/gltf-binary` (default; a glTF input keeps scenes, nodes, materials, textures, UVs, skins, morph targets, extensions and vertex order, with only POSITION, NORMAL and TANGENT rewritten), or for a non-glTF input any mesh format by its media type: `model/obj`, `application/ply` (binary little endian, double coordinates), `model/stl` (binary), `model/x-off`, `application/json` (the JSON mesh of api.md). Wildcards and q-values are honoured: `*/*` and `model/*` give GLB, `application/*` PLY. A JSON complex in R^n or of tetrahedra comes back as `application/json` only (the default for it; anything else is a 406 with `supported`)"),
    ),
    request_body(
        description = "The mesh, as for /v1/curvature (a JSON complex in R^n or of tetrahedra too).",
        content(
            ("model/obj"), ("application/ply"), ("model/stl"), ("model/x-off"),
            ("model/gltf-binary"), ("model/gltf+json"),
            (CurvatureMeshJson = "application/json"),
            ("multipart/form-data"), ("application/octet-stream"),
        )
    ),
    responses(
        (status = 200, description = "The smoothed mesh, as chosen by `Accept`", headers(("Content-Location" = String, description = "`/v1/jobs/{id}/result`")), content(
            ("model/gltf-binary"), ("model/obj"), ("application/ply"), ("model/stl"), ("model/x-off"), ("application/json"),
        )),
        (status = 202, description = "Accepted: poll the job", body = JobView, headers(
            ("Location" = String, description = "`/v1/jobs/{id}`"),
            ("Retry-After" = u64, description = "Seconds until the next poll is useful"),
            ("Preference-Applied" = String, description = "`respond-async` when it was asked for"),
        )),
        (status = 400, description = "Malformed mesh (`invalid-mesh`) or bad parameter (`invalid-parameter`, naming it)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 406, description = "No acceptable representation (`not-acceptable`; for a JSON complex in R^n or of tetrahedra anything but `application/json`, with `supported`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 408, description = "The body did not arrive within `body_read_timeout_s` (`request-timeout`, with `limit_s`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 413, description = "Over a configured limit (`limit-exceeded`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 415, description = "Unknown Content-Type or unrecognised bytes (`unsupported-media-type`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 422, description = "Unusable mesh (`index-out-of-range`, `non-finite-coordinate`, `repeated-vertex`, `empty-mesh`, `degenerate-mesh`, `unsupported-shape`), a linear solve that broke down (`solver-failed`, with `step`), a result a format cannot hold (`unwritable-result`), or for a JSON complex in R^n or of tetrahedra a parameter it cannot honour (`unsupported-parameter`, with `parameter` and `dimension`; `method=anisotropic` also with `alternative`: `/v1/fields/smooth?method=anisotropic`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 503, description = "Queue full (`queue-full`) or shutting down (`shutting-down`); see `Retry-After`", body = ProblemSchema, content_type = "application/problem+json", headers(("Retry-After" = u64, description = "Seconds"))),
    )
)]
pub async fn post_smooth(
    State(state): State<AppState>,
    request: Request,
) -> Result<Response, Problem> {
    run_job(
        state,
        request,
        JobKind::Smooth,
        |query| smooth_params(query).map(Task::Smooth),
        choose_smooth_representation,
    )
    .await
}

/// Curvature of a field (Meyer et al. 2002, section 7.1-7.2): a PNG image or `.npy` array as
/// a grid complex (an image is a triangulated surface in R^(2+C), a volume a tetrahedralised
/// 3-manifold in R^(3+C)), or a JSON complex in R^n.
///
/// Per vertex (pixel or voxel in C order for grids, the file's order for JSON): `|K|` and the
/// mean curvature normal `K` in R^n, the Gaussian curvature and angle defect (surfaces), the
/// vertex area or volume, and the status (`boundary`, ... where a value is `null`). Answers
/// like `/v1/curvature`.
#[utoipa::path(
    post,
    path = "/v1/fields/curvature",
    tag = "fields",
    params(
        FieldCurvatureQuery,
        ("Prefer" = Option<String>, Header, description = "RFC 7240: `respond-async` and/or `wait=N` (seconds), as for /v1/curvature", example = "wait=10"),
        ("Accept" = Option<String>, Header, description = "`application/json` (default), or `application/x-npz`: one float64 array per quantity in the grid's shape, (V,) for a JSON complex (`mean_curvature_normal` with a last axis of n), NaN where undefined, and `vertex_flags` (uint16 status bits). Wildcards and q-values are honoured: `*/*` and `application/*` give JSON"),
    ),
    request_body(
        description = "A PNG (grey at 1, 2, 4, 8 or 16 bit; grey + alpha, RGB, RGBA at 8 or 16 bit; a `tRNS` colour key adds no channel; a palette is expanded to RGB, or RGBA with `tRNS`), a `.npy` of shape (H, W), (H, W, C), (D, H, W) or (D, H, W, C) in C order (f4, f8, u1, i1, u2, i2, u4, i4, u8, i8, b1; either endianness), or a JSON complex `{\"vertices\": [[x1, ..., xn], ...], \"faces\": [...]}` or `\"tets\"`. A PNG or `.npy` may have at most `--max-field-samples` samples (pixels or voxels) and `--max-field-values` values (samples x channels), checked from the header before decoding; a JSON complex counts against `--max-vertices` and `--max-faces`.",
        content(("image/png"), ("application/x-npy"), ("application/json"), ("application/octet-stream"))
    ),
    responses(
        (status = 200, description = "The per-vertex values", headers(("Content-Location" = String, description = "`/v1/jobs/{id}/result`")), content(("application/json"), ("application/x-npz"))),
        (status = 202, description = "Accepted: poll the job", body = JobView, headers(
            ("Location" = String, description = "`/v1/jobs/{id}`"),
            ("Retry-After" = u64, description = "Seconds until the next poll is useful"),
            ("Preference-Applied" = String, description = "`respond-async` when it was asked for"),
        )),
        (status = 400, description = "Malformed upload (`invalid-field`: not a PNG, truncated, bad `.npy` header; `invalid-mesh` for JSON) or bad parameter (`invalid-parameter`, naming it)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 406, description = "No acceptable representation (`not-acceptable`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 408, description = "The body did not arrive within `body_read_timeout_s` (`request-timeout`, with `limit_s`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 413, description = "Over a field limit (`limit-exceeded` with `limit_name` `max_field_samples` or `max_field_values`, its value `limit`, the field's `count`, `shape` and `channels`), the vertex or face limit (JSON) or the body limit (`limit-exceeded`, with `limit`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 415, description = "Unknown Content-Type or unrecognised bytes (`unsupported-media-type`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 422, description = "Unusable field: `non-finite-value` (with `index`, the flat C-order element), `unsupported-dtype` (with `dtype`), `unsupported-shape` (with `shape`), `unsupported-feature` (Fortran order), `index-out-of-range`, `repeated-vertex`, `non-finite-coordinate`, `empty-mesh`", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 503, description = "Queue full (`queue-full`) or shutting down (`shutting-down`); see `Retry-After`", body = ProblemSchema, content_type = "application/problem+json", headers(("Retry-After" = u64, description = "Seconds"))),
    )
)]
pub async fn post_field_curvature(
    State(state): State<AppState>,
    request: Request,
) -> Result<Response, Problem> {
    run_job(
        state,
        request,
        JobKind::FieldCurvature,
        |query| field_curvature_params(query).map(Task::FieldCurvature),
        |_, _| {
            Err(Problem::internal(
                "field jobs choose their representation themselves",
            ))
        },
    )
    .await
}

/// Denoising of a field by Beltrami flow (section 7.3): implicit mean curvature flow of the
/// field's complex with the grid coordinates fixed, so only the values move.
///
/// `method=isotropic` (default) is the area-minimising flow; `method=anisotropic` weights
/// each cell by an edge-stopping conductance, so that discontinuities are kept while each side
/// is smoothed. The result comes back in the input's format: PNG of the same size, colour
/// type and bit depth (rounded and clamped; a `tRNS` chunk as it came; a palette image as RGB
/// or RGBA); `.npy` of the same shape, dtype and endianness; a JSON complex with the new
/// coordinates. Answers like `/v1/curvature`.
#[utoipa::path(
    post,
    path = "/v1/fields/smooth",
    tag = "fields",
    params(
        FieldSmoothQuery,
        ("Prefer" = Option<String>, Header, description = "RFC 7240: `respond-async` and/or `wait=N` (seconds), as for /v1/curvature", example = "wait=10"),
        ("Accept" = Option<String>, Header, description = "The input's own media type (the default; the only one offered, also by a matching wildcard: `image/*` for a PNG, `application/*` for `.npy` or JSON, `*/*`)"),
    ),
    request_body(
        description = "As for /v1/fields/curvature.",
        content(("image/png"), ("application/x-npy"), ("application/json"), ("application/octet-stream"))
    ),
    responses(
        (status = 200, description = "The smoothed field in the input's format", headers(("Content-Location" = String, description = "`/v1/jobs/{id}/result`")), content(("image/png"), ("application/x-npy"), ("application/json"))),
        (status = 202, description = "Accepted: poll the job", body = JobView, headers(
            ("Location" = String, description = "`/v1/jobs/{id}`"),
            ("Retry-After" = u64, description = "Seconds until the next poll is useful"),
            ("Preference-Applied" = String, description = "`respond-async` when it was asked for"),
        )),
        (status = 400, description = "Malformed upload (`invalid-field`, `invalid-mesh`) or bad parameter (`invalid-parameter`, naming it)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 406, description = "No acceptable representation (`not-acceptable`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 408, description = "The body did not arrive within `body_read_timeout_s` (`request-timeout`, with `limit_s`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 413, description = "Over a field limit (`limit-exceeded` with `limit_name` `max_field_samples` or `max_field_values`, its value `limit`, the field's `count`, `shape` and `channels`), the vertex or face limit (JSON) or the body limit (`limit-exceeded`, with `limit`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 415, description = "Unknown Content-Type or unrecognised bytes (`unsupported-media-type`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 422, description = "Unusable field (as for /v1/fields/curvature) or a linear solve that broke down (`solver-failed`, with `step`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 503, description = "Queue full (`queue-full`) or shutting down (`shutting-down`); see `Retry-After`", body = ProblemSchema, content_type = "application/problem+json", headers(("Retry-After" = u64, description = "Seconds"))),
    )
)]
pub async fn post_field_smooth(
    State(state): State<AppState>,
    request: Request,
) -> Result<Response, Problem> {
    run_job(
        state,
        request,
        JobKind::FieldSmooth,
        |query| field_smooth_params(query).map(Task::FieldSmooth),
        |_, _| {
            Err(Problem::internal(
                "field jobs choose their representation themselves",
            ))
        },
    )
    .await
}

/// Cancels the job of a waiting `POST` whose handler is dropped before it answers (hyper drops
/// it when the client disconnects).
struct CancelOnDrop<'a> {
    jobs: &'a JobManager,
    id: Option<&'a str>,
}

impl CancelOnDrop<'_> {
    fn disarm(mut self) {
        self.id = None;
    }
}

impl Drop for CancelOnDrop<'_> {
    fn drop(&mut self) {
        if let Some(id) = self.id {
            tracing::info!(
                job = id,
                "client went away before the result; cancelling its job"
            );
            self.jobs.cancel(id);
        }
    }
}

/// A job's state.
#[utoipa::path(
    get,
    path = "/v1/jobs/{id}",
    tag = "jobs",
    params(("id" = String, Path, description = "Job id from the `Location` of a 202")),
    responses(
        (status = 200, description = "The job", body = JobView),
        (status = 404, description = "Unknown id (`not-found`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 410, description = "Expired (`job-expired`)", body = ProblemSchema, content_type = "application/problem+json"),
    )
)]
pub async fn get_job(State(state): State<AppState>, Path(id): Path<String>) -> Response {
    match state.jobs.get(&id) {
        Lookup::Found(s) => Json(JobView::from_snapshot(&s)).into_response(),
        Lookup::Expired => gone(&id).into_response(),
        Lookup::NotFound => unknown(&id).into_response(),
    }
}

/// A finished job's result: the same representation the synchronous call would have returned,
/// chosen with `Accept`.
#[utoipa::path(
    get,
    path = "/v1/jobs/{id}/result",
    tag = "jobs",
    params(
        ("id" = String, Path, description = "Job id"),
        ("Accept" = Option<String>, Header, description = "As for the POST that made the job: `application/json` (default), `application/x-npz` or `model/gltf-binary` for curvature (a JSON complex in R^n: JSON or `.npz`), the mesh formats for smoothing (a JSON complex: JSON), the field formats for field jobs"),
    ),
    responses(
        (status = 200, description = "The result", content(
            (CurvatureResult = "application/json"),
            ("application/x-npz"),
            ("model/gltf-binary"),
        )),
        (status = 404, description = "Unknown id (`not-found`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 406, description = "No acceptable representation (`not-acceptable`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 409, description = "Not finished (`result-not-ready`, with `Retry-After`) or cancelled (`job-cancelled`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 410, description = "Expired (`job-expired`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = "4XX", description = "The job failed: its problem, with the status it would have had synchronously", body = ProblemSchema, content_type = "application/problem+json"),
    )
)]
pub async fn get_result(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Response {
    match state.jobs.get(&id) {
        Lookup::Found(s) => match job_representation(&headers, &s.params, None) {
            Ok(_) => result_response(&state, s, &headers).await,
            Err(p) => p.into_response(),
        },
        Lookup::Expired => gone(&id).into_response(),
        Lookup::NotFound => unknown(&id).into_response(),
    }
}

/// Cancels a job: a queued job is cancelled at once; a running one stops at its next check and
/// then reads `cancelled`. Cancelling a finished job changes nothing.
#[utoipa::path(
    delete,
    path = "/v1/jobs/{id}",
    tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, description = "The job after the request", body = JobView),
        (status = 404, description = "Unknown id (`not-found`)", body = ProblemSchema, content_type = "application/problem+json"),
        (status = 410, description = "Expired (`job-expired`)", body = ProblemSchema, content_type = "application/problem+json"),
    )
)]
pub async fn delete_job(State(state): State<AppState>, Path(id): Path<String>) -> Response {
    match state.jobs.cancel(&id) {
        Lookup::Found(()) => get_job(State(state), Path(id)).await,
        Lookup::Expired => gone(&id).into_response(),
        Lookup::NotFound => unknown(&id).into_response(),
    }
}

/// Liveness: 200 while the process serves requests.
#[utoipa::path(get, path = "/healthz", tag = "service", responses((status = 200, description = "Alive", body = Health)))]
pub async fn healthz() -> Json<Health> {
    Json(Health {
        status: "ok".into(),
    })
}

/// Readiness: 200 when taking work, 503 while draining for shutdown (with the `Retry-After`
/// of the `shutting-down` problems).
#[utoipa::path(get, path = "/readyz", tag = "service", responses(
    (status = 200, description = "Ready", body = Health),
    (status = 503, description = "Draining", body = Health, headers(
        ("Retry-After" = u64, description = "Seconds, as on the `shutting-down` problems of the POST routes"),
    )),
))]
pub async fn readyz(State(state): State<AppState>) -> Response {
    if state.jobs.is_draining() {
        (
            StatusCode::SERVICE_UNAVAILABLE,
            [(
                header::RETRY_AFTER,
                HeaderValue::from(SHUTDOWN_RETRY_AFTER_S),
            )],
            Json(Health {
                status: "draining".into(),
            }),
        )
            .into_response()
    } else {
        Json(Health {
            status: "ok".into(),
        })
        .into_response()
    }
}

/// Prometheus metrics: `beltrami_http_requests_total{method,route,status}`,
/// `beltrami_http_request_duration_seconds{method,route}`, `beltrami_job_duration_seconds{outcome}`,
/// `beltrami_queue_depth`, `beltrami_vertices_processed_total`.
#[utoipa::path(get, path = "/metrics", tag = "service", responses(
    (status = 200, description = "Prometheus text exposition format 0.0.4", body = String, content_type = "text/plain; version=0.0.4"),
))]
pub async fn metrics_text(State(state): State<AppState>) -> Response {
    metrics::gauge!("beltrami_queue_depth").set(state.jobs.queue_depth() as f64);
    state.metrics.run_upkeep();
    let mut response = state.metrics.render().into_response();
    response.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/plain; version=0.0.4; charset=utf-8"),
    );
    response
}

/// This document (OpenAPI 3.1), byte-identical to `openapi/openapi.json` in the repository.
#[utoipa::path(get, path = "/openapi.json", tag = "service", responses(
    (status = 200, description = "The OpenAPI document", content_type = "application/json"),
))]
pub async fn openapi_json() -> Response {
    let mut response = super::openapi::document().into_response();
    response.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    response
}

/// The page at `/docs`: this reference as self-contained HTML (see the file's header).
const DOCS_HTML: &str = include_str!("docs.html");

/// This reference as a web page.
///
/// Self-contained HTML whose inline script fetches
/// `/openapi.json` and renders every route, parameter (type, default, example), request and
/// response media type, header, schema and problem type. It loads nothing from any other host;
/// its `Content-Security-Policy` allows only inline script and style and requests to this
/// server.
#[utoipa::path(get, path = "/docs", tag = "service", responses(
    (status = 200, description = "The HTML page", body = String, content_type = "text/html; charset=utf-8", headers(
        ("Content-Security-Policy" = String, description = "`default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; connect-src 'self'; ...`"),
    )),
))]
pub async fn docs_page() -> Response {
    let mut response = DOCS_HTML.into_response();
    let h = response.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/html; charset=utf-8"),
    );
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(
            "default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; \
             connect-src 'self'; img-src 'self' data:; base-uri 'none'; form-action 'none'; \
             frame-ancestors 'none'",
        ),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    response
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

pub(super) async fn not_found_fallback(request: Request) -> Problem {
    Problem::not_found(format!(
        "no route for {} {}",
        request.method(),
        request.uri().path()
    ))
}

pub(super) async fn method_not_allowed(request: Request) -> Problem {
    Problem::new(
        StatusCode::METHOD_NOT_ALLOWED,
        "method-not-allowed",
        "Method not allowed",
        format!(
            "{} is not allowed on {}",
            request.method(),
            request.uri().path()
        ),
    )
}

#[allow(dead_code)]
fn _schema_use(_: CurvatureResult) {}

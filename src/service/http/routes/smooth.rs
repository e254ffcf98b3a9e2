//! `POST /v1/smooth`.

use axum::extract::{Request, State};
use axum::response::Response;

use super::problems::problem_responses;
use super::submit::{JobHeaders, JobResponses, run_job};
use crate::pipeline::Task;
use crate::service::http::dto::SmoothQuery;
use crate::service::http::query::smooth_params;
use crate::service::http::state::AppState;
use crate::service::problem::Problem;

problem_responses! {
    /// The problems `POST /v1/smooth` answers beside [`JobResponses`].
    SmoothProblems {
        400 BadRequest: "Malformed mesh (`invalid-mesh`), bad parameter (`invalid-parameter`, \
                         naming it), an empty body (`empty-body`), a file sent with `curl -d` \
                         (`form-encoded-body`: use `--data-binary`) or a form upload with \
                         several mesh files (`several-mesh-parts`, with `parts`)",
        406 NotAcceptable: "No acceptable representation (`not-acceptable`, with `supported`: the \
                            media types offered; for a JSON complex in R^n or of tetrahedra only \
                            `application/json`)",
        413 TooLarge: "Over a configured limit, the memory limit included \
                       (`limit-exceeded`)",
        422 Unprocessable: "Unusable mesh (`index-out-of-range`, `non-finite-coordinate`, \
                            `repeated-vertex`, `empty-mesh`, `degenerate-mesh`, \
                            `unsupported-shape`), a linear solve that broke down (`solver-failed`, \
                            with `step`), a result a format cannot hold (`unwritable-result`), or \
                            for a JSON complex in R^n or of tetrahedra a parameter it cannot \
                            honour (`unsupported-parameter`, with `parameter` and `dimension`; \
                            `method=anisotropic` also with `alternative`: \
                            `/v1/fields/smooth?method=anisotropic`)",
    }
}

/// The description of the mesh this route takes, for its request body in the OpenAPI document
/// (`http::openapi` writes the body, whose media types the mesh routes share).
pub(crate) const UPLOAD: &str = "The mesh, as for /v1/curvature (a JSON complex in R^n or of \
                                 tetrahedra too).";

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
        JobHeaders,
        (
            "Accept" = Option<String>,
            Header,
            description = "Result format: `model/gltf-binary` (default; a glTF input keeps \
                           scenes, nodes, materials, textures, UVs, skins, morph targets, \
                           extensions and vertex order, with only POSITION, NORMAL and TANGENT \
                           rewritten), or for a non-glTF input any mesh format by its media type: \
                           `model/obj`, `application/ply` (binary little endian, double \
                           coordinates), `model/stl` (binary), `model/x-off`, `application/json` \
                           (the JSON mesh of docs/api.md). Wildcards and q-values are honoured: `*/*` \
                           and `model/*` give GLB, `application/*` PLY. A JSON complex in R^n or \
                           of tetrahedra comes back as `application/json` only (the default for \
                           it; anything else is a 406 with `supported`)"
        ),
    ),
    responses(
        JobResponses,
        SmoothProblems,
        (
            status = 200,
            description = "The smoothed mesh, as chosen by `Accept`",
            content(
                ("model/gltf-binary"), ("model/obj"), ("application/ply"), ("model/stl"),
                ("model/x-off"), ("application/json"),
            )
        ),
    )
)]
pub async fn post_smooth(
    State(state): State<AppState>,
    request: Request,
) -> Result<Response, Problem> {
    run_job(state, request, smooth_params, Task::Smooth).await
}

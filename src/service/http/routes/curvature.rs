//! `POST /v1/curvature`.

use axum::extract::{Request, State};
use axum::response::Response;

use super::problems::problem_responses;
use super::submit::{JobHeaders, JobResponses, run_job};
use crate::pipeline::Task;
use crate::service::http::dto::{CurvatureQuery, CurvatureResult};
use crate::service::http::query::job_params;
use crate::service::http::state::AppState;
use crate::service::problem::Problem;

problem_responses! {
    /// The problems `POST /v1/curvature` answers beside [`JobResponses`].
    CurvatureProblems {
        400 BadRequest: "Malformed mesh (`invalid-mesh`, with `line`/`offset`/element), bad \
                         parameter (`invalid-parameter`), an empty body (`empty-body`), a \
                         file sent with `curl -d` (`form-encoded-body`: use `--data-binary`) \
                         or a form upload with several mesh files (`several-mesh-parts`, \
                         with `parts`)",
        406 NotAcceptable: "No acceptable representation (`not-acceptable`, with `supported`; a \
                            JSON complex in R^n or of tetrahedra asked for as `model/gltf-binary`)",
        413 TooLarge: "Body, vertex or face count over the configured limit, or the job's \
                       estimated memory over the whole memory limit (`limit-exceeded`, with \
                       `limit`; memory: `limit_name` `max_memory_bytes`, `needed_bytes`)",
        422 Unprocessable: "Well-formed but unusable mesh: `index-out-of-range`, \
                            `non-finite-coordinate`, `repeated-vertex`, `empty-mesh`, \
                            `unsupported-feature`, `unsupported-shape` (a JSON complex's \
                            dimension); for a JSON complex in R^n or of tetrahedra also \
                            `undefined-quantity` (a `quantities` entry R^n does not define, with \
                            `quantity`, `dimension`, `manifold_dimension`) and \
                            `unsupported-parameter` (`weld` as a distance, with `parameter`)",
    }
}

/// The description of the mesh this route takes, for its request body in the OpenAPI document
/// (`http::openapi` writes the body, whose media types the mesh routes share).
pub(crate) const UPLOAD: &str = "The mesh. Format from `Content-Type` (a format's own type or an \
                                 OS alias such as `application/vnd.ms-pki.stl`), `?format=`, or \
                                 sniffed (`application/octet-stream`, unknown `model/*`). As \
                                 `multipart/form-data` (an HTML form, `curl -F file=@bunny.obj`): \
                                 one mesh file, its format from the part's type, file name or \
                                 bytes. A `.gltf` body may only use `data:` URIs; with external \
                                 buffers or images send `multipart/form-data` with the `.gltf` \
                                 part (file name `*.gltf` or Content-Type `model/gltf+json`) and \
                                 each referenced file as a part whose file name is the URI. A JSON \
                                 mesh may have rows of any length n >= 2 (a 2-manifold in R^n) and \
                                 `tets` instead of `faces` (a 3-manifold in R^n, n >= 3): anything \
                                 but triangles in R^3 is computed by the nD operators of section \
                                 7.";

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
/// false-colour `COLOR_0` on an unlit plot material (`?plot_material=`), its legend in
/// `asset.extras.beltrami_plot` and the `Beltrami-Plot-*` headers. Other inputs asking for GLB
/// get a minimal GLB of the mesh. A GLB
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
        JobHeaders,
        (
            "Accept" = Option<String>,
            Header,
            description = "Result representation: `application/json` (default), \
                           `application/x-npz` (one array per quantity, float64 with NaN where \
                           undefined; `mesh{i}/{quantity}` per mesh for a glTF with several \
                           meshes) or `model/gltf-binary` (undefined values written as 0, flagged \
                           by a uint8 `_<NAME>_VALID` attribute: glTF forbids NaN). Wildcards \
                           (`application/*`, `*/*`) and q-values are honoured. A JSON complex in \
                           R^n or of tetrahedra is offered as `application/json` and \
                           `application/x-npz` only (`model/gltf-binary` alone is then a 406 with \
                           `supported`)"
        ),
    ),
    responses(
        JobResponses,
        CurvatureProblems,
        (
            status = 200,
            description = "The result, as chosen by `Accept`",
            headers(
                (
                    "Beltrami-Plot-Colormap" = String,
                    description = "GLB only: the colormap of `COLOR_0` (`viridis`, `cividis`, \
                                   `cool_warm`, `rainbow`)"
                ),
                (
                    "Beltrami-Plot-Range" = String,
                    description = "GLB only: `lo,hi`, the values at the colormap's first and \
                                   last colour (absent when no vertex has a defined value)"
                ),
                (
                    "Beltrami-Plot-Quantity" = String,
                    description = "GLB only: the quantity `COLOR_0` shows (`color_by`)"
                ),
                (
                    "Beltrami-Plot-Units" = String,
                    description = "GLB only: its units, `length` being the mesh's coordinate \
                                   unit (`1/length`, `1/length^2`, `length^2`, `length`, `rad`, \
                                   `bitmask`)"
                ),
            ),
            content(
                (CurvatureResult = "application/json"), ("application/x-npz"),
                ("model/gltf-binary"),
            )
        ),
    )
)]
pub async fn post_curvature(
    State(state): State<AppState>,
    request: Request,
) -> Result<Response, Problem> {
    run_job(state, request, job_params, Task::Curvature).await
}

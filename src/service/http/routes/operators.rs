//! `POST /v1/operators`.

use axum::extract::{Request, State};
use axum::response::Response;

use super::problems::problem_responses;
use super::submit::{JobHeaders, JobResponses, run_job};
use crate::pipeline::Task;
use crate::service::http::dto::{OperatorResult, OperatorsQuery};
use crate::service::http::query::operator_params;
use crate::service::http::state::AppState;
use crate::service::problem::Problem;

problem_responses! {
    /// The problems `POST /v1/operators` answers beside [`JobResponses`].
    OperatorProblems {
        400 BadRequest: "Malformed mesh (`invalid-mesh`), bad parameter \
                         (`invalid-parameter`), an empty body (`empty-body`), a file sent \
                         with `curl -d` (`form-encoded-body`) or several mesh parts \
                         (`several-mesh-parts`)",
        406 NotAcceptable: "No acceptable representation (`not-acceptable`, with `supported`)",
        413 TooLarge: "Body, vertex or face count over the configured limit \
                       (`limit-exceeded`, with `limit`)",
        422 Unprocessable: "Well-formed but unusable mesh (`index-out-of-range`, \
                            `non-finite-coordinate`, `repeated-vertex`, `empty-mesh`, \
                            `unsupported-feature`, `unsupported-shape`); `unsupported-parameter` \
                            for `weld` as a distance on a JSON complex",
    }
}

/// The description of the mesh this route takes, for its request body in the OpenAPI document
/// (`http::openapi` writes the body, whose media types the mesh routes share).
pub(crate) const UPLOAD: &str = "The mesh, as for `/v1/curvature` (format from `Content-Type`, \
                                 `?format=` or sniffed; multipart for a `.gltf` with external \
                                 files; a JSON complex in R^n or of tetrahedra).";

/// The stiffness or mass matrix of a mesh, as data.
///
/// The body is a mesh, as for `/v1/curvature` (every format, multipart, the same limits and
/// jobs). `?matrix=laplacian` (the default) is the cotangent stiffness `L` of the welded mesh,
/// positive semi-definite (`L_ij = -(cot a_ij + cot b_ij) / 2` for an edge, `L_ii = -sum_{j !=
/// i} L_ij`; `L 1 = 0` and `L = L^T` exactly; dimensionless); libigl's `cotmatrix` is `-L`, and
/// `(L x)_i / A_i` is the mean curvature normal of eq. (8). `?matrix=mass` is `M = diag(A_i)`
/// with the vertex areas of `?area=` (`mixed` by default), length^2. The matrix is over the
/// welded vertices (`?weld=`); `vertex_map` gives each input vertex's row (a glTF's meshes are
/// welded each on its own and placed block-diagonally in document order). A JSON mesh with
/// rows of length n != 3 or `tets` gives the section 7 operators in R^n (tetrahedra: `M` of
/// barycentric volumes), not welded (`vertex_map` the identity).
///
/// Representations: `text/x-matrix-market` (the default, also for `text/plain`, `*/*` or no
/// `Accept`): the MatrixMarket coordinate format, `real symmetric` (the lower triangle, 1-based),
/// the `vertex_map` in `%` comment lines (`% vertex_map <count>` then 16 0-based rows per
/// line); `application/x-npz`: exactly `scipy.sparse.save_npz`'s CSR layout (`indices`,
/// `indptr`, `format` = `b"csr"`, `shape`, `data`; int32 indices while they fit), so
/// `scipy.sparse.load_npz(io.BytesIO(body))` reads it, plus a `vertex_map` array
/// (`numpy.load(f)["vertex_map"]`) that `load_npz` ignores; `application/json`: COO triplets
/// (`OperatorResult`).
#[utoipa::path(
    post,
    path = "/v1/operators",
    tag = "operators",
    params(
        OperatorsQuery,
        JobHeaders,
        (
            "Accept" = Option<String>,
            Header,
            description = "`text/x-matrix-market` (default; also `text/plain`, `text/*`, \
                           `*/*`), `application/x-npz` (also `application/zip`, \
                           `application/*`: scipy.sparse.save_npz's CSR layout plus \
                           `vertex_map`) or `application/json` (COO). Anything else is a 406 \
                           with `supported`"
        ),
    ),
    responses(
        JobResponses,
        OperatorProblems,
        (
            status = 200,
            description = "The matrix, as chosen by `Accept`",
            content(
                ("text/x-matrix-market"), ("application/x-npz"),
                (OperatorResult = "application/json"),
            )
        ),
    )
)]
pub async fn post_operators(
    State(state): State<AppState>,
    request: Request,
) -> Result<Response, Problem> {
    run_job(state, request, operator_params, Task::Operators).await
}

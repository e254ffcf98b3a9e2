//! `POST /v1/fields/curvature` and `POST /v1/fields/smooth`.

use axum::extract::{Request, State};
use axum::response::Response;

use super::problems::problem_responses;
use super::submit::{JobHeaders, JobResponses, run_job};
use crate::pipeline::Task;
use crate::service::http::dto::{FieldCurvatureQuery, FieldInputQuery, FieldSmoothQuery};
use crate::service::http::query::{field_curvature_params, field_smooth_params};
use crate::service::http::state::AppState;
use crate::service::problem::Problem;

problem_responses! {
    /// The problems both field routes answer beside [`JobResponses`] and their own.
    FieldResponses {
        406 NotAcceptable: "No acceptable representation (`not-acceptable`)",
        413 TooLarge: "Over a field limit (`limit-exceeded` with `limit_name` \
                       `max_field_samples` or `max_field_values`, its value `limit`, the \
                       field's `count`, `shape` and `channels`), the vertex or face limit \
                       (JSON) or the body limit (`limit-exceeded`, with `limit`), or the job's \
                       estimated memory over the whole memory limit (`limit_name` \
                       `max_memory_bytes`)",
    }
}

problem_responses! {
    /// The problems `POST /v1/fields/curvature` answers beside [`JobResponses`].
    FieldCurvatureProblems {
        400 BadRequest: "Malformed upload (`invalid-field`: not a PNG, truncated, bad `.npy` \
                         header; `invalid-mesh` for JSON), bad parameter \
                         (`invalid-parameter`, naming it) or an empty body (`empty-body`)",
        422 Unprocessable: "Unusable field: `non-finite-value` (with `index`, the flat C-order \
                            element), `unsupported-dtype` (with `dtype`), `unsupported-shape` \
                            (with `shape`), `unsupported-feature` (Fortran order), \
                            `index-out-of-range`, `repeated-vertex`, `non-finite-coordinate`, \
                            `empty-mesh`",
    }
}

/// The description of the field `POST /v1/fields/curvature` takes, for its request body in the
/// OpenAPI document (`http::openapi` writes the body, whose media types the field routes share).
pub(crate) const CURVATURE_UPLOAD: &str = "A PNG (grey at 1, 2, 4, 8 or 16 bit; grey + alpha, RGB, \
                                           RGBA at 8 or 16 bit; a `tRNS` colour key adds no \
                                           channel; a palette is expanded to RGB, or RGBA with \
                                           `tRNS`), a `.npy` of shape (H, W), (H, W, C), (D, H, W) \
                                           or (D, H, W, C) in C order (f4, f8, u1, i1, u2, i2, u4, \
                                           i4, u8, i8, b1; either endianness), or a JSON complex \
                                           `{\"vertices\": [[x1, ..., xn], ...], \"faces\": \
                                           [...]}` or `\"tets\"`. A PNG or `.npy` may have at most \
                                           `--max-field-samples` samples (pixels or voxels) and \
                                           `--max-field-values` values (samples x channels), \
                                           checked from the header before decoding; a JSON complex \
                                           counts against `--max-vertices` and `--max-faces`.";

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
        FieldInputQuery,
        FieldCurvatureQuery,
        JobHeaders,
        (
            "Accept" = Option<String>,
            Header,
            description = "`application/json` (default), or `application/x-npz`: one float64 \
                           array per quantity in the grid's shape, (V,) for a JSON complex \
                           (`mean_curvature_normal` with a last axis of n), NaN where undefined, \
                           and `vertex_flags` (uint16 status bits). Wildcards and q-values are \
                           honoured: `*/*` and `application/*` give JSON"
        ),
    ),
    responses(
        JobResponses,
        FieldResponses,
        FieldCurvatureProblems,
        (
            status = 200,
            description = "The per-vertex values",
            content(("application/json"), ("application/x-npz"))
        ),
    )
)]
pub async fn post_field_curvature(
    State(state): State<AppState>,
    request: Request,
) -> Result<Response, Problem> {
    run_job(state, request, field_curvature_params, Task::FieldCurvature).await
}

problem_responses! {
    /// The problems `POST /v1/fields/smooth` answers beside [`JobResponses`].
    FieldSmoothProblems {
        400 BadRequest: "Malformed upload (`invalid-field`, `invalid-mesh`), bad parameter \
                         (`invalid-parameter`, naming it) or an empty body (`empty-body`)",
        422 Unprocessable: "Unusable field (as for /v1/fields/curvature) or a linear solve that \
                            broke down (`solver-failed`, with `step`)",
    }
}

/// The description of the field `POST /v1/fields/smooth` takes, for its request body in the
/// OpenAPI document (`http::openapi` writes the body, whose media types the field routes share).
pub(crate) const SMOOTH_UPLOAD: &str = "As for /v1/fields/curvature.";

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
        FieldInputQuery,
        FieldSmoothQuery,
        JobHeaders,
        (
            "Accept" = Option<String>,
            Header,
            description = "The input's own media type (the default; the only one offered, also by \
                           a matching wildcard: `image/*` for a PNG, `application/*` for `.npy` \
                           or JSON, `*/*`)"
        ),
    ),
    responses(
        JobResponses,
        FieldResponses,
        FieldSmoothProblems,
        (
            status = 200,
            description = "The smoothed field in the input's format",
            content(("image/png"), ("application/x-npy"), ("application/json"))
        ),
    )
)]
pub async fn post_field_smooth(
    State(state): State<AppState>,
    request: Request,
) -> Result<Response, Problem> {
    run_job(state, request, field_smooth_params, Task::FieldSmooth).await
}

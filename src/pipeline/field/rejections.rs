//! The field readers' and the nD engine's errors as the pipeline's rejections, naming the
//! limit, element or parameter at fault.

use crate::engine::nd::{ComplexError, FieldError};
use crate::formats::FieldTooLarge;
use crate::formats::npy::NpyError;
use crate::formats::png::PngError;
use crate::pipeline::{Error, Rejection, RejectionKind};

/// 413 `limit-exceeded` naming the limit (`limit_name`, its value `limit`) and the field's size
/// (`count` samples or values, `shape`, `channels`).
pub(crate) fn too_large_problem(e: &FieldTooLarge) -> Rejection {
    Rejection::new(
        RejectionKind::TooLarge,
        "limit-exceeded",
        "Limit exceeded",
        e.to_string(),
    )
    .with("limit", e.limit)
    .with("limit_name", e.which.name())
    .with("count", e.count)
    .with("shape", &e.shape)
    .with("channels", e.channels)
}

pub(crate) fn png_problem(e: PngError) -> Rejection {
    let detail = e.to_string();
    match e {
        PngError::TooLarge(e) => too_large_problem(&e),
        PngError::Write(_) => Rejection::internal(detail),
        PngError::NotPng | PngError::Truncated(_) | PngError::Invalid(_) => Rejection::new(
            RejectionKind::Invalid,
            "invalid-field",
            "Invalid field",
            detail,
        ),
    }
    .with("format", "png")
}

pub(crate) fn npy_problem(e: NpyError) -> Rejection {
    let detail = e.to_string();
    let unprocessable = RejectionKind::Unprocessable;
    match e {
        NpyError::TooLarge(e) => too_large_problem(&e),
        NpyError::NonFinite { index, .. } => Rejection::new(
            unprocessable,
            "non-finite-value",
            "Non-finite value",
            detail,
        )
        .with("index", index),
        NpyError::Dtype(dtype) => Rejection::new(
            unprocessable,
            "unsupported-dtype",
            "Unsupported dtype",
            detail,
        )
        .with("dtype", dtype),
        NpyError::Shape { shape, .. } => Rejection::new(
            unprocessable,
            "unsupported-shape",
            "Unsupported shape",
            detail,
        )
        .with("shape", shape),
        NpyError::FortranOrder => Rejection::new(
            unprocessable,
            "unsupported-feature",
            "Unsupported feature",
            detail,
        ),
        NpyError::Header(_) | NpyError::Truncated { .. } => Rejection::new(
            RejectionKind::Invalid,
            "invalid-field",
            "Invalid field",
            detail,
        ),
        NpyError::Write(_) => Rejection::internal(detail),
    }
    .with("format", "npy")
}

pub(crate) fn complex_problem(e: ComplexError) -> Rejection {
    let detail = e.to_string();
    let unprocessable = RejectionKind::Unprocessable;
    match e {
        ComplexError::TooLarge { limit, .. } => Rejection::new(
            RejectionKind::TooLarge,
            "limit-exceeded",
            "Limit exceeded",
            detail,
        )
        .with("limit", limit),
        ComplexError::NonFiniteCoordinate { vertex, .. } => Rejection::new(
            unprocessable,
            "non-finite-coordinate",
            "Non-finite coordinate",
            detail,
        )
        .with("vertex", vertex),
        ComplexError::NonFiniteValue { index, .. } => Rejection::new(
            unprocessable,
            "non-finite-value",
            "Non-finite value",
            detail,
        )
        .with("index", index),
        ComplexError::IndexOutOfRange { cell, index, .. } => Rejection::new(
            unprocessable,
            "index-out-of-range",
            "Vertex index out of range",
            detail,
        )
        .with("cell", cell)
        .with("index", index),
        ComplexError::RepeatedVertex { cell, vertex } => Rejection::new(
            unprocessable,
            "repeated-vertex",
            "Cell repeats a vertex",
            detail,
        )
        .with("cell", cell)
        .with("vertex", vertex),
        ComplexError::Empty { .. } => {
            Rejection::new(unprocessable, "empty-mesh", "Empty mesh", detail)
        }
        ComplexError::Parameter(p) => Rejection::invalid_parameter(p.name, detail),
        ComplexError::Dimension { .. }
        | ComplexError::CoordinateCount { .. }
        | ComplexError::GridShape { .. }
        | ComplexError::GridTooSmall { .. } => Rejection::new(
            unprocessable,
            "unsupported-shape",
            "Unsupported shape",
            detail,
        ),
    }
}

pub(crate) fn field_failure(e: FieldError) -> Error {
    match e {
        FieldError::Cancelled { .. } => Error::Cancelled,
        FieldError::Parameter(p) => {
            Error::Rejected(Rejection::invalid_parameter(p.name, p.to_string()))
        }
        e @ FieldError::Solve { step, .. } => Error::Rejected(
            Rejection::new(
                RejectionKind::Unprocessable,
                "solver-failed",
                "Solver failed",
                format!("{e}; try a smaller time_step or more steps"),
            )
            .with("step", step),
        ),
    }
}

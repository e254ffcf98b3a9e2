//! The field readers' and the nD engine's errors as the pipeline's rejections, naming the
//! limit, element or parameter at fault.

use crate::engine::nd::{ComplexError, FieldError};
use crate::formats::FieldTooLarge;
use crate::formats::npy::NpyError;
use crate::formats::png::PngError;
use crate::pipeline::error::ProblemType;
use crate::pipeline::{Error, Rejection, RejectionKind};

/// 413 `limit-exceeded` naming the limit (`limit_name`, its value `limit`) and the field's size
/// (`count` samples or values, `shape`, `channels`).
pub(crate) fn too_large_problem(e: &FieldTooLarge) -> Rejection {
    Rejection::of(ProblemType::LIMIT_EXCEEDED, e.to_string())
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
        PngError::NotPng | PngError::Truncated(_) | PngError::Invalid(_) => {
            Rejection::of(ProblemType::INVALID_FIELD, detail)
        }
    }
    .with("format", "png")
}

pub(crate) fn npy_problem(e: NpyError) -> Rejection {
    let detail = e.to_string();
    match e {
        NpyError::TooLarge(e) => too_large_problem(&e),
        NpyError::NonFinite { index, .. } => {
            Rejection::of(ProblemType::NON_FINITE_VALUE, detail).with("index", index)
        }
        NpyError::Dtype(dtype) => Rejection::new(
            RejectionKind::Unprocessable,
            "unsupported-dtype",
            "Unsupported dtype",
            detail,
        )
        .with("dtype", dtype),
        NpyError::Shape { shape, .. } => {
            Rejection::of(ProblemType::UNSUPPORTED_SHAPE, detail).with("shape", shape)
        }
        NpyError::FortranOrder => Rejection::of(ProblemType::UNSUPPORTED_FEATURE, detail),
        NpyError::Header(_) | NpyError::Truncated { .. } => {
            Rejection::of(ProblemType::INVALID_FIELD, detail)
        }
        NpyError::Write(_) => Rejection::internal(detail),
    }
    .with("format", "npy")
}

pub(crate) fn complex_problem(e: ComplexError) -> Rejection {
    let detail = e.to_string();
    match e {
        ComplexError::TooLarge { limit, .. } => {
            Rejection::of(ProblemType::LIMIT_EXCEEDED, detail).with("limit", limit)
        }
        ComplexError::NonFiniteCoordinate { vertex, .. } => {
            Rejection::of(ProblemType::NON_FINITE_COORDINATE, detail).with("vertex", vertex)
        }
        ComplexError::NonFiniteValue { index, .. } => {
            Rejection::of(ProblemType::NON_FINITE_VALUE, detail).with("index", index)
        }
        ComplexError::IndexOutOfRange { cell, index, .. } => {
            Rejection::of(ProblemType::INDEX_OUT_OF_RANGE, detail)
                .with("cell", cell)
                .with("index", index)
        }
        // A cell, not a face: its own title.
        ComplexError::RepeatedVertex { cell, vertex } => Rejection::new(
            RejectionKind::Unprocessable,
            "repeated-vertex",
            "Cell repeats a vertex",
            detail,
        )
        .with("cell", cell)
        .with("vertex", vertex),
        ComplexError::Empty { .. } => Rejection::of(ProblemType::EMPTY_MESH, detail),
        ComplexError::Parameter(p) => Rejection::invalid_parameter(p.name, detail),
        ComplexError::Dimension { .. }
        | ComplexError::CoordinateCount { .. }
        | ComplexError::GridShape { .. }
        | ComplexError::GridTooSmall { .. } => {
            Rejection::of(ProblemType::UNSUPPORTED_SHAPE, detail)
        }
    }
}

pub(crate) fn field_failure(e: FieldError) -> Error {
    match e {
        FieldError::Cancelled { .. } => Error::Cancelled,
        FieldError::Parameter(p) => {
            Error::Rejected(Rejection::invalid_parameter(p.name, p.to_string()))
        }
        e @ FieldError::Solve { step, .. } => Error::Rejected(
            Rejection::of(
                ProblemType::SOLVER_FAILED,
                format!("{e}; try a smaller time_step or more steps"),
            )
            .with("step", step),
        ),
    }
}

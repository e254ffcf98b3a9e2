//! Typed errors of the nD engine. Each names its culprit (which vertex, cell, sample, parameter
//! or limit) so that the service can turn it into a precise problem report.

use thiserror::Error;

use crate::engine::linalg::SolveError;

/// A parameter outside its documented range.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("parameter `{name}` is {value}, but it must be {expected}")]
pub struct InvalidParameter {
    /// The field's name in its `...Params` struct.
    pub name: &'static str,
    pub value: f64,
    /// The accepted range, in words (`"finite and > 0"`).
    pub expected: &'static str,
}

impl InvalidParameter {
    /// `value` if it is finite and > 0, else the error naming the parameter `name`.
    pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64, Self> {
        if value > 0.0 && value.is_finite() {
            Ok(value)
        } else {
            Err(Self {
                name,
                value,
                expected: "finite and > 0",
            })
        }
    }
}

/// Why a complex or a grid was rejected before any geometry was computed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ComplexError {
    /// The ambient dimension is too small for the cells, or above the configured limit.
    #[error(
        "a complex of {cells} needs points in R^n with {minimum} <= n <= {maximum}, but n is {dimension}"
    )]
    Dimension {
        dimension: usize,
        minimum: usize,
        maximum: usize,
        cells: &'static str,
    },
    /// The coordinate array does not hold whole points.
    #[error("{coordinates} coordinates do not make whole points of dimension {dimension}")]
    CoordinateCount {
        coordinates: usize,
        dimension: usize,
    },
    /// No vertices or no cells.
    #[error("the complex is empty: it has {vertices} vertices and {cells} cells")]
    Empty { vertices: usize, cells: usize },
    /// More vertices, cells or grid samples than the engine's indices or a configured limit allow.
    #[error("the complex has {count} {what}, more than the limit of {limit}")]
    TooLarge {
        what: &'static str,
        count: usize,
        limit: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("vertex {vertex} has a non-finite coordinate {value} on axis {axis}")]
    NonFiniteCoordinate {
        vertex: usize,
        axis: usize,
        value: f64,
    },
    /// A cell refers to a vertex that does not exist.
    #[error(
        "cell {cell} refers to vertex {index}, but the complex has only {vertex_count} vertices (valid indices are 0..{vertex_count})"
    )]
    IndexOutOfRange {
        cell: usize,
        index: u64,
        vertex_count: usize,
    },
    /// A cell uses the same vertex twice.
    #[error("cell {cell} uses vertex {vertex} more than once")]
    RepeatedVertex { cell: usize, vertex: u32 },
    /// A grid's value array does not match its shape and channel count.
    #[error(
        "the grid has shape {shape:?} with {channels} channels, so {expected} values, but {values} were given"
    )]
    GridShape {
        shape: Vec<usize>,
        channels: usize,
        expected: usize,
        values: usize,
    },
    /// A grid axis has fewer than 2 samples (no cell can be formed), or no channel was given.
    #[error(
        "grid axis {axis} has {size} samples; every spatial axis needs at least 2 and there must be at least 1 channel"
    )]
    GridTooSmall { axis: usize, size: usize },
    /// A grid value is NaN or infinite. `index` is its position in the flat row-major input
    /// (spatial axes first, channel last).
    #[error("grid value {index} is not finite ({value})")]
    NonFiniteValue { index: usize, value: f64 },
    #[error(transparent)]
    Parameter(#[from] InvalidParameter),
}

/// Why a field flow stopped without a result. The input is never modified.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FieldError {
    #[error(transparent)]
    Parameter(#[from] InvalidParameter),
    /// The linear system of a time step could not be solved (factorisation breakdown, no
    /// convergence, non-finite solution).
    #[error("time step {step}: {source}")]
    Solve {
        /// 0-based index of the step that failed.
        step: usize,
        source: SolveError,
    },
    /// The control asked to stop; `steps_done` steps had completed.
    #[error("cancelled after {steps_done} of {steps_total} steps")]
    Cancelled {
        steps_done: usize,
        steps_total: usize,
    },
}

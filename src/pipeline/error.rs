//! The pipeline's error: why a task produced no output.
//!
//! A [`Rejection`] says what was wrong with the input or the request in words a client can act
//! on: a [`RejectionKind`] (which the service turns into an HTTP status and the CLI into an exit
//! code), a stable `slug` (the problem type the service reports), a title, a detail that names
//! the culprit (line, vertex, face, limit) and extension members with the same facts as data.
//! Readers' and the engine's errors become rejections here, in one place.

use serde::Serialize;
use serde_json::{Map, Value};

use crate::engine::MeshError;
use crate::formats::{Location, ReadError, ReadErrorKind};

/// Why a task produced no output.
#[derive(Debug)]
pub enum Error {
    /// The task's [`super::Control`] was cancelled.
    Cancelled,
    /// The input or the options cannot give a result.
    Rejected(Rejection),
}

impl From<Rejection> for Error {
    fn from(r: Rejection) -> Self {
        Error::Rejected(r)
    }
}

/// The class of a [`Rejection`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RejectionKind {
    /// Malformed input or an invalid option (HTTP 400).
    Invalid,
    /// Over a limit (HTTP 413).
    TooLarge,
    /// Well-formed input that cannot be computed on (HTTP 422).
    Unprocessable,
    /// The result cannot be given in the representation asked for (HTTP 406).
    NotAcceptable,
    /// A fault of ours, not of the input (HTTP 500).
    Internal,
}

/// A task's refusal, with everything a problem report says.
#[derive(Debug, Clone, PartialEq)]
pub struct Rejection {
    pub kind: RejectionKind,
    /// The stable name of the problem type (`invalid-mesh`, `limit-exceeded`, ...).
    pub slug: &'static str,
    pub title: &'static str,
    pub detail: String,
    /// Extension members: the culprit as data (`line`, `vertex`, `limit`, ...).
    pub members: Map<String, Value>,
}

/// A problem type: the class, stable slug and title that every rejection of the type carries.
/// The types that several errors map to are named once here, so that a reader's, the engine's
/// and a task's error of one type report the same slug and title.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct ProblemType {
    kind: RejectionKind,
    slug: &'static str,
    title: &'static str,
}

impl ProblemType {
    const fn new(kind: RejectionKind, slug: &'static str, title: &'static str) -> Self {
        Self { kind, slug, title }
    }

    const fn unprocessable(slug: &'static str, title: &'static str) -> Self {
        Self::new(RejectionKind::Unprocessable, slug, title)
    }

    pub(crate) const INVALID_MESH: Self =
        Self::new(RejectionKind::Invalid, "invalid-mesh", "Invalid mesh");
    pub(crate) const INVALID_FIELD: Self =
        Self::new(RejectionKind::Invalid, "invalid-field", "Invalid field");
    pub(crate) const LIMIT_EXCEEDED: Self =
        Self::new(RejectionKind::TooLarge, "limit-exceeded", "Limit exceeded");
    pub(crate) const NOT_ACCEPTABLE: Self = Self::new(
        RejectionKind::NotAcceptable,
        "not-acceptable",
        "Not acceptable",
    );
    pub(crate) const INDEX_OUT_OF_RANGE: Self =
        Self::unprocessable("index-out-of-range", "Vertex index out of range");
    pub(crate) const NON_FINITE_COORDINATE: Self =
        Self::unprocessable("non-finite-coordinate", "Non-finite coordinate");
    pub(crate) const NON_FINITE_VALUE: Self =
        Self::unprocessable("non-finite-value", "Non-finite value");
    /// A face (triangle) naming one vertex twice; a complex's cell has its own title.
    pub(crate) const REPEATED_VERTEX: Self =
        Self::unprocessable("repeated-vertex", "Face repeats a vertex");
    pub(crate) const EMPTY_MESH: Self = Self::unprocessable("empty-mesh", "Empty mesh");
    pub(crate) const DEGENERATE_MESH: Self =
        Self::unprocessable("degenerate-mesh", "Degenerate mesh");
    pub(crate) const UNSUPPORTED_FEATURE: Self =
        Self::unprocessable("unsupported-feature", "Unsupported feature");
    pub(crate) const UNSUPPORTED_SHAPE: Self =
        Self::unprocessable("unsupported-shape", "Unsupported shape");
    pub(crate) const SOLVER_FAILED: Self = Self::unprocessable("solver-failed", "Solver failed");
}

impl Rejection {
    /// A rejection of a shared problem type.
    pub(crate) fn of(problem: ProblemType, detail: impl Into<String>) -> Self {
        Self::new(problem.kind, problem.slug, problem.title, detail)
    }

    pub fn new(
        kind: RejectionKind,
        slug: &'static str,
        title: &'static str,
        detail: impl Into<String>,
    ) -> Self {
        Self {
            kind,
            slug,
            title,
            detail: detail.into(),
            members: Map::new(),
        }
    }

    /// Adds an extension member.
    pub fn with(mut self, key: &str, value: impl Serialize) -> Self {
        self.members.insert(
            key.to_string(),
            serde_json::to_value(value).unwrap_or(Value::Null),
        );
        self
    }

    /// An option with an invalid value (`parameter` names it).
    pub fn invalid_parameter(parameter: &str, detail: impl Into<String>) -> Self {
        Self::new(
            RejectionKind::Invalid,
            "invalid-parameter",
            "Invalid parameter",
            detail,
        )
        .with("parameter", parameter)
    }

    /// A fault of ours.
    pub fn internal(detail: impl Into<String>) -> Self {
        Self::new(
            RejectionKind::Internal,
            "internal-error",
            "Internal server error",
            detail,
        )
    }

    /// A mesh reader's error, with its location as members.
    pub fn from_read_error(e: &ReadError) -> Self {
        let problem = match e.kind {
            ReadErrorKind::Syntax => ProblemType::INVALID_MESH,
            ReadErrorKind::IndexOutOfRange => ProblemType::INDEX_OUT_OF_RANGE,
            ReadErrorKind::NonFinite => ProblemType::NON_FINITE_COORDINATE,
            ReadErrorKind::RepeatedVertex => ProblemType::REPEATED_VERTEX,
            ReadErrorKind::TooLarge { .. } => ProblemType::LIMIT_EXCEEDED,
            ReadErrorKind::Empty => ProblemType::EMPTY_MESH,
            ReadErrorKind::Unsupported => ProblemType::UNSUPPORTED_FEATURE,
        };
        let mut r = Self::of(problem, e.to_string()).with("format", e.format.name());
        if let ReadErrorKind::TooLarge { limit } = e.kind {
            r = r.with("limit", limit);
        }
        match e.location {
            Some(Location::Line(line)) => r = r.with("line", line),
            Some(Location::Offset(offset)) => r = r.with("offset", offset),
            Some(Location::Element(what, index)) => r = r.with(what, index),
            None => {}
        }
        r
    }

    /// A validation error of the engine's mesh constructor or welding.
    pub fn from_mesh_error(e: &MeshError) -> Self {
        let detail = e.to_string();
        match e {
            MeshError::Empty { vertices, faces } => Self::of(ProblemType::EMPTY_MESH, detail)
                .with("vertices", vertices)
                .with("faces", faces),
            MeshError::IndexOutOfRange { face, index, .. } => {
                Self::of(ProblemType::INDEX_OUT_OF_RANGE, detail)
                    .with("face", face)
                    .with("index", index)
            }
            MeshError::NonFiniteCoordinate { vertex, .. } => {
                Self::of(ProblemType::NON_FINITE_COORDINATE, detail).with("vertex", vertex)
            }
            MeshError::RepeatedVertex { face, vertex } => {
                Self::of(ProblemType::REPEATED_VERTEX, detail)
                    .with("face", face)
                    .with("vertex", vertex)
            }
            MeshError::TooLarge { limit, .. } => {
                Self::of(ProblemType::LIMIT_EXCEEDED, detail).with("limit", limit)
            }
            MeshError::Dimension(_) => Self::of(ProblemType::UNSUPPORTED_FEATURE, detail),
        }
    }
}

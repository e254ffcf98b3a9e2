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

impl Rejection {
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
        use RejectionKind::{Invalid, TooLarge, Unprocessable};
        let (kind, slug, title) = match e.kind {
            ReadErrorKind::Syntax => (Invalid, "invalid-mesh", "Invalid mesh"),
            ReadErrorKind::IndexOutOfRange => (
                Unprocessable,
                "index-out-of-range",
                "Vertex index out of range",
            ),
            ReadErrorKind::NonFinite => (
                Unprocessable,
                "non-finite-coordinate",
                "Non-finite coordinate",
            ),
            ReadErrorKind::RepeatedVertex => {
                (Unprocessable, "repeated-vertex", "Face repeats a vertex")
            }
            ReadErrorKind::TooLarge { .. } => (TooLarge, "limit-exceeded", "Limit exceeded"),
            ReadErrorKind::Empty => (Unprocessable, "empty-mesh", "Empty mesh"),
            ReadErrorKind::Unsupported => {
                (Unprocessable, "unsupported-feature", "Unsupported feature")
            }
        };
        let mut r = Self::new(kind, slug, title, e.to_string()).with("format", e.format.name());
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
        let unprocessable = RejectionKind::Unprocessable;
        match e {
            MeshError::Empty { vertices, faces } => {
                Self::new(unprocessable, "empty-mesh", "Empty mesh", detail)
                    .with("vertices", vertices)
                    .with("faces", faces)
            }
            MeshError::IndexOutOfRange { face, index, .. } => Self::new(
                unprocessable,
                "index-out-of-range",
                "Vertex index out of range",
                detail,
            )
            .with("face", face)
            .with("index", index),
            MeshError::NonFiniteCoordinate { vertex, .. } => Self::new(
                unprocessable,
                "non-finite-coordinate",
                "Non-finite coordinate",
                detail,
            )
            .with("vertex", vertex),
            MeshError::RepeatedVertex { face, vertex } => Self::new(
                unprocessable,
                "repeated-vertex",
                "Face repeats a vertex",
                detail,
            )
            .with("face", face)
            .with("vertex", vertex),
            MeshError::TooLarge { limit, .. } => Self::new(
                RejectionKind::TooLarge,
                "limit-exceeded",
                "Limit exceeded",
                detail,
            )
            .with("limit", limit),
            MeshError::Dimension(_) => Self::new(
                unprocessable,
                "unsupported-feature",
                "Unsupported feature",
                detail,
            ),
        }
    }
}

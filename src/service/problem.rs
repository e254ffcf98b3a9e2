//! RFC 9457 problem details (`application/problem+json`): every error the service answers.
//!
//! `type` is a relative URI `/problems/<slug>` (resolved against the request URI, RFC 9457
//! section 3.1.1), stable per class of error, so that clients branch on it rather than on
//! `title` or `detail`. Extensions name the culprit where the input allows: `line` (1-based, text
//! formats), `offset` (bytes, binary formats), `vertex` / `face` / `facet` / `tet` / ... (0-based
//! element records), `limit`, `format`, `tried` (formats tried when sniffing found none),
//! `supported`, `parameter`.
//!
//! Mapping of input errors (never a 500 for bad input):
//!
//! | error | status | slug |
//! | --- | --- | --- |
//! | malformed bytes (`ReadErrorKind::Syntax`) | 400 | `invalid-mesh` |
//! | index out of range | 422 | `index-out-of-range` |
//! | NaN or infinite coordinate | 422 | `non-finite-coordinate` |
//! | a face repeating a vertex | 422 | `repeated-vertex` |
//! | no vertices or no faces | 422 | `empty-mesh` |
//! | a valid file using an unsupported feature | 422 | `unsupported-feature` |
//! | a quantity a JSON complex in R^n does not define (`k1` of a surface in R^4) | 422 | `undefined-quantity` |
//! | a mesh route's parameter a JSON complex in R^n cannot honour (`method=anisotropic`) | 422 | `unsupported-parameter` |
//! | more vertices/faces, field samples/values than configured, body too large | 413 | `limit-exceeded` |
//! | format not recognised, unknown Content-Type | 415 | `unsupported-media-type` |
//! | a request `Content-Encoding` other than one gzip layer | 415 | `unsupported-content-encoding` |
//! | an empty body, `curl -d`, bytes contradicting the declared format (`http::mistakes`) | 400, 400, 415 | `empty-body`, `form-encoded-body`, `format-mismatch` |
//! | a multipart upload with several mesh parts | 400 | `several-mesh-parts` |
//! | bad query parameter or header | 400 | `invalid-parameter` |
//! | no acceptable representation | 406 | `not-acceptable` |

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use serde_json::{Map, Value, json};

use crate::engine::MeshError;
use crate::formats::ReadError;
use crate::pipeline::{Rejection, RejectionKind};

/// The media type of every error body.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// One problem report.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    pub status: StatusCode,
    /// The last segment of `type`.
    pub slug: &'static str,
    pub title: &'static str,
    pub detail: String,
    /// Extension members, written after the standard ones.
    pub extensions: Map<String, Value>,
    /// Seconds for a `Retry-After` header (queue full, draining).
    pub retry_after: Option<u64>,
}

impl Problem {
    pub fn new(
        status: StatusCode,
        slug: &'static str,
        title: &'static str,
        detail: impl Into<String>,
    ) -> Self {
        Self {
            status,
            slug,
            title,
            detail: detail.into(),
            extensions: Map::new(),
            retry_after: None,
        }
    }

    /// Adds an extension member.
    pub fn with(mut self, key: &str, value: impl Serialize) -> Self {
        self.extensions.insert(
            key.to_string(),
            serde_json::to_value(value).unwrap_or(Value::Null),
        );
        self
    }

    pub fn retry_after(mut self, seconds: u64) -> Self {
        self.retry_after = Some(seconds);
        self.with("retry_after", seconds)
    }

    /// The `type` URI.
    pub fn type_uri(&self) -> String {
        format!("/problems/{}", self.slug)
    }

    /// The JSON body.
    pub fn body(&self) -> Value {
        let mut body = Map::new();
        body.insert("type".into(), json!(self.type_uri()));
        body.insert("title".into(), json!(self.title));
        body.insert("status".into(), json!(self.status.as_u16()));
        body.insert("detail".into(), json!(self.detail));
        for (k, v) in &self.extensions {
            body.insert(k.clone(), v.clone());
        }
        Value::Object(body)
    }

    pub fn invalid_parameter(parameter: &str, detail: impl Into<String>) -> Self {
        Rejection::invalid_parameter(parameter, detail).into()
    }

    pub fn not_found(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_FOUND, "not-found", "Not found", detail)
    }

    pub fn payload_too_large(limit: usize) -> Self {
        Self::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            "limit-exceeded",
            "Limit exceeded",
            format!("the request body is larger than the limit of {limit} bytes"),
        )
        .with("limit", limit)
    }

    /// 408: the body did not arrive within `limit_s` seconds.
    pub fn body_timeout(limit_s: u64) -> Self {
        Self::new(
            StatusCode::REQUEST_TIMEOUT,
            "request-timeout",
            "Request timeout",
            format!("the request body did not arrive within {limit_s} s"),
        )
        .with("limit_s", limit_s)
    }

    pub fn internal(detail: impl Into<String>) -> Self {
        Rejection::internal(detail).into()
    }

    /// A mesh reader's error, with its location as extensions.
    pub fn from_read_error(e: &ReadError) -> Self {
        Rejection::from_read_error(e).into()
    }

    /// A validation error of the engine's mesh constructor or welding.
    pub fn from_mesh_error(e: &MeshError) -> Self {
        Rejection::from_mesh_error(e).into()
    }
}

/// The one mapping from the pipeline's rejections to problems: the kind gives the status.
impl From<Rejection> for Problem {
    fn from(r: Rejection) -> Self {
        let status = match r.kind {
            RejectionKind::Invalid => StatusCode::BAD_REQUEST,
            RejectionKind::TooLarge => StatusCode::PAYLOAD_TOO_LARGE,
            RejectionKind::Unprocessable => StatusCode::UNPROCESSABLE_ENTITY,
            RejectionKind::NotAcceptable => StatusCode::NOT_ACCEPTABLE,
            RejectionKind::Internal => StatusCode::INTERNAL_SERVER_ERROR,
        };
        Problem {
            status,
            slug: r.slug,
            title: r.title,
            detail: r.detail,
            extensions: r.members,
            retry_after: None,
        }
    }
}

impl IntoResponse for Problem {
    fn into_response(self) -> Response {
        let body = serde_json::to_vec(&self.body()).unwrap_or_default();
        let mut response = (self.status, body).into_response();
        let headers = response.headers_mut();
        headers.insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
        if let Some(seconds) = self.retry_after {
            headers.insert(header::RETRY_AFTER, HeaderValue::from(seconds));
        }
        response
    }
}

/// The problem document as the OpenAPI document describes it.
#[derive(Serialize, utoipa::ToSchema)]
#[schema(as = Problem)]
pub struct ProblemSchema {
    /// `/problems/<slug>`: `invalid-mesh`, `index-out-of-range`, `non-finite-coordinate`,
    /// `repeated-vertex`, `empty-mesh`, `unsupported-feature`, `limit-exceeded`,
    /// `unsupported-media-type`, `invalid-parameter`, `not-acceptable`, `not-found`,
    /// `result-not-ready`, `job-cancelled`, `job-expired`, `queue-full`, `shutting-down`,
    /// `method-not-allowed`, `internal-error`.
    #[serde(rename = "type")]
    pub type_: String,
    pub title: String,
    /// The HTTP status code.
    pub status: u16,
    /// What went wrong, naming the culprit.
    pub detail: String,
    /// 1-based line of a text format where the problem is.
    pub line: Option<u64>,
    /// Byte offset into a binary format.
    pub offset: Option<u64>,
    /// 0-based vertex record.
    pub vertex: Option<u64>,
    /// 0-based face record.
    pub face: Option<u64>,
    /// The limit that was exceeded.
    pub limit: Option<u64>,
    /// The input format (`obj`, `ply`, `stl`, `off`, `json`, `glb`, `gltf`).
    pub format: Option<String>,
    /// The formats tried when the format could not be recognised.
    pub tried: Option<Vec<String>>,
    /// The query parameter or header at fault.
    pub parameter: Option<String>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::MeshFormat;
    use crate::formats::{Location, ReadErrorKind};

    #[test]
    fn read_errors_map_to_statuses_and_locations() {
        let e = ReadError {
            format: MeshFormat::Obj,
            kind: ReadErrorKind::IndexOutOfRange,
            location: Some(Location::Line(7)),
            message: "bad".into(),
        };
        let p = Problem::from_read_error(&e);
        assert_eq!(p.status, StatusCode::UNPROCESSABLE_ENTITY);
        let body = p.body();
        assert_eq!(body["type"], "/problems/index-out-of-range");
        assert_eq!(body["line"], 7);
        assert_eq!(body["format"], "obj");
        let e = ReadError {
            kind: ReadErrorKind::TooLarge { limit: 10 },
            location: Some(Location::Element("vertex", 3)),
            ..e
        };
        let body = Problem::from_read_error(&e).body();
        assert_eq!(
            (body["status"].as_u64(), body["limit"].as_u64()),
            (Some(413), Some(10))
        );
        assert_eq!(body["vertex"], 3);
    }
}

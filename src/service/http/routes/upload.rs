//! Reading request bodies: a mesh upload (raw bytes, or `multipart/form-data` for a glTF with
//! external files), a field upload, each within the body-read timeout.

use std::collections::HashMap;
use std::sync::Arc;

use axum::body::Bytes;
use axum::extract::{FromRequest, Multipart, Request};
use axum::http::StatusCode;

use crate::formats::{MeshFormat, sniff::sniff};
use crate::pipeline::{Input, Resources};
use crate::service::http::content_type::{FormatChoice, unrecognised};
use crate::service::http::state::AppState;
use crate::service::problem::Problem;

/// Reads the body: the raw bytes, or for `multipart/form-data` the glTF document part and the
/// other parts by file name.
pub(super) async fn read_upload(
    request: Request,
    choice: FormatChoice,
    limit: usize,
) -> Result<Input, Problem> {
    if choice == FormatChoice::Multipart {
        let mut multipart = Multipart::from_request(request, &())
            .await
            .map_err(|e| invalid_mesh(e.body_text()))?;
        let mut document: Option<(MeshFormat, Bytes)> = None;
        let mut resources = Resources::new();
        let mut others: Vec<(Option<String>, Bytes)> = Vec::new();
        loop {
            let field = match multipart.next_field().await {
                Ok(Some(f)) => f,
                Ok(None) => break,
                Err(e) => return Err(multipart_error(e.status(), e.body_text(), limit)),
            };
            let file_name = field.file_name().map(str::to_string);
            let name = field.name().map(str::to_string);
            let content_type = field.content_type().map(str::to_ascii_lowercase);
            let bytes = field
                .bytes()
                .await
                .map_err(|e| multipart_error(e.status(), e.body_text(), limit))?;
            let lower = file_name.as_deref().unwrap_or("").to_ascii_lowercase();
            let doc_format =
                if content_type.as_deref() == Some("model/gltf+json") || lower.ends_with(".gltf") {
                    Some(MeshFormat::Gltf)
                } else if content_type.as_deref() == Some("model/gltf-binary")
                    || lower.ends_with(".glb")
                {
                    Some(MeshFormat::Glb)
                } else {
                    None
                };
            match (doc_format, &document) {
                (Some(f), None) => document = Some((f, bytes)),
                _ => {
                    if let Some(n) = &file_name {
                        resources.insert(n.clone(), bytes.to_vec());
                    }
                    if let Some(n) = &name {
                        resources.entry(n.clone()).or_insert_with(|| bytes.to_vec());
                    }
                    others.push((file_name, bytes));
                }
            }
        }
        let (format, body) = match document {
            Some(d) => d,
            None => {
                // No part is marked as glTF: take the first part that sniffs as one.
                let found = others.iter().find_map(|(_, b)| match sniff(b) {
                    Some(f @ (MeshFormat::Gltf | MeshFormat::Glb)) => Some((f, b.clone())),
                    _ => None,
                });
                found.ok_or_else(|| {
                    invalid_mesh(
                        "a multipart upload needs a glTF part (a .gltf or .glb file name, or \
                         Content-Type model/gltf+json); its other parts are the files it names \
                         by uri",
                    )
                })?
            }
        };
        return Ok(Input {
            body,
            format,
            resources: Arc::new(resources),
        });
    }
    let body = read_bytes(request, limit, invalid_mesh).await?;
    let format = match choice {
        FormatChoice::Known(f) => {
            // A glTF JSON document sent as application/json is still glTF.
            if f == MeshFormat::Json && sniff(&body) == Some(MeshFormat::Gltf) {
                MeshFormat::Gltf
            } else {
                f
            }
        }
        _ => sniff(&body).ok_or_else(unrecognised)?,
    };
    Ok(Input {
        body,
        format,
        resources: Arc::new(HashMap::new()),
    })
}

fn multipart_error(status: StatusCode, text: String, limit: usize) -> Problem {
    too_large_or(
        status,
        limit,
        invalid_mesh(format!("malformed multipart body: {text}")),
    )
}

/// The body's bytes, up to `limit`; a body that cannot be read is `invalid`'s 400.
async fn read_bytes(
    request: Request,
    limit: usize,
    invalid: fn(String) -> Problem,
) -> Result<Bytes, Problem> {
    Bytes::from_request(request, &())
        .await
        .map_err(|e| too_large_or(e.status(), limit, invalid(e.body_text())))
}

/// The 413 of a body over `limit` when `status` says so, else `otherwise`.
fn too_large_or(status: StatusCode, limit: usize, otherwise: Problem) -> Problem {
    if status == StatusCode::PAYLOAD_TOO_LARGE {
        Problem::payload_too_large(limit)
    } else {
        otherwise
    }
}

fn invalid_mesh(detail: impl Into<String>) -> Problem {
    Problem::new(
        StatusCode::BAD_REQUEST,
        "invalid-mesh",
        "Invalid mesh",
        detail,
    )
}

/// Bounds the time a client may take to send its body (slow uploads hold a connection and a
/// growing buffer): past `body_read_timeout_s` the request is answered 408.
pub(super) async fn within_body_timeout<T>(
    state: &AppState,
    read: impl Future<Output = Result<T, Problem>>,
) -> Result<T, Problem> {
    let limit = state.config.body_read_timeout();
    tokio::time::timeout(limit, read)
        .await
        .unwrap_or_else(|_| Err(Problem::body_timeout(limit.as_secs())))
}

/// Reads a field upload's bytes.
pub(super) async fn read_field_body(request: Request, limit: usize) -> Result<Bytes, Problem> {
    read_bytes(request, limit, |detail| {
        Problem::new(
            StatusCode::BAD_REQUEST,
            "invalid-field",
            "Invalid field",
            detail,
        )
    })
    .await
}

//! Reading request bodies: a mesh upload (raw bytes, or `multipart/form-data`: one mesh file,
//! or a glTF with its external files), a field upload, each within the body-read timeout.

use std::collections::HashMap;
use std::sync::Arc;

use axum::body::Bytes;
use axum::extract::{FromRequest, Multipart, Request};
use axum::http::StatusCode;

use crate::formats::{MeshFormat, sniff::sniff};
use crate::pipeline::{Input, Resources};
use crate::service::http::content_type::{
    FormatChoice, format_from_name, format_of_media_type, media_type, unrecognised,
};
use crate::service::http::mistakes::{check_mesh_body, empty_body};
use crate::service::http::state::AppState;
use crate::service::problem::Problem;

/// Reads the body: the raw bytes, or for `multipart/form-data` its mesh part (a glTF document
/// with the other parts by file name, or one file in another mesh format). The classic mistakes
/// ([`check_mesh_body`]) are refused before the format is sniffed.
pub(super) async fn read_upload(
    request: Request,
    choice: FormatChoice,
    limit: usize,
) -> Result<Input, Problem> {
    if choice == FormatChoice::Multipart {
        return read_multipart(request, limit).await;
    }
    let request_type = media_type(request.headers());
    let body = read_bytes(request, limit, invalid_mesh).await?;
    let declared = match choice {
        FormatChoice::Known(f) => Some(f),
        _ => None,
    };
    check_mesh_body("the body", &body, request_type.as_deref(), declared)?;
    let format = match declared {
        Some(f) => json_or_gltf(f, &body),
        None => sniff(&body).ok_or_else(unrecognised)?,
    };
    Ok(Input {
        body,
        format,
        resources: Arc::new(HashMap::new()),
        hold: Default::default(),
    })
}

/// A glTF JSON document sent as `application/json` is still glTF.
fn json_or_gltf(declared: MeshFormat, body: &[u8]) -> MeshFormat {
    if declared == MeshFormat::Json && sniff(body) == Some(MeshFormat::Gltf) {
        MeshFormat::Gltf
    } else {
        declared
    }
}

/// One part of a multipart upload.
struct Part {
    /// The part's file name, else its field name, else its position (`#2`), for messages.
    label: String,
    content_type: Option<String>,
    file_name: Option<String>,
    bytes: Bytes,
}

impl Part {
    /// The mesh format the part declares: a known `Content-Type`, else its file name's
    /// extension; `None` when neither says (the bytes are then sniffed).
    fn declared_format(&self) -> Option<MeshFormat> {
        let by_type = self
            .content_type
            .as_deref()
            .and_then(format_of_media_type)
            .and_then(|choice| match choice {
                FormatChoice::Known(f) => Some(f),
                _ => None,
            });
        by_type.or_else(|| {
            let name = self.file_name.as_deref()?;
            format_from_name(name.rsplit_once('.')?.1)
        })
    }
}

/// A `multipart/form-data` upload: a glTF document part (by `Content-Type` or file name, else
/// the first part that sniffs as glTF) with the other parts by file name and field name; else
/// the one part in another mesh format (declared by its type or file name, or sniffed).
async fn read_multipart(request: Request, limit: usize) -> Result<Input, Problem> {
    let mut multipart = Multipart::from_request(request, &())
        .await
        .map_err(|e| invalid_mesh(e.body_text()))?;
    let mut document: Option<(MeshFormat, Bytes)> = None;
    let mut resources = Resources::new();
    let mut others: Vec<Part> = Vec::new();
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
        let doc_format = if content_type.as_deref() == Some("model/gltf+json")
            || lower.ends_with(".gltf")
        {
            Some(MeshFormat::Gltf)
        } else if content_type.as_deref() == Some("model/gltf-binary") || lower.ends_with(".glb") {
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
                let label = file_name
                    .clone()
                    .or(name)
                    .unwrap_or_else(|| format!("#{}", others.len() + 1));
                others.push(Part {
                    label,
                    content_type,
                    file_name,
                    bytes,
                });
            }
        }
    }
    // No part is marked as glTF: take the first part that sniffs as one.
    let document = document.or_else(|| {
        others.iter().find_map(|p| match sniff(&p.bytes) {
            Some(f @ (MeshFormat::Gltf | MeshFormat::Glb)) => Some((f, p.bytes.clone())),
            _ => None,
        })
    });
    let (format, body) = match document {
        Some(d) => d,
        None => single_mesh_part(others)?,
    };
    Ok(Input {
        body,
        format,
        resources: Arc::new(resources),
        hold: Default::default(),
    })
}

/// The one part of a glTF-less multipart upload in a mesh format: declared by its type or file
/// name, else sniffed. None, or several, is a problem naming the parts.
fn single_mesh_part(parts: Vec<Part>) -> Result<(MeshFormat, Bytes), Problem> {
    let mut meshes: Vec<(Part, Option<MeshFormat>, MeshFormat)> = parts
        .into_iter()
        .filter_map(|p| {
            let declared = p.declared_format();
            let format = declared.or_else(|| sniff(&p.bytes))?;
            Some((p, declared, format))
        })
        .collect();
    if meshes.len() > 1 {
        let labels: Vec<String> = meshes.iter().map(|(p, ..)| p.label.clone()).collect();
        let listed: Vec<String> = meshes
            .iter()
            .map(|(p, _, f)| format!("'{}' ({})", p.label, f.name()))
            .collect();
        return Err(Problem::new(
            StatusCode::BAD_REQUEST,
            "several-mesh-parts",
            "Several mesh parts",
            format!(
                "the multipart upload has {} mesh parts: {}; send one mesh per request",
                meshes.len(),
                listed.join(", ")
            ),
        )
        .with("parts", labels));
    }
    let Some((part, declared, format)) = meshes.pop() else {
        return Err(invalid_mesh(
            "a multipart upload needs a mesh part: one OBJ, PLY, STL, OFF or JSON file (by its \
             Content-Type, file name or bytes), or a glTF part (a .gltf or .glb file name, or \
             Content-Type model/gltf+json) whose other parts are the files it names by uri",
        ));
    };
    let what = format!("part '{}'", part.label);
    if part.bytes.is_empty() {
        return Err(empty_body(&what));
    }
    check_mesh_body(&what, &part.bytes, None, declared)?;
    Ok((json_or_gltf(format, &part.bytes), part.bytes))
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
    let body = read_bytes(request, limit, |detail| {
        Problem::new(
            StatusCode::BAD_REQUEST,
            "invalid-field",
            "Invalid field",
            detail,
        )
    })
    .await?;
    if body.is_empty() {
        return Err(empty_body("the body"));
    }
    Ok(body)
}

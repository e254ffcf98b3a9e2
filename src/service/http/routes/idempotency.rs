//! `Idempotency-Key` (IETF httpapi draft) on the job routes: the header's key, checked, and the
//! fingerprint of the request it names (route, query, the upload's format and bytes), which
//! tells a retry of the same request from another request that reuses the key.

use axum::http::HeaderMap;
use sha2::{Digest, Sha256};

use crate::pipeline::Input;
use crate::service::jobs::store::StoredParams;
use crate::service::problem::Problem;

/// The longest key taken (the draft sets none; UUIDs are 36 characters).
const MAX_KEY_LEN: usize = 255;

/// The request's `Idempotency-Key`: `None` without the header; 1 to 255 visible ASCII
/// characters (a quoted string's quotes, as the draft writes keys, are taken off), else a 400.
pub(super) fn idempotency_key(headers: &HeaderMap) -> Result<Option<String>, Problem> {
    let Some(value) = headers.get("idempotency-key") else {
        return Ok(None);
    };
    let text = value.to_str().unwrap_or_default().trim();
    let key = text
        .strip_prefix('"')
        .and_then(|t| t.strip_suffix('"'))
        .unwrap_or(text);
    let visible = |c: char| c.is_ascii_graphic() || c == ' ';
    if key.is_empty() || key.len() > MAX_KEY_LEN || !key.chars().all(visible) {
        return Err(Problem::invalid_parameter(
            "Idempotency-Key",
            format!(
                "expected 1 to {MAX_KEY_LEN} visible ASCII characters (a UUID, say), got '{}'",
                value.to_str().unwrap_or("non-ASCII bytes")
            ),
        ));
    }
    Ok(Some(key.to_string()))
}

/// The SHA-256 (hex) of what makes a job route's request: its path, its query pairs in order,
/// the upload's format and bytes, and a multipart upload's parts by name.
pub(super) fn fingerprint(path: &str, params: &StoredParams, input: &Input) -> String {
    let mut hash = Sha256::new();
    let mut field = |bytes: &[u8]| {
        hash.update((bytes.len() as u64).to_le_bytes());
        hash.update(bytes);
    };
    field(path.as_bytes());
    for (key, value) in &params.query {
        field(key.as_bytes());
        field(value.as_bytes());
    }
    field(params.format.as_bytes());
    field(input.format.name().as_bytes());
    field(&input.body);
    let mut parts: Vec<_> = input.resources.iter().collect();
    parts.sort();
    for (name, bytes) in parts {
        field(name.as_bytes());
        field(bytes);
    }
    let digest = hash.finalize();
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

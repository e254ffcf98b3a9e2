//! The upload's format: `?format=` first, then `Content-Type`, else the bytes are sniffed;
//! for mesh routes ([`choose_format`]) and field routes ([`choose_field_format`]).

use axum::http::{HeaderMap, StatusCode, header};

use crate::formats::MeshFormat;
use crate::pipeline::field::FieldFormat;
use crate::service::problem::Problem;

/// The media types of uploads and the format each means: each format's own type first (the
/// first entry of a format is the one messages suggest), then the aliases operating systems and
/// browsers give files of that format (`application/vnd.ms-pki.stl` is Windows' `.stl`,
/// `application/x-tgif` the `.obj` of `mime.types`).
pub const UPLOAD_TYPES: [(&str, MeshFormat); 18] = [
    ("model/obj", MeshFormat::Obj),
    ("model/gltf-binary", MeshFormat::Glb),
    ("model/gltf+json", MeshFormat::Gltf),
    ("model/stl", MeshFormat::Stl),
    ("model/x.stl-ascii", MeshFormat::Stl),
    ("model/x.stl-binary", MeshFormat::Stl),
    ("application/sla", MeshFormat::Stl),
    ("application/ply", MeshFormat::Ply),
    ("model/x-ply", MeshFormat::Ply),
    ("model/x-off", MeshFormat::Off),
    ("application/json", MeshFormat::Json),
    ("application/vnd.ms-pki.stl", MeshFormat::Stl),
    ("model/x-stl-ascii", MeshFormat::Stl),
    ("model/x-stl-binary", MeshFormat::Stl),
    ("application/x-ply", MeshFormat::Ply),
    ("model/x-obj", MeshFormat::Obj),
    ("text/x-obj", MeshFormat::Obj),
    ("application/x-tgif", MeshFormat::Obj),
];

/// What `curl -d` and `curl --data-binary` send when no `Content-Type` is given.
const FORM_URLENCODED: &str = "application/x-www-form-urlencoded";

/// Media types that say nothing about the format: the bytes are sniffed
/// (`application/x-www-form-urlencoded` is what `curl --data-binary` sends by default). So is
/// any `model/*` type not in [`UPLOAD_TYPES`].
const GENERIC_TYPES: [&str; 3] = ["application/octet-stream", "text/plain", FORM_URLENCODED];

/// What a media type (lower-case, no parameters) says of a mesh upload's format: `Known` for a
/// type of [`UPLOAD_TYPES`], `Sniff` for a generic one, `None` for any other type.
pub fn format_of_media_type(essence: &str) -> Option<FormatChoice> {
    if let Some((_, f)) = UPLOAD_TYPES.iter().find(|(t, _)| *t == essence) {
        return Some(FormatChoice::Known(*f));
    }
    (GENERIC_TYPES.contains(&essence) || essence.starts_with("model/"))
        .then_some(FormatChoice::Sniff)
}

/// The media type messages suggest for `format` (its first entry in [`UPLOAD_TYPES`]).
pub fn media_type_of(format: MeshFormat) -> &'static str {
    UPLOAD_TYPES
        .iter()
        .find(|(_, f)| *f == format)
        .map_or("application/octet-stream", |(t, _)| t)
}

/// Whether `essence` is `application/x-www-form-urlencoded`.
pub fn is_form_urlencoded(essence: Option<&str>) -> bool {
    essence == Some(FORM_URLENCODED)
}

/// The formats `sniff` tries, in its order (for the 415 problem's `tried`).
pub const SNIFF_ORDER: [&str; 7] = ["glb", "stl", "gltf", "json", "ply", "off", "obj"];

pub fn format_from_name(name: &str) -> Option<MeshFormat> {
    MeshFormat::ALL
        .into_iter()
        .find(|f| f.name() == name.to_ascii_lowercase())
}

/// The media type of a header, lower-cased, without parameters.
pub fn media_type(headers: &HeaderMap) -> Option<String> {
    let value = headers.get(header::CONTENT_TYPE)?.to_str().ok()?;
    let essence = value.split(';').next()?.trim().to_ascii_lowercase();
    (!essence.is_empty()).then_some(essence)
}

/// How the upload's format is decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FormatChoice {
    Known(MeshFormat),
    Multipart,
    Sniff,
}

/// `?format=` wins; then a specific `Content-Type`; generic or missing types are sniffed.
pub fn choose_format(
    query_format: Option<&str>,
    headers: &HeaderMap,
) -> Result<FormatChoice, Problem> {
    let essence = media_type(headers);
    if essence.as_deref() == Some("multipart/form-data") {
        return Ok(FormatChoice::Multipart);
    }
    if let Some(name) = query_format {
        return format_from_name(name)
            .map(FormatChoice::Known)
            .ok_or_else(|| {
                Problem::invalid_parameter(
                    "format",
                    format!("unknown format '{name}'; valid: obj, glb, gltf, stl, ply, off, json"),
                )
            });
    }
    let Some(essence) = essence else {
        return Ok(FormatChoice::Sniff);
    };
    format_of_media_type(&essence).ok_or_else(|| {
        Problem::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported-media-type",
            "Unsupported media type",
            format!(
                "Content-Type '{essence}' is not a mesh format this server reads; send one of \
                 the supported types, application/octet-stream to have the bytes sniffed, or \
                 name the format with ?format="
            ),
        )
        .with(
            "supported",
            UPLOAD_TYPES
                .iter()
                .map(|(t, _)| *t)
                .chain(["multipart/form-data"])
                .collect::<Vec<_>>(),
        )
    })
}

/// The 415 answer when sniffing recognised nothing.
pub fn unrecognised() -> Problem {
    Problem::new(
        StatusCode::UNSUPPORTED_MEDIA_TYPE,
        "unsupported-media-type",
        "Unsupported media type",
        format!(
            "the body is none of the formats tried ({}); send a Content-Type or ?format=",
            SNIFF_ORDER.join(", ")
        ),
    )
    .with("tried", SNIFF_ORDER)
}

/// The field upload's format: `?format=png|npy|json` wins, then `Content-Type`
/// (`image/png`, `application/x-npy`, `application/json`); generic or missing types are
/// sniffed from the bytes.
pub fn choose_field_format(
    query: &[(String, String)],
    headers: &HeaderMap,
    body: &[u8],
) -> Result<FieldFormat, Problem> {
    if let Some((_, name)) = query.iter().find(|(k, _)| k == "format") {
        return match name.as_str() {
            "png" => Ok(FieldFormat::Png),
            "npy" => Ok(FieldFormat::Npy),
            "json" => Ok(FieldFormat::Json),
            _ => Err(Problem::invalid_parameter(
                "format",
                format!("unknown field format '{name}'; valid: png, npy, json"),
            )),
        };
    }
    let essence = media_type(headers);
    match essence.as_deref() {
        None => {}
        Some(m) if GENERIC_TYPES.contains(&m) => {}
        Some(m) => {
            return FieldFormat::from_media_type(m).ok_or_else(|| {
                Problem::new(
                    StatusCode::UNSUPPORTED_MEDIA_TYPE,
                    "unsupported-media-type",
                    "Unsupported media type",
                    format!(
                        "Content-Type '{m}' is not a field format this server reads; send \
                         image/png, application/x-npy or application/json, or \
                         application/octet-stream to have the bytes sniffed"
                    ),
                )
                .with("supported", FIELD_TYPES)
            });
        }
    }
    FieldFormat::sniff(body).ok_or_else(|| {
        Problem::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported-media-type",
            "Unsupported media type",
            "the body is none of the field formats tried (png, npy, json); send a Content-Type \
             or ?format=",
        )
        .with("tried", ["png", "npy", "json"])
    })
}

/// The media types of field uploads.
pub const FIELD_TYPES: [&str; 3] = ["image/png", "application/x-npy", "application/json"];

#[cfg(test)]
mod tests {
    use axum::http::HeaderValue;

    use super::*;

    #[test]
    fn content_types() {
        let c = |v| {
            let mut headers = HeaderMap::new();
            headers.insert(header::CONTENT_TYPE, HeaderValue::from_static(v));
            choose_format(None, &headers)
        };
        assert_eq!(
            c("model/obj").unwrap(),
            FormatChoice::Known(MeshFormat::Obj)
        );
        assert_eq!(c("application/octet-stream").unwrap(), FormatChoice::Sniff);
        assert_eq!(
            c("multipart/form-data; boundary=x").unwrap(),
            FormatChoice::Multipart
        );
        assert_eq!(
            c("image/png").unwrap_err().status,
            StatusCode::UNSUPPORTED_MEDIA_TYPE
        );
        // The operating systems' aliases, and unknown model/* types sniffed.
        for (alias, format) in [
            ("application/vnd.ms-pki.stl", MeshFormat::Stl),
            ("application/sla", MeshFormat::Stl),
            ("model/x-stl-binary", MeshFormat::Stl),
            ("application/x-ply", MeshFormat::Ply),
            ("model/x-ply", MeshFormat::Ply),
            ("model/x-obj", MeshFormat::Obj),
            ("text/x-obj", MeshFormat::Obj),
            ("application/x-tgif", MeshFormat::Obj),
            ("model/x-off", MeshFormat::Off),
        ] {
            assert_eq!(c(alias).unwrap(), FormatChoice::Known(format), "{alias}");
        }
        assert_eq!(c("model/3mf").unwrap(), FormatChoice::Sniff);
        let supported = c("image/png").unwrap_err().extensions["supported"].clone();
        assert!(
            supported.to_string().contains("application/vnd.ms-pki.stl"),
            "{supported}"
        );
        assert_eq!(media_type_of(MeshFormat::Stl), "model/stl");
        assert_eq!(media_type_of(MeshFormat::Ply), "application/ply");
    }
}

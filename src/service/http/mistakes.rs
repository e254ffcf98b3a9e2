//! Hints for the classic upload mistakes, checked on the body before a job is made, each an
//! RFC 9457 problem with its own type (so a client can branch on it):
//!
//! | mistake | status | slug |
//! | --- | --- | --- |
//! | an empty body | 400 | `empty-body` |
//! | a file sent with `curl -d` (form-encoded, its line breaks stripped) | 400 | `form-encoded-body` |
//! | bytes whose signature names another format than the declared one | 415 | `format-mismatch` |
//!
//! Each check refuses only bodies that cannot be read as sent, so a body that would have been
//! read is never refused here.

use axum::http::StatusCode;

use crate::formats::MeshFormat;
use crate::formats::sniff::{sniff, sniff_signature};
use crate::service::http::content_type::{is_form_urlencoded, media_type_of};
use crate::service::problem::Problem;

/// The 400 of an empty body (or an empty multipart part); `what` names it ("the body", "part
/// 'file'").
pub fn empty_body(what: &str) -> Problem {
    Problem::new(
        StatusCode::BAD_REQUEST,
        "empty-body",
        "Empty body",
        format!(
            "{what} is empty: send the file's bytes (curl --data-binary @FILE, or -F file=@FILE \
             for a form upload)"
        ),
    )
}

/// Refuses a mesh body that is empty, that `curl -d` stripped of its line breaks, or whose
/// signature contradicts its declared format (`declared`: from `Content-Type`, `?format=` or a
/// multipart part's type or file name; `None` when the bytes are to be sniffed). `media_type`
/// is the request's `Content-Type` without parameters; `what` names the body in messages.
pub fn check_mesh_body(
    what: &str,
    body: &[u8],
    media_type: Option<&str>,
    declared: Option<MeshFormat>,
) -> Result<(), Problem> {
    if body.is_empty() {
        return Err(empty_body(what));
    }
    if is_form_urlencoded(media_type) && stripped_by_curl_d(body, declared) {
        return Err(Problem::new(
            StatusCode::BAD_REQUEST,
            "form-encoded-body",
            "Form-encoded body",
            format!(
                "{what} is application/x-www-form-urlencoded without a single line break, as \
                 curl -d (--data) sends a file after stripping its newlines; send the file \
                 unchanged with --data-binary @FILE (or as a form upload with -F file=@FILE)"
            ),
        ));
    }
    if let Some(declared) = declared
        && let Some(seen) = sniff_signature(body)
        && seen != declared
        // A glTF document declared as JSON is read as glTF.
        && !(declared == MeshFormat::Json && seen == MeshFormat::Gltf)
    {
        return Err(Problem::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "format-mismatch",
            "Format mismatch",
            format!(
                "{what} was declared as {declared} but this looks like {seen}: send Content-Type \
                 {seen_type} (or application/octet-stream to have the format sniffed)",
                declared = declared.name().to_ascii_uppercase(),
                seen = seen.name().to_ascii_uppercase(),
                seen_type = media_type_of(seen),
            ),
        )
        .with("declared", declared.name())
        .with("looks_like", seen.name()));
    }
    Ok(())
}

/// Whether `body` looks like a line-based text file with its line breaks removed: no CR or LF
/// at all, and declared or sniffed as OBJ or PLY (whose records are lines, so a one-line file is
/// never a mesh) or as nothing known.
fn stripped_by_curl_d(body: &[u8], declared: Option<MeshFormat>) -> bool {
    !body.iter().any(|&b| b == b'\n' || b == b'\r')
        && matches!(
            declared.or_else(|| sniff(body)),
            None | Some(MeshFormat::Obj | MeshFormat::Ply)
        )
}

#[cfg(test)]
mod tests {
    use super::*;

    const FORM: Option<&str> = Some("application/x-www-form-urlencoded");

    /// Name, body, `Content-Type`, declared format, the slug expected (`None`: accepted).
    type Case = (
        &'static str,
        &'static [u8],
        Option<&'static str>,
        Option<MeshFormat>,
        Option<&'static str>,
    );

    fn slug(result: Result<(), Problem>) -> Option<&'static str> {
        result.err().map(|p| p.slug)
    }

    #[test]
    fn each_mistake_and_what_passes() {
        let glb = b"glTF\x02\x00\x00\x00rest".as_slice();
        let obj = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".as_slice();
        let cases: [Case; 14] = [
            ("empty sniffed", b"", None, None, Some("empty-body")),
            (
                "empty declared",
                b"",
                None,
                Some(MeshFormat::Obj),
                Some("empty-body"),
            ),
            (
                "curl -d obj",
                b"v 0 0 0v 1 0 0f 1 2 3",
                FORM,
                None,
                Some("form-encoded-body"),
            ),
            (
                "curl -d comment",
                b"# exported v 0 0 0",
                FORM,
                None,
                Some("form-encoded-body"),
            ),
            (
                "curl -d ply",
                b"ply format ascii 1.0",
                FORM,
                Some(MeshFormat::Ply),
                Some("form-encoded-body"),
            ),
            ("--data-binary obj", obj, FORM, None, None),
            (
                "one-line json",
                br#"{"vertices":[],"faces":[]}"#,
                FORM,
                None,
                None,
            ),
            (
                "one-line obj, octet-stream",
                b"v 0 0 0",
                Some("application/octet-stream"),
                None,
                None,
            ),
            (
                "glb as obj",
                glb,
                Some("model/obj"),
                Some(MeshFormat::Obj),
                Some("format-mismatch"),
            ),
            (
                "ply as stl",
                b"ply\nformat ascii 1.0\n",
                None,
                Some(MeshFormat::Stl),
                Some("format-mismatch"),
            ),
            (
                "gltf as json",
                br#"{"asset":{}}"#,
                None,
                Some(MeshFormat::Json),
                None,
            ),
            (
                "obj as stl (no signature)",
                obj,
                None,
                Some(MeshFormat::Stl),
                None,
            ),
            ("glb as glb", glb, None, Some(MeshFormat::Glb), None),
            ("glb sniffed", glb, FORM, None, None),
        ];
        for (name, body, media_type, declared, expected) in cases {
            assert_eq!(
                slug(check_mesh_body("the body", body, media_type, declared)),
                expected,
                "{name}"
            );
        }
        let p = check_mesh_body("the body", glb, None, Some(MeshFormat::Obj)).unwrap_err();
        assert_eq!(p.status, StatusCode::UNSUPPORTED_MEDIA_TYPE);
        assert!(p.detail.contains("this looks like GLB"), "{}", p.detail);
        assert_eq!(p.extensions["declared"], "obj");
        assert_eq!(p.extensions["looks_like"], "glb");
        let p = check_mesh_body("the body", b"", None, None).unwrap_err();
        assert!(p.detail.contains("the body is empty"), "{}", p.detail);
        let p = check_mesh_body("the body", b"v 1 2 3", FORM, None).unwrap_err();
        assert!(p.detail.contains("--data-binary"), "{}", p.detail);
    }
}

//! The browser viewer: `GET /viewer` (the single-page app, its files embedded in the binary) and
//! `GET /viewer/{*file}` (its modules and style sheet). `GET /` sends browsers here
//! (`http::openapi::root`).
//!
//! The URLs mirror `viewer/`: `/viewer` is `index.html`, `/viewer/viewer.css`, the page's own ES
//! modules `/viewer/src/*.js` as written, and `/viewer/vendor/three.js`, the one built file (the
//! parts of three.js the page uses, bundled by `viewer/build.mjs` and committed, so that
//! `cargo build` never needs Node). `/viewer/colormap_tables.js` is written here, from the
//! service's own colour maps, so that the page colours exactly as a GLB plot's `COLOR_0`.
//!
//! The files are served with a weak `ETag` (the response may be gzipped by the router's
//! compression layer, so the tag names the content, not the bytes on the wire),
//! `Cache-Control: no-cache` (revalidate, then 304) and a `Content-Security-Policy` that lets
//! the page load and connect to nothing but this server. WebGL needs no CSP source of its own;
//! `blob:` images are the downloads and the field previews the page makes itself.

use std::sync::LazyLock;

use axum::extract::Path;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Redirect, Response};

use crate::formats::gltf::colormap::Colormap;
use crate::service::problem::Problem;

/// The viewer's `Content-Security-Policy`: scripts, styles and requests from this origin
/// only; images also from `blob:` (the denoised PNG shown before/after, screenshots) and
/// `data:`; no frames, plugins, base or form targets elsewhere.
pub const VIEWER_CSP: &str = "default-src 'self'; script-src 'self'; style-src 'self'; \
                              img-src 'self' blob: data:; connect-src 'self'; worker-src 'self' \
                              blob:; object-src 'none'; base-uri 'none'; form-action 'none'; \
                              frame-ancestors 'none'";

/// One embedded file of `viewer/`: its bytes, media type and ETag.
struct Asset {
    bytes: &'static [u8],
    media_type: &'static str,
    etag: String,
}

impl Asset {
    fn new(bytes: &'static [u8], media_type: &'static str) -> Self {
        Asset {
            bytes,
            media_type,
            etag: format!("W/\"{:016x}\"", fnv1a(bytes)),
        }
    }
}

/// FNV-1a, 64 bit: a tag that changes with the content (not a security property).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The bytes of a file under `viewer/`, embedded at build time.
macro_rules! viewer_file {
    ($path:literal) => {
        include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/viewer/", $path))
    };
}

const JAVASCRIPT: &str = "text/javascript; charset=utf-8";

static INDEX: LazyLock<Asset> =
    LazyLock::new(|| Asset::new(viewer_file!("index.html"), "text/html; charset=utf-8"));

/// A file of `viewer/` served at `/viewer/` + its path there.
macro_rules! served {
    ($path:literal, $media_type:expr) => {
        ($path, Asset::new(viewer_file!($path), $media_type))
    };
}

/// Every file under `/viewer/` but the page, by its path there (which is its path in `viewer/`).
static FILES: LazyLock<Vec<(&'static str, Asset)>> = LazyLock::new(|| {
    let tables = colormap_tables_js().leak().as_bytes();
    vec![
        served!("viewer.css", "text/css; charset=utf-8"),
        served!("src/main.js", JAVASCRIPT),
        served!("src/api.js", JAVASCRIPT),
        served!("src/scene.js", JAVASCRIPT),
        served!("src/colormaps.js", JAVASCRIPT),
        served!("src/lod.js", JAVASCRIPT),
        served!("vendor/three.js", JAVASCRIPT),
        ("colormap_tables.js", Asset::new(tables, JAVASCRIPT)),
    ]
});

/// How many evenly spaced entries each map gets in `colormap_tables.js` (as many as the
/// service's own tables hold, so nothing is lost).
const TABLE_ENTRIES: usize = 256;

/// `colormap_tables.js`: `export const COLORMAP_TABLES = { viridis: [r, g, b, ...], ... }`, every
/// [`Colormap`] by its `?colormap=` name, [`TABLE_ENTRIES`] sRGB triples in [0, 1] sampled evenly
/// from [`Colormap::srgb`] (the colours the GLB plots bake, before their linear conversion).
fn colormap_tables_js() -> String {
    let mut js = String::from(
        "// Written by the service (src/service/http/routes/viewer.rs) from its own colour maps.\n\
         export const COLORMAP_TABLES = {\n",
    );
    for name in Colormap::NAMES {
        let map: Colormap = name.parse().expect("a name of NAMES");
        let entries: Vec<String> = (0..TABLE_ENTRIES)
            .flat_map(|i| map.srgb(i as f64 / (TABLE_ENTRIES - 1) as f64))
            .map(|c| format!("{c:.4}"))
            .collect();
        js.push_str(&format!("  {name}: [{}],\n", entries.join(",")));
    }
    js.push_str("};\n");
    js
}

/// 200 with the file, or 304 when `If-None-Match` names its tag.
fn serve(asset: &Asset, request: &HeaderMap) -> Response {
    let etag = HeaderValue::from_str(&asset.etag).expect("hex digits");
    let fresh = request
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|tags| {
            tags.split(',').any(|t| {
                let t = t.trim();
                t == "*" || t.trim_start_matches("W/") == asset.etag.trim_start_matches("W/")
            })
        });
    let mut response = if fresh {
        StatusCode::NOT_MODIFIED.into_response()
    } else {
        let mut r = asset.bytes.into_response();
        r.headers_mut().insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static(asset.media_type),
        );
        r
    };
    let h = response.headers_mut();
    h.insert(header::ETAG, etag);
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(VIEWER_CSP),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    response
}

/// The viewer: a page that opens a mesh, shows its curvature and smooths it.
///
/// A single-page app embedded in the binary (three.js, bundled): drop a mesh (or a `.gltf`
/// with its files, or a PNG field) and it analyses it through the public v1 routes (async
/// jobs with progress and cancel), colours it on the GPU by any scalar of the result, shows
/// the summary and vertex values, smooths it and downloads the results. It loads nothing
/// from any other host. `ETag` and `If-None-Match` (304) as for its files.
#[utoipa::path(
    get,
    path = "/viewer",
    tag = "service",
    responses(
        (
            status = 200,
            description = "The viewer's HTML page",
            body = String,
            content_type = "text/html; charset=utf-8",
            headers(
                ("ETag" = String, description = "Weak tag of the page's content"),
                (
                    "Content-Security-Policy" = String,
                    description = "`default-src 'self'; script-src 'self'; ...; connect-src \
                                   'self'; ...`: nothing from other hosts"
                ),
            )
        ),
        (status = 304, description = "Not modified (`If-None-Match` named the current tag)"),
    )
)]
pub async fn viewer_page(request: HeaderMap) -> Response {
    serve(&INDEX, &request)
}

/// One of the viewer's files: its style sheet, ES modules and the three.js bundle.
#[utoipa::path(
    get,
    path = "/viewer/{file}",
    tag = "service",
    params((
        "file" = String,
        Path,
        description = "`viewer.css`, `src/main.js` (and the other modules it imports), \
                       `vendor/three.js` or `colormap_tables.js`"
    )),
    responses(
        (
            status = 200,
            description = "The file (`text/javascript` or `text/css`), with `ETag`",
            body = String,
            content_type = "text/javascript; charset=utf-8"
        ),
        (status = 304, description = "Not modified (`If-None-Match` named the current tag)"),
        (
            status = 404,
            description = "No such file",
            body = crate::service::problem::ProblemSchema,
            content_type = "application/problem+json"
        ),
    )
)]
pub async fn viewer_file(Path(file): Path<String>, request: HeaderMap) -> Response {
    if file == "index.html" {
        return Redirect::permanent("/viewer").into_response();
    }
    match FILES.iter().find(|(path, _)| *path == file) {
        Some((_, asset)) => serve(asset, &request),
        None => Problem::not_found(format!("the viewer has no file {file:?}")).into_response(),
    }
}

/// `/viewer/` (with the slash) is the viewer too.
pub(crate) async fn viewer_slash() -> Redirect {
    Redirect::permanent("/viewer")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn etags_follow_the_content() {
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_ne!(fnv1a(b"a"), fnv1a(b"b"));
        assert!(INDEX.etag.starts_with("W/\"") && INDEX.etag.len() == 20);
    }
}

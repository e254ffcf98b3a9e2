//! Request parsing through the real server: how every POST route reads its body, headers and
//! query string.

use std::time::{Duration, Instant};

use beltrami::formats::npy::{Dtype, write_npy};
use reqwest::StatusCode;
use reqwest::header::CONTENT_TYPE;
use serde_json::json;

use super::support::*;

/// A 6 x 7 float64 `.npy` image.
fn npy_image() -> Vec<u8> {
    let values: Vec<f64> = (0..42).map(|i| ((i * 7) % 11) as f64).collect();
    write_npy(&[6, 7], Dtype::F8, false, &values).unwrap()
}

/// The octahedron as a JSON complex in R^4.
fn json_complex() -> Vec<u8> {
    octa_complex(|p| vec![p[0], p[1], p[2], 0.5 * p[0]])
}

/// A request to make: path with query, Content-Type, body.
type Route = (&'static str, &'static str, Vec<u8>);

/// A small body the route of `path` takes: the octahedron as OBJ for the mesh routes, the
/// `.npy` image for `/v1/fields/curvature`, the JSON complex for `/v1/fields/smooth`.
fn body_for(path: &str) -> Vec<u8> {
    if path.starts_with("/v1/fields/curvature") {
        npy_image()
    } else if path.starts_with("/v1/fields/smooth") {
        json_complex()
    } else {
        obj()
    }
}

/// The four POST routes, each with a small body it takes and a cheap query.
fn routes() -> [Route; 4] {
    [
        ("/v1/curvature?area=mixed", "model/obj"),
        ("/v1/smooth?steps=1", "model/obj"),
        ("/v1/fields/curvature?area=mixed", "application/x-npy"),
        ("/v1/fields/smooth?steps=1", "application/json"),
    ]
    .map(|(path, content_type)| (path, content_type, body_for(path)))
}

/// Every route negotiates `type/*` and `*/*` with q-values the same way: the q of the most
/// specific matching range, ties to the more specific range, then to the route's order.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn accept_wildcards_and_q_values_on_every_route() {
    let s = Server::default().await;
    let [curvature, smooth, field_curvature, field_smooth] = routes();
    let cases: [(&Route, &str, Option<&str>); 19] = [
        (&curvature, "application/*", Some("application/json")),
        (&curvature, "*/*", Some("application/json")),
        (&curvature, "model/*", Some("model/gltf-binary")),
        (
            &curvature,
            "application/json;q=0, application/*",
            Some("application/x-npz"),
        ),
        (&curvature, "image/*", None),
        // PLY is the first `application/` mesh format on offer.
        (&smooth, "application/*", Some("application/ply")),
        (&smooth, "*/*", Some("model/gltf-binary")),
        (&smooth, "model/*", Some("model/gltf-binary")),
        (
            &smooth,
            "application/ply;q=0, application/*",
            Some("application/json"),
        ),
        (&smooth, "*/*;q=0.2, model/obj;q=0.5", Some("model/obj")),
        (
            &smooth,
            "application/*;q=0, */*;q=0.1",
            Some("model/gltf-binary"),
        ),
        (&smooth, "text/*", None),
        (&field_curvature, "application/*", Some("application/json")),
        (
            &field_curvature,
            "application/*;q=0.5, application/x-npz",
            Some("application/x-npz"),
        ),
        (&field_curvature, "*/*", Some("application/json")),
        (&field_curvature, "image/*", None),
        (&field_smooth, "application/*", Some("application/json")),
        (&field_smooth, "*/*;q=0.3", Some("application/json")),
        (&field_smooth, "image/*, application/json;q=0", None),
    ];
    for ((path, content_type, body), accept, expected) in cases {
        let r = s
            .post_accept(path, content_type, accept, body.clone())
            .await;
        match expected {
            Some(media) => {
                assert_eq!(r.status(), StatusCode::OK, "{path} Accept: {accept}");
                assert_eq!(r.headers()[CONTENT_TYPE], media, "{path} Accept: {accept}");
            }
            None => {
                expect_problem(r, 406, "not-acceptable").await;
            }
        }
    }
    s.shutdown().await.unwrap();
}

/// A parameter given twice is a 400 naming it on every route (it used to be last-wins).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn repeated_query_parameters_are_refused_on_every_route() {
    let s = Server::default().await;
    let cases = [
        ("/v1/curvature?area=mixed&area=voronoi", "area"),
        ("/v1/smooth?steps=1&steps=7", "steps"),
        (
            "/v1/smooth?method=implicit&steps=1&method=anisotropic",
            "method",
        ),
        ("/v1/fields/curvature?spacing=1&spacing=1", "spacing"),
        ("/v1/fields/smooth?steps=1&steps=7", "steps"),
        (
            "/v1/fields/smooth?method=isotropic&method=anisotropic",
            "method",
        ),
        // Even where both values agree, or the parameter is the format.
        ("/v1/curvature?format=obj&format=obj", "format"),
    ];
    for (path, parameter) in cases {
        let r = s
            .post(path, Some("application/octet-stream"), body_for(path))
            .await;
        let body = expect_problem(r, 400, "invalid-parameter").await;
        assert_eq!(body["parameter"], parameter, "{path}: {body}");
        assert!(
            body["detail"].as_str().unwrap().contains("2 times"),
            "{path}: {body}"
        );
    }
    s.shutdown().await.unwrap();
}

/// Booleans are `true`/`false` in any case or `1`/`0` on every route; anything else is a 400
/// naming the parameter and the spellings.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn booleans_have_one_spelling_everywhere() {
    let s = Server::default().await;
    for query in [
        "fix_boundary=FALSE",
        "rebuild_operator=1",
        "preserve_volume=True",
        "straighten_features=0",
    ] {
        let r = s
            .post(
                &format!("/v1/smooth?steps=1&{query}"),
                Some("model/obj"),
                obj(),
            )
            .await;
        assert_eq!(r.status(), StatusCode::OK, "{query}");
    }
    let r = s
        .post(
            "/v1/fields/smooth?steps=1&rebuild_operator=FALSE",
            Some("application/json"),
            json_complex(),
        )
        .await;
    assert_eq!(r.status(), StatusCode::OK);
    for (path, parameter, body) in [
        ("/v1/smooth?preserve_volume=no", "preserve_volume", obj()),
        ("/v1/smooth?fix_boundary=yes", "fix_boundary", obj()),
        (
            "/v1/smooth?rebuild_operator=%20true",
            "rebuild_operator",
            obj(),
        ),
        (
            "/v1/fields/smooth?rebuild_operator=on",
            "rebuild_operator",
            json_complex(),
        ),
    ] {
        let r = s.post(path, Some("application/octet-stream"), body).await;
        let body = expect_problem(r, 400, "invalid-parameter").await;
        assert_eq!(body["parameter"], parameter, "{path}");
        let detail = body["detail"].as_str().unwrap();
        assert!(
            detail.contains("true or false (any case), 1 or 0"),
            "{path}: {detail}"
        );
    }
    s.shutdown().await.unwrap();
}

/// A PLY header of thousands of lines is refused at the limit (413, naming it and the line)
/// at once, instead of being parsed in quadratic time.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ply_headers_are_bounded() {
    let s = Server::default().await;
    let elements: String = (0..100_000).map(|i| format!("element e{i} 0\n")).collect();
    let body = format!(
        "ply\nformat ascii 1.0\n{elements}element vertex 3\nproperty float x\nproperty float y\n\
         property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\
         0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"
    );
    let start = Instant::now();
    let r = s
        .post("/v1/curvature", Some("application/ply"), body.into_bytes())
        .await;
    let body = expect_problem(r, 413, "limit-exceeded").await;
    assert!(
        start.elapsed() < Duration::from_secs(5),
        "{:?}",
        start.elapsed()
    );
    assert_eq!(
        (&body["format"], &body["limit"], &body["line"]),
        (&json!("ply"), &json!(4096), &json!(4097)),
        "{body}"
    );
    assert!(
        body["detail"].as_str().unwrap().contains("4096 lines"),
        "{body}"
    );
    s.shutdown().await.unwrap();
}

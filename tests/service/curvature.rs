//! `POST /v1/curvature` on meshes in R^3 through the real server: every input format and
//! output representation, gzip, concurrent clients, and the problems for bad input.

use std::time::Duration;

use beltrami::service::ServiceConfig;
use reqwest::StatusCode;
use reqwest::header::{CONTENT_ENCODING, CONTENT_TYPE};
use serde_json::{Value, json};

use super::support::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_input_format() {
    let s = Server::default().await;
    let cases: Vec<(&str, Option<&str>, Vec<u8>, usize)> = vec![
        ("obj", Some("model/obj"), obj(), 6),
        ("off", Some("model/x-off"), off(), 6),
        ("ply ascii", Some("application/ply"), ply_ascii(), 6),
        ("ply binary", Some("application/ply"), ply_binary(), 6),
        ("stl ascii", Some("model/stl"), stl_ascii(), 24),
        ("stl binary", Some("model/stl"), stl_binary(), 24),
        ("json", Some("application/json"), json_mesh(), 6),
        ("glb", Some("model/gltf-binary"), glb(), 6),
        ("gltf", Some("model/gltf+json"), gltf_data_uri(), 6),
        // Sniffed: no Content-Type, octet-stream, and curl's default form type.
        ("obj sniffed", None, obj(), 6),
        (
            "ply sniffed",
            Some("application/octet-stream"),
            ply_binary(),
            6,
        ),
        (
            "stl sniffed",
            Some("application/x-www-form-urlencoded"),
            stl_binary(),
            24,
        ),
        ("off sniffed", None, off(), 6),
        ("glb sniffed", None, glb(), 6),
        ("gltf sniffed", None, gltf_data_uri(), 6),
        ("json sniffed", None, json_mesh(), 6),
    ];
    for (name, content_type, body, n) in cases {
        let r = s.post("/v1/curvature", content_type, body).await;
        assert_eq!(r.status(), StatusCode::OK, "{name}");
        assert_eq!(r.headers()[CONTENT_TYPE], "application/json", "{name}");
        assert!(r.headers().contains_key("content-location"), "{name}");
        assert_octahedron(&json_of(r).await, n);
    }
    // ?format= wins over a generic type.
    let path = "/v1/curvature?format=obj&quantities=k1,k2";
    let r = s.post(path, Some("text/plain"), obj()).await;
    let body = json_of(r).await;
    assert_eq!(body["quantities"], json!(["k1", "k2", "vertex_status"]));
    assert!(body["vertex_status"].is_array(), "nulls stay explained");
    assert!(body.get("mean_curvature").is_none());
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn output_representations() {
    let s = Server::default().await;
    let post = async |accept: &str, body: Vec<u8>, ct: &str| {
        let path = "/v1/curvature?color_by=gaussian_curvature&color_range=0,2";
        s.post_accept(path, ct, accept, body).await
    };
    let r = post("application/x-npz", obj(), "model/obj").await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()[CONTENT_TYPE], "application/x-npz");
    let bytes = r.bytes().await.unwrap();
    assert_eq!(&bytes[..2], b"PK");
    assert!(contains_bytes(&bytes, b"mean_curvature.npy"));
    let r = post("model/gltf-binary", obj(), "model/obj").await;
    assert_eq!(r.headers()[CONTENT_TYPE], "model/gltf-binary");
    let bytes = r.bytes().await.unwrap();
    assert_eq!(&bytes[..4], b"glTF");
    assert!(contains_bytes(&bytes, b"_GAUSSIAN_CURVATURE") && contains_bytes(&bytes, b"COLOR_0"));
    let r = post("model/gltf-binary", glb(), "model/gltf-binary").await;
    let bytes = r.bytes().await.unwrap();
    assert!(contains_bytes(&bytes, b"_K1"));
    let r = post("application/x-npz", gltf_data_uri(), "model/gltf+json").await;
    assert_eq!(r.status(), StatusCode::OK);
    let r = post("text/html", obj(), "model/obj").await;
    expect_problem(r, 406, "not-acceptable").await;
    // Bad parameters.
    for q in [
        "quantities=k3",
        "color_by=normals",
        "color_range=1",
        "weld=-1",
        "area=huge",
        "bogus=1",
        "format=png",
    ] {
        let r = s
            .post(&format!("/v1/curvature?{q}"), Some("model/obj"), obj())
            .await;
        expect_problem(r, 400, "invalid-parameter").await;
    }
    // Request id: generated, or the client's echoed.
    let r = s.get_with("/healthz", &[("x-request-id", "abc-123")]).await;
    assert_eq!(r.headers()["x-request-id"], "abc-123");
    let r = s.get("/healthz").await;
    assert!(!r.headers()["x-request-id"].is_empty());
    s.shutdown().await.unwrap();
}

/// name, Content-Type, body, expected status, expected problem slug.
type BadCase = (
    &'static str,
    Option<&'static str>,
    Vec<u8>,
    u16,
    &'static str,
);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_input_is_a_problem_never_a_500() {
    let s = Server::start(ServiceConfig {
        max_vertices: 1000,
        body_limit_bytes: 64 * 1024,
        ..config()
    })
    .await;
    let mut truncated_ply = ply_binary();
    truncated_ply.truncate(truncated_ply.len() - 7);
    let cases: Vec<BadCase> = vec![
        (
            "garbage",
            None,
            b"\x00\x01garbage".to_vec(),
            415,
            "unsupported-media-type",
        ),
        (
            "garbage obj",
            Some("model/obj"),
            b"v 1 2\nf x y z\n".to_vec(),
            400,
            "invalid-mesh",
        ),
        (
            "image",
            Some("image/png"),
            obj(),
            415,
            "unsupported-media-type",
        ),
        ("obj as stl", Some("model/stl"), obj(), 400, "invalid-mesh"),
        (
            "obj index",
            Some("model/obj"),
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n".to_vec(),
            422,
            "index-out-of-range",
        ),
        (
            "obj nan",
            Some("model/obj"),
            b"v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec(),
            422,
            "non-finite-coordinate",
        ),
        (
            "obj empty",
            Some("model/obj"),
            b"# nothing\n".to_vec(),
            422,
            "empty-mesh",
        ),
        (
            "obj repeated",
            Some("model/obj"),
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 1 2\n".to_vec(),
            422,
            "repeated-vertex",
        ),
        (
            "ply truncated",
            Some("application/ply"),
            truncated_ply,
            400,
            "invalid-mesh",
        ),
        (
            "ply index",
            Some("application/ply"),
            format!(
                "{}0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n",
                ply_header("ascii", 3, 1)
            )
            .into_bytes(),
            422,
            "index-out-of-range",
        ),
        (
            "ply too many",
            Some("application/ply"),
            ply_header("binary_little_endian", 1_000_000_000, 1).into_bytes(),
            413,
            "limit-exceeded",
        ),
        (
            "stl truncated",
            Some("model/stl"),
            stl_binary()[..120].to_vec(),
            400,
            "invalid-mesh",
        ),
        (
            "stl empty",
            Some("model/stl"),
            b"solid x\nendsolid x\n".to_vec(),
            422,
            "empty-mesh",
        ),
        (
            "off truncated",
            Some("model/x-off"),
            b"OFF\n3 1 0\n0 0 0\n1 0 0\n".to_vec(),
            400,
            "invalid-mesh",
        ),
        (
            "json malformed",
            Some("application/json"),
            b"{\"vertices\": [[0,0,0],".to_vec(),
            400,
            "invalid-mesh",
        ),
        (
            "json index",
            Some("application/json"),
            br#"{"vertices":[[0,0,0],[1,0,0],[0,1,0]],"faces":[[0,1,3]]}"#.to_vec(),
            422,
            "index-out-of-range",
        ),
        (
            "json huge",
            Some("application/json"),
            br#"{"vertices":[[0,0,1e999],[1,0,0],[0,1,0]],"faces":[[0,1,2]]}"#.to_vec(),
            422,
            "non-finite-coordinate",
        ),
        (
            "json empty",
            Some("application/json"),
            br#"{"vertices":[],"faces":[]}"#.to_vec(),
            422,
            "empty-mesh",
        ),
        (
            "glb garbage",
            Some("model/gltf-binary"),
            b"glTF\x02\x00\x00\x00garbage".to_vec(),
            400,
            "invalid-mesh",
        ),
        (
            "gltf garbage",
            Some("model/gltf+json"),
            b"{\"asset\": 3}".to_vec(),
            400,
            "invalid-mesh",
        ),
        (
            "too large",
            Some("model/obj"),
            vec![b'#'; 100 * 1024],
            413,
            "limit-exceeded",
        ),
    ];
    for (name, content_type, body, status, slug) in cases {
        let r = s.post("/v1/curvature", content_type, body).await;
        let body = expect_problem(r, status, slug).await;
        println!("{name}: {body}");
    }
    // Locations are named.
    let bad_index = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n".to_vec();
    let r = s.post("/v1/curvature", Some("model/obj"), bad_index).await;
    assert_eq!(
        expect_problem(r, 422, "index-out-of-range").await["line"],
        4
    );
    let r = s
        .post("/v1/curvature", None, b"\x00\x01garbage".to_vec())
        .await;
    let tried = expect_problem(r, 415, "unsupported-media-type").await["tried"].clone();
    assert!(tried.as_array().unwrap().len() >= 5, "{tried}");
    let r = s.get("/nowhere").await;
    expect_problem(r, 404, "not-found").await;
    // A declared length above the limit is refused before the body is sent (no `100 Continue`).
    {
        use tokio::io::{AsyncReadExt, AsyncWriteExt};
        let address = s.address();
        let mut stream = tokio::net::TcpStream::connect(address).await.unwrap();
        let head = format!(
            "POST /v1/curvature HTTP/1.1\r\nHost: {address}\r\nContent-Type: model/obj\r\n\
             Content-Length: 99999999999\r\nExpect: 100-continue\r\n\r\n"
        );
        stream.write_all(head.as_bytes()).await.unwrap();
        let mut answer = vec![0; 4096];
        let n = tokio::time::timeout(Duration::from_secs(10), stream.read(&mut answer))
            .await
            .expect("answered without the body")
            .unwrap();
        let answer = String::from_utf8_lossy(&answer[..n]);
        assert!(answer.starts_with("HTTP/1.1 413"), "{answer}");
        assert!(answer.contains("application/problem+json"), "{answer}");
    }
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_clients() {
    let s = Server::default().await;
    let mut tasks = Vec::new();
    for k in 0..12 {
        let api = s.api();
        let body = if k % 2 == 0 { obj() } else { stl_binary() };
        tasks.push(tokio::spawn(async move {
            json_of(api.post("/v1/curvature", None, body).await).await
        }));
    }
    for (k, t) in tasks.into_iter().enumerate() {
        assert_octahedron(&t.await.unwrap(), if k % 2 == 0 { 6 } else { 24 });
    }
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn gzip_when_the_client_accepts_it() {
    use std::io::Read as _;
    let s = Server::default().await;
    let plain = s.post("/v1/curvature", Some("model/obj"), obj()).await;
    assert_eq!(plain.status(), StatusCode::OK);
    assert!(!plain.headers().contains_key(CONTENT_ENCODING));
    let plain: Value = serde_json::from_slice(&plain.bytes().await.unwrap()).unwrap();
    let headers = [("content-type", "model/obj"), ("accept-encoding", "gzip")];
    let r = s.post_with("/v1/curvature", &headers, obj()).await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()[CONTENT_ENCODING], "gzip");
    assert_eq!(r.headers()[CONTENT_TYPE], "application/json");
    let compressed = r.bytes().await.unwrap();
    assert_eq!(&compressed[..2], [0x1f, 0x8b], "gzip magic");
    let mut decoded = Vec::new();
    flate2::read::GzDecoder::new(&compressed[..])
        .read_to_end(&mut decoded)
        .unwrap();
    let decoded: Value = serde_json::from_slice(&decoded).unwrap();
    assert_eq!(decoded, plain);
    assert_octahedron(&decoded, 6);
    s.shutdown().await.unwrap();
}

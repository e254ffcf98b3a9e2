//! The real server, started in-process on 127.0.0.1:0 with `service::run`, driven with reqwest.

use std::time::{Duration, Instant};

use base64::Engine as _;
use beltrami::service::{self, ServiceConfig};
use reqwest::StatusCode;
use reqwest::header::{ACCEPT, CONTENT_TYPE};
use serde_json::{Value, json};
use tokio::sync::oneshot;

mod complexes;
mod connections;
mod fields;
mod requests;
mod smooth;

/// A server on an ephemeral port; dropped, it shuts down.
struct Server {
    base: String,
    client: reqwest::Client,
    stop: Option<oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<std::io::Result<()>>>,
}

impl Server {
    async fn start(config: ServiceConfig) -> Self {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let base = format!("http://{}", listener.local_addr().unwrap());
        let (stop, rx) = oneshot::channel::<()>();
        let task = tokio::spawn(service::run(listener, config, async {
            let _ = rx.await;
        }));
        Server {
            base,
            client: reqwest::Client::new(),
            stop: Some(stop),
            task: Some(task),
        }
    }

    async fn default() -> Self {
        Self::start(config()).await
    }

    fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    async fn post(
        &self,
        path: &str,
        content_type: Option<&str>,
        body: Vec<u8>,
    ) -> reqwest::Response {
        let mut r = self.client.post(self.url(path)).body(body);
        if let Some(t) = content_type {
            r = r.header(CONTENT_TYPE, t);
        }
        r.send().await.unwrap()
    }

    async fn shutdown(mut self) -> std::io::Result<()> {
        let _ = self.stop.take().unwrap().send(());
        self.task.take().unwrap().await.unwrap()
    }
}

fn config() -> ServiceConfig {
    ServiceConfig {
        workers: 2,
        compute_threads: 2,
        ..ServiceConfig::default()
    }
}

// ---------------------------------------------------------------- fixtures (an octahedron)

const OCTA_V: [[f64; 3]; 6] = [
    [1.0, 0.0, 0.0],
    [-1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, 0.0, 1.0],
    [0.0, 0.0, -1.0],
];
/// Counter-clockwise seen from outside.
const OCTA_F: [[u32; 3]; 8] = [
    [0, 2, 4],
    [2, 1, 4],
    [1, 3, 4],
    [3, 0, 4],
    [2, 0, 5],
    [1, 2, 5],
    [3, 1, 5],
    [0, 3, 5],
];

fn obj() -> Vec<u8> {
    let mut s = String::from("# octahedron\n");
    for v in OCTA_V {
        s += &format!("v {} {} {}\n", v[0], v[1], v[2]);
    }
    for f in OCTA_F {
        s += &format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1);
    }
    s.into_bytes()
}

fn off() -> Vec<u8> {
    let mut s = String::from("OFF\n6 8 0\n");
    for v in OCTA_V {
        s += &format!("{} {} {}\n", v[0], v[1], v[2]);
    }
    for f in OCTA_F {
        s += &format!("3 {} {} {}\n", f[0], f[1], f[2]);
    }
    s.into_bytes()
}

fn ply_header(format: &str, vertices: usize, faces: usize) -> String {
    format!(
        "ply\nformat {format} 1.0\nelement vertex {vertices}\nproperty float x\nproperty float y\n\
         property float z\nelement face {faces}\nproperty list uchar int vertex_indices\nend_header\n"
    )
}

fn ply_ascii() -> Vec<u8> {
    let mut s = ply_header("ascii", 6, 8);
    for v in OCTA_V {
        s += &format!("{} {} {}\n", v[0], v[1], v[2]);
    }
    for f in OCTA_F {
        s += &format!("3 {} {} {}\n", f[0], f[1], f[2]);
    }
    s.into_bytes()
}

fn ply_binary() -> Vec<u8> {
    let mut out = ply_header("binary_little_endian", 6, 8).into_bytes();
    for v in OCTA_V {
        for c in v {
            out.extend_from_slice(&(c as f32).to_le_bytes());
        }
    }
    for f in OCTA_F {
        out.push(3);
        for i in f {
            out.extend_from_slice(&(i as i32).to_le_bytes());
        }
    }
    out
}

fn stl_ascii() -> Vec<u8> {
    let mut s = String::from("solid octa\n");
    for f in OCTA_F {
        s += "facet normal 0 0 0\nouter loop\n";
        for i in f {
            let v = OCTA_V[i as usize];
            s += &format!("vertex {} {} {}\n", v[0], v[1], v[2]);
        }
        s += "endloop\nendfacet\n";
    }
    s += "endsolid octa\n";
    s.into_bytes()
}

fn stl_binary() -> Vec<u8> {
    let mut out = vec![0u8; 80];
    out.extend_from_slice(&(OCTA_F.len() as u32).to_le_bytes());
    for f in OCTA_F {
        out.extend_from_slice(&[0u8; 12]);
        for i in f {
            for c in OCTA_V[i as usize] {
                out.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&[0, 0]);
    }
    out
}

fn json_mesh() -> Vec<u8> {
    serde_json::to_vec(&json!({"vertices": OCTA_V, "faces": OCTA_F})).unwrap()
}

fn glb() -> Vec<u8> {
    beltrami::formats::gltf::mesh_to_glb(&OCTA_V, &OCTA_F, &[], None, None)
}

/// The octahedron's buffer (positions f32 then u32 indices) and a `.gltf` JSON using `uri`.
fn gltf_parts(uri: &str) -> (Vec<u8>, Vec<u8>) {
    let mut bin = Vec::new();
    for v in OCTA_V {
        for c in v {
            bin.extend_from_slice(&(c as f32).to_le_bytes());
        }
    }
    for f in OCTA_F {
        for i in f {
            bin.extend_from_slice(&i.to_le_bytes());
        }
    }
    let doc = json!({
        "asset": {"version": "2.0"},
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"name": "octa", "primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "buffers": [{"byteLength": bin.len(), "uri": uri}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 72},
            {"buffer": 0, "byteOffset": 72, "byteLength": 96}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 6, "type": "VEC3",
             "min": [-1.0, -1.0, -1.0], "max": [1.0, 1.0, 1.0]},
            {"bufferView": 1, "componentType": 5125, "count": 24, "type": "SCALAR"}
        ]
    });
    (serde_json::to_vec(&doc).unwrap(), bin)
}

fn gltf_data_uri() -> Vec<u8> {
    let (_, bin) = gltf_parts("");
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bin)
    );
    gltf_parts(&uri).0
}

async fn json_of(r: reqwest::Response) -> Value {
    r.json().await.unwrap()
}

/// Asserts a problem response and returns its body.
async fn problem(r: reqwest::Response, status: u16, slug: &str) -> Value {
    assert_eq!(r.status().as_u16(), status, "{:?}", r.headers());
    assert_eq!(r.headers()[CONTENT_TYPE], "application/problem+json");
    let body = json_of(r).await;
    assert_eq!(body["type"], format!("/problems/{slug}"), "{body}");
    assert_eq!(body["status"], status);
    assert!(
        body["title"].is_string() && body["detail"].is_string(),
        "{body}"
    );
    body
}

fn assert_octahedron(body: &Value, vertex_count: usize) {
    assert_eq!(body["vertex_count"], vertex_count, "{body}");
    let h = body["mean_curvature"].as_array().unwrap();
    assert_eq!(h.len(), vertex_count);
    let h0 = h[0].as_f64().unwrap();
    assert!(h0 > 0.0, "H > 0 on a CCW-wound closed surface: {h0}");
    for x in h {
        assert!(
            (x.as_f64().unwrap() - h0).abs() < 1e-6,
            "symmetric: {x} vs {h0}"
        );
    }
    assert_eq!(body["summary"]["euler_characteristic"], 2);
}

// ---------------------------------------------------------------- tests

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
    let r = s
        .post(
            "/v1/curvature?format=obj&quantities=k1,k2",
            Some("text/plain"),
            obj(),
        )
        .await;
    let body = json_of(r).await;
    assert_eq!(body["quantities"], json!(["k1", "k2", "vertex_status"]));
    assert!(body["vertex_status"].is_array(), "nulls stay explained");
    assert!(body.get("mean_curvature").is_none());
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn multipart_gltf_with_external_buffer() {
    let s = Server::default().await;
    let (doc, bin) = gltf_parts("octa%20data.bin");
    let form = reqwest::multipart::Form::new()
        .part(
            "gltf",
            reqwest::multipart::Part::bytes(doc.clone()).file_name("scene.gltf"),
        )
        .part(
            "bin",
            reqwest::multipart::Part::bytes(bin.clone()).file_name("octa data.bin"),
        );
    let r = s
        .client
        .post(s.url("/v1/curvature"))
        .multipart(form)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    let body = json_of(r).await;
    assert_octahedron(&body, 6);
    assert_eq!(body["meshes"][0]["name"], "octa");
    // GLB: the input document augmented.
    let form = reqwest::multipart::Form::new()
        .part(
            "gltf",
            reqwest::multipart::Part::bytes(doc.clone()).file_name("scene.gltf"),
        )
        .part(
            "bin",
            reqwest::multipart::Part::bytes(bin).file_name("octa data.bin"),
        );
    let r = s
        .client
        .post(s.url("/v1/curvature"))
        .header(ACCEPT, "model/gltf-binary")
        .multipart(form)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()[CONTENT_TYPE], "model/gltf-binary");
    let bytes = r.bytes().await.unwrap();
    assert_eq!(&bytes[..4], b"glTF");
    assert!(memchr_find(&bytes, b"_MEAN_CURVATURE") && memchr_find(&bytes, b"\"octa\""));
    // Without the buffer part: a problem naming the missing file, not a 500.
    let form = reqwest::multipart::Form::new().part(
        "gltf",
        reqwest::multipart::Part::bytes(doc.clone()).file_name("scene.gltf"),
    );
    let r = s
        .client
        .post(s.url("/v1/curvature"))
        .multipart(form)
        .send()
        .await
        .unwrap();
    let body = problem(r, 400, "invalid-mesh").await;
    assert!(body["detail"].as_str().unwrap().contains("octa"), "{body}");
    // Parts but no glTF among them: the malformed upload's 400, as documented.
    let form = reqwest::multipart::Form::new().part(
        "data",
        reqwest::multipart::Part::bytes(b"not a mesh".to_vec()).file_name("notes.txt"),
    );
    let r = s
        .client
        .post(s.url("/v1/curvature"))
        .multipart(form)
        .send()
        .await
        .unwrap();
    let body = problem(r, 400, "invalid-mesh").await;
    assert!(
        body["detail"].as_str().unwrap().contains("glTF part"),
        "{body}"
    );
    // A .gltf body alone may not refer to external files.
    let r = s.post("/v1/curvature", Some("model/gltf+json"), doc).await;
    assert!(r.status().is_client_error());
    s.shutdown().await.unwrap();
}

fn memchr_find(haystack: &[u8], needle: &[u8]) -> bool {
    haystack.windows(needle.len()).any(|w| w == needle)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn output_representations() {
    let s = Server::default().await;
    let post = |accept: &'static str, body: Vec<u8>, ct: &'static str| {
        let req = s
            .client
            .post(s.url("/v1/curvature?color_by=gaussian_curvature&color_range=0,2"))
            .header(ACCEPT, accept)
            .header(CONTENT_TYPE, ct)
            .body(body);
        async move { req.send().await.unwrap() }
    };
    let r = post("application/x-npz", obj(), "model/obj").await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()[CONTENT_TYPE], "application/x-npz");
    let bytes = r.bytes().await.unwrap();
    assert_eq!(&bytes[..2], b"PK");
    assert!(memchr_find(&bytes, b"mean_curvature.npy"));
    let r = post("model/gltf-binary", obj(), "model/obj").await;
    assert_eq!(r.headers()[CONTENT_TYPE], "model/gltf-binary");
    let bytes = r.bytes().await.unwrap();
    assert_eq!(&bytes[..4], b"glTF");
    assert!(memchr_find(&bytes, b"_GAUSSIAN_CURVATURE") && memchr_find(&bytes, b"COLOR_0"));
    let r = post("model/gltf-binary", glb(), "model/gltf-binary").await;
    let bytes = r.bytes().await.unwrap();
    assert!(memchr_find(&bytes, b"_K1"));
    let r = post("application/x-npz", gltf_data_uri(), "model/gltf+json").await;
    assert_eq!(r.status(), StatusCode::OK);
    let r = post("text/html", obj(), "model/obj").await;
    problem(r, 406, "not-acceptable").await;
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
        problem(r, 400, "invalid-parameter").await;
    }
    // Request id: generated, or the client's echoed.
    let r = s
        .client
        .get(s.url("/healthz"))
        .header("x-request-id", "abc-123")
        .send()
        .await
        .unwrap();
    assert_eq!(r.headers()["x-request-id"], "abc-123");
    let r = s.client.get(s.url("/healthz")).send().await.unwrap();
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
        let body = problem(r, status, slug).await;
        println!("{name}: {body}");
    }
    // Locations are named.
    let r = s
        .post(
            "/v1/curvature",
            Some("model/obj"),
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n".to_vec(),
        )
        .await;
    assert_eq!(problem(r, 422, "index-out-of-range").await["line"], 4);
    let r = s
        .post("/v1/curvature", None, b"\x00\x01garbage".to_vec())
        .await;
    let tried = problem(r, 415, "unsupported-media-type").await["tried"].clone();
    assert!(tried.as_array().unwrap().len() >= 5, "{tried}");
    let r = s.client.get(s.url("/nowhere")).send().await.unwrap();
    problem(r, 404, "not-found").await;
    // A declared length above the limit is refused before the body is sent (no `100 Continue`).
    {
        use tokio::io::{AsyncReadExt, AsyncWriteExt};
        let address = s.base.trim_start_matches("http://");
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

async fn poll_until_finished(s: &Server, location: &str) -> Value {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let job = json_of(s.client.get(s.url(location)).send().await.unwrap()).await;
        if ["succeeded", "failed", "cancelled"].contains(&job["status"].as_str().unwrap()) {
            return job;
        }
        assert!(Instant::now() < deadline, "job did not finish: {job}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn job_lifecycle() {
    let s = Server::start(ServiceConfig {
        debug_job_delay_ms: 300,
        job_retention_s: 1,
        ..config()
    })
    .await;
    // Prefer: respond-async -> 202 with Location; 409 until done; then the result.
    let r = s
        .client
        .post(s.url("/v1/curvature"))
        .header("prefer", "respond-async")
        .body(obj())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::ACCEPTED);
    assert_eq!(r.headers()["preference-applied"], "respond-async");
    let location = r.headers()["location"].to_str().unwrap().to_string();
    let job = json_of(r).await;
    assert_eq!(
        location,
        format!("/v1/jobs/{}", job["id"].as_str().unwrap())
    );
    assert_eq!(job["kind"], "curvature");
    assert!(job["created_at"].as_str().unwrap().ends_with('Z'));
    let r = s
        .client
        .get(s.url(&format!("{location}/result")))
        .send()
        .await
        .unwrap();
    problem(r, 409, "result-not-ready").await;
    let job = poll_until_finished(&s, &location).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["progress"], 1.0);
    assert!(job["started_at"].is_string() && job["finished_at"].is_string());
    assert_eq!(job["result"], format!("{location}/result"));
    let r = s
        .client
        .get(s.url(&format!("{location}/result")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert_octahedron(&json_of(r).await, 6);
    let r = s
        .client
        .get(s.url(&format!("{location}/result")))
        .header(ACCEPT, "application/x-npz")
        .send()
        .await
        .unwrap();
    assert_eq!(r.headers()[CONTENT_TYPE], "application/x-npz");
    // Retention of 1 s: then 410.
    tokio::time::sleep(Duration::from_millis(1600)).await;
    let r = s.client.get(s.url(&location)).send().await.unwrap();
    problem(r, 410, "job-expired").await;
    let r = s
        .client
        .get(s.url(&format!("{location}/result")))
        .send()
        .await
        .unwrap();
    problem(r, 410, "job-expired").await;

    // Prefer: wait=0 -> 202 as well; then cancel.
    let r = s
        .client
        .post(s.url("/v1/curvature"))
        .header("prefer", "wait=0")
        .body(obj())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::ACCEPTED);
    let location = r.headers()["location"].to_str().unwrap().to_string();
    let r = s.client.delete(s.url(&location)).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    let job = poll_until_finished(&s, &location).await;
    assert_eq!(job["status"], "cancelled");
    let r = s
        .client
        .get(s.url(&format!("{location}/result")))
        .send()
        .await
        .unwrap();
    problem(r, 409, "job-cancelled").await;

    // A failing job reads failed with its problem; its result is that problem.
    let r = s
        .client
        .post(s.url("/v1/curvature"))
        .header("prefer", "respond-async")
        .header(CONTENT_TYPE, "model/obj")
        .body(b"v 0 0 0\nf 1 2 3\n".to_vec())
        .send()
        .await
        .unwrap();
    let location = r.headers()["location"].to_str().unwrap().to_string();
    let job = poll_until_finished(&s, &location).await;
    assert_eq!(job["status"], "failed");
    assert_eq!(job["error"]["type"], "/problems/index-out-of-range");
    let r = s
        .client
        .get(s.url(&format!("{location}/result")))
        .send()
        .await
        .unwrap();
    problem(r, 422, "index-out-of-range").await;

    // Unknown ids.
    for path in ["/v1/jobs/nope", "/v1/jobs/nope/result"] {
        problem(
            s.client.get(s.url(path)).send().await.unwrap(),
            404,
            "not-found",
        )
        .await;
    }
    problem(
        s.client
            .delete(s.url("/v1/jobs/nope"))
            .send()
            .await
            .unwrap(),
        404,
        "not-found",
    )
    .await;
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn full_queue_is_503_with_retry_after() {
    let s = Server::start(ServiceConfig {
        workers: 1,
        queue_capacity: 1,
        debug_job_delay_ms: 1500,
        ..config()
    })
    .await;
    let submit = || {
        s.client
            .post(s.url("/v1/curvature"))
            .header("prefer", "respond-async")
            .body(obj())
            .send()
    };
    assert_eq!(submit().await.unwrap().status(), StatusCode::ACCEPTED);
    tokio::time::sleep(Duration::from_millis(200)).await; // the worker takes the first
    assert_eq!(submit().await.unwrap().status(), StatusCode::ACCEPTED);
    let r = submit().await.unwrap();
    assert!(r.headers().contains_key("retry-after"));
    problem(r, 503, "queue-full").await;
    let metrics = s
        .client
        .get(s.url("/metrics"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        metrics.contains("beltrami_http_requests_total"),
        "{metrics}"
    );
    assert!(metrics.contains("beltrami_queue_depth"), "{metrics}");
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_clients() {
    let s = Server::default().await;
    let mut tasks = Vec::new();
    for k in 0..12 {
        let (client, url) = (s.client.clone(), s.url("/v1/curvature"));
        let body = if k % 2 == 0 { obj() } else { stl_binary() };
        tasks.push(tokio::spawn(async move {
            client
                .post(url)
                .body(body)
                .send()
                .await
                .unwrap()
                .json::<Value>()
                .await
                .unwrap()
        }));
    }
    for (k, t) in tasks.into_iter().enumerate() {
        assert_octahedron(&t.await.unwrap(), if k % 2 == 0 { 6 } else { 24 });
    }
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_lets_running_jobs_finish() {
    let s = Server::start(ServiceConfig {
        debug_job_delay_ms: 700,
        shutdown_grace_s: 10,
        ..config()
    })
    .await;
    assert_eq!(
        s.client
            .get(s.url("/readyz"))
            .send()
            .await
            .unwrap()
            .status(),
        StatusCode::OK
    );
    let (client, url) = (s.client.clone(), s.url("/v1/curvature"));
    let waiting = tokio::spawn(async move { client.post(url).body(obj()).send().await.unwrap() });
    tokio::time::sleep(Duration::from_millis(250)).await;
    let started = Instant::now();
    let base = s.base.clone();
    let stopped = tokio::spawn(s.shutdown());
    let r = waiting.await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert_octahedron(&r.json().await.unwrap(), 6);
    stopped.await.unwrap().unwrap();
    assert!(started.elapsed() < Duration::from_secs(8));
    // The listener is closed.
    assert!(reqwest::get(format!("{base}/healthz")).await.is_err());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_command_and_openapi_document() {
    let s = Server::default().await;
    let base = s.base.clone();
    tokio::task::spawn_blocking(move || {
        beltrami::service::health::check(&base, Duration::from_secs(5)).unwrap();
    })
    .await
    .unwrap();
    let served = s.client.get(s.url("/openapi.json")).send().await.unwrap();
    assert_eq!(served.headers()[CONTENT_TYPE], "application/json");
    let served = served.text().await.unwrap();
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/openapi/openapi.json");
    if std::env::var_os("BELTRAMI_UPDATE_OPENAPI").is_some() {
        std::fs::write(path, &served).unwrap();
    }
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    assert!(
        served == committed,
        "openapi/openapi.json differs from the served document; regenerate it with \
         BELTRAMI_UPDATE_OPENAPI=1 cargo test --release openapi"
    );
    let doc: Value = serde_json::from_str(&served).unwrap();
    assert!(doc["openapi"].as_str().unwrap().starts_with("3.1"));
    for path in [
        "/v1/curvature",
        "/v1/jobs/{id}",
        "/v1/jobs/{id}/result",
        "/healthz",
        "/readyz",
        "/metrics",
        "/openapi.json",
        "/docs",
    ] {
        assert!(doc["paths"].get(path).is_some(), "{path}");
    }
    assert_parameter_defaults_fit_their_schemas(&doc);
    // Every kind a job reports (the POST routes' kinds) is listed.
    let kind = &doc["components"]["schemas"]["Job"]["properties"]["kind"];
    let kind = match kind.get("$ref").and_then(Value::as_str) {
        Some(r) => &doc["components"]["schemas"][r.rsplit('/').next().unwrap()],
        None => kind,
    };
    assert_eq!(
        kind["enum"],
        json!(["curvature", "smooth", "field-curvature", "field-smooth"]),
        "{kind}"
    );
    // Every POST route that honours `Prefer` documents the `Preference-Applied` it sends.
    for path in [
        "/v1/curvature",
        "/v1/smooth",
        "/v1/fields/curvature",
        "/v1/fields/smooth",
    ] {
        let headers = &doc["paths"][path]["post"]["responses"]["202"]["headers"];
        assert!(headers.get("Preference-Applied").is_some(), "{path}");
    }
    s.shutdown().await.unwrap();
}

/// Every parameter schema is one plain schema (no `allOf`: a derived enum with a default came
/// out as `allOf: [enum, {type: object, default}]`, invalid OpenAPI), and a `default` has the
/// schema's type and is among its `enum` values.
fn assert_parameter_defaults_fit_their_schemas(doc: &Value) {
    for (path, item) in doc["paths"].as_object().unwrap() {
        for (method, operation) in item.as_object().unwrap() {
            for parameter in operation["parameters"].as_array().into_iter().flatten() {
                let name = format!("{method} {path} {}", parameter["name"]);
                let schema = &parameter["schema"];
                assert!(schema.get("allOf").is_none(), "{name}: {schema}");
                let Some(default) = schema.get("default") else {
                    continue;
                };
                let types: Vec<&str> = match &schema["type"] {
                    Value::String(t) => vec![t.as_str()],
                    Value::Array(ts) => ts.iter().filter_map(Value::as_str).collect(),
                    other => panic!("{name}: a default without a type: {other}"),
                };
                let fits = types.iter().any(|t| match *t {
                    "string" => default.is_string(),
                    "boolean" => default.is_boolean(),
                    "integer" => default.is_i64() || default.is_u64(),
                    "number" => default.is_number(),
                    _ => false,
                });
                assert!(fits, "{name}: default {default} is not a {types:?}");
                if let Some(values) = schema["enum"].as_array() {
                    assert!(
                        values.contains(default),
                        "{name}: {default} not in {values:?}"
                    );
                }
            }
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn gzip_when_the_client_accepts_it() {
    use std::io::Read as _;
    let s = Server::default().await;
    let post = |encoding: Option<&'static str>| {
        let mut req = s
            .client
            .post(s.url("/v1/curvature"))
            .header(CONTENT_TYPE, "model/obj")
            .body(obj());
        if let Some(e) = encoding {
            req = req.header(reqwest::header::ACCEPT_ENCODING, e);
        }
        async move { req.send().await.unwrap() }
    };
    let plain = post(None).await;
    assert_eq!(plain.status(), StatusCode::OK);
    assert!(
        !plain
            .headers()
            .contains_key(reqwest::header::CONTENT_ENCODING)
    );
    let plain: Value = serde_json::from_slice(&plain.bytes().await.unwrap()).unwrap();
    let r = post(Some("gzip")).await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()[reqwest::header::CONTENT_ENCODING], "gzip");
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn readyz_is_503_while_draining() {
    let s = Server::start(ServiceConfig {
        debug_job_delay_ms: 3000,
        shutdown_grace_s: 30,
        ..config()
    })
    .await;
    let ready = s.client.get(s.url("/readyz")).send().await.unwrap();
    assert_eq!(ready.status(), StatusCode::OK);
    assert_eq!(json_of(ready).await["status"], "ok");
    // A job that is running (it sleeps in the debug delay) when shutdown starts.
    let r = s
        .client
        .post(s.url("/v1/curvature"))
        .header("prefer", "respond-async")
        .body(obj())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::ACCEPTED);
    let location = r.headers()["location"].to_str().unwrap().to_string();
    let mut running = false;
    for _ in 0..500 {
        let job = json_of(s.client.get(s.url(&location)).send().await.unwrap()).await;
        if job["status"] == "running" {
            running = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    assert!(running, "the job never started");
    let (client, base) = (s.client.clone(), s.base.clone());
    let stopped = tokio::spawn(s.shutdown());
    // While the job drains the server still accepts connections, but is not ready.
    let mut draining = None;
    for _ in 0..500 {
        let r = client.get(format!("{base}/readyz")).send().await.unwrap();
        if r.status() == StatusCode::SERVICE_UNAVAILABLE {
            let retry_after = r.headers().get("retry-after").cloned();
            draining = Some((json_of(r).await, retry_after));
            break;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let (body, ready_retry) = draining.expect("/readyz never answered 503 while the job ran");
    assert_eq!(body["status"], "draining");
    // New work is refused; the running job is still there to poll. Both 503s say when to
    // come back, with the same value.
    let r = client
        .post(format!("{base}/v1/curvature"))
        .body(obj())
        .send()
        .await
        .unwrap();
    let post_retry = r.headers().get("retry-after").cloned();
    assert!(post_retry.is_some());
    assert_eq!(ready_retry, post_retry, "/readyz's Retry-After");
    problem(r, 503, "shutting-down").await;
    let job = json_of(
        client
            .get(format!("{base}{location}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert!(
        job["status"] == "running" || job["status"] == "succeeded",
        "{job}"
    );
    // Once the job is done the server stops and the listener is closed.
    stopped.await.unwrap().unwrap();
    assert!(reqwest::get(format!("{base}/readyz")).await.is_err());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn docs_page_is_self_contained() {
    let s = Server::default().await;
    let r = s.client.get(s.url("/docs")).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()[CONTENT_TYPE], "text/html; charset=utf-8");
    let csp = r.headers()["content-security-policy"].to_str().unwrap();
    assert!(csp.contains("default-src 'none'") && csp.contains("connect-src 'self'"));
    let html = r.text().await.unwrap();
    assert!(html.starts_with("<!doctype html>"));
    assert!(
        html.contains("fetch(\"/openapi.json\""),
        "renders the served document"
    );
    let lower = html.to_ascii_lowercase();
    for external in [
        "http://",
        "https://",
        "//cdn",
        "<link",
        "<script src",
        "<img",
        "@import",
    ] {
        assert!(
            !lower.contains(external),
            "the page must load nothing: {external}"
        );
    }
    s.shutdown().await.unwrap();
}

/// A `.gltf` (data URI) with two meshes: the octahedron, and the octahedron scaled by 2.
fn two_mesh_gltf() -> Vec<u8> {
    let mut bin = Vec::new();
    for scale in [1.0f32, 2.0] {
        for v in OCTA_V {
            for c in v {
                bin.extend_from_slice(&(c as f32 * scale).to_le_bytes());
            }
        }
    }
    for f in OCTA_F {
        for i in f {
            bin.extend_from_slice(&i.to_le_bytes());
        }
    }
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bin)
    );
    let position = |view: usize, r: f64| {
        json!({"bufferView": view, "componentType": 5126, "count": 6, "type": "VEC3",
               "min": [-r, -r, -r], "max": [r, r, r]})
    };
    let doc = json!({
        "asset": {"version": "2.0"},
        "scene": 0, "scenes": [{"nodes": [0, 1]}], "nodes": [{"mesh": 0}, {"mesh": 1}],
        "meshes": [
            {"name": "small", "primitives": [{"attributes": {"POSITION": 0}, "indices": 2}]},
            {"name": "large", "primitives": [{"attributes": {"POSITION": 1}, "indices": 2}]}
        ],
        "buffers": [{"byteLength": bin.len(), "uri": uri}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 72},
            {"buffer": 0, "byteOffset": 72, "byteLength": 72},
            {"buffer": 0, "byteOffset": 144, "byteLength": 96}
        ],
        "accessors": [
            position(0, 1.0),
            position(1, 2.0),
            {"bufferView": 2, "componentType": 5125, "count": 24, "type": "SCALAR"}
        ]
    });
    serde_json::to_vec(&doc).unwrap()
}

fn npz_entries(bytes: &[u8]) -> std::collections::BTreeMap<String, Vec<u8>> {
    use std::io::Read as _;
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(bytes)).unwrap();
    (0..archive.len())
        .map(|i| {
            let mut file = archive.by_index(i).unwrap();
            let mut data = Vec::new();
            file.read_to_end(&mut data).unwrap();
            (file.name().unwrap().into_owned(), data)
        })
        .collect()
}

fn npy_f64(data: &[u8]) -> Vec<f64> {
    npyz::NpyFile::new(data).unwrap().into_vec().unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn npz_for_a_gltf_with_several_meshes() {
    let s = Server::default().await;
    let post = |accept: &'static str, body: Vec<u8>| {
        let req = s
            .client
            .post(s.url("/v1/curvature?quantities=mean_curvature,normals,vertex_status"))
            .header(ACCEPT, accept)
            .header(CONTENT_TYPE, "model/gltf+json")
            .body(body);
        async move { req.send().await.unwrap() }
    };
    let r = post("application/x-npz", two_mesh_gltf()).await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()[CONTENT_TYPE], "application/x-npz");
    let entries = npz_entries(&r.bytes().await.unwrap());
    let names: Vec<&str> = entries.keys().map(String::as_str).collect();
    assert_eq!(
        names,
        [
            "mesh0/mean_curvature.npy",
            "mesh0/normals.npy",
            "mesh0/vertex_status.npy",
            "mesh1/mean_curvature.npy",
            "mesh1/normals.npy",
            "mesh1/vertex_status.npy",
        ]
    );
    // Each mesh's arrays are the slice of the JSON result that `meshes[k]` describes.
    let json = json_of(post("application/json", two_mesh_gltf()).await).await;
    let h_all: Vec<f64> = json["mean_curvature"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    for (k, mesh) in json["meshes"].as_array().unwrap().iter().enumerate() {
        let m = mesh["mesh"].as_u64().unwrap();
        assert_eq!(m, k as u64);
        let first = mesh["first_vertex"].as_u64().unwrap() as usize;
        let count = mesh["vertex_count"].as_u64().unwrap() as usize;
        let h = npy_f64(&entries[&format!("mesh{m}/mean_curvature.npy")]);
        assert_eq!(h.len(), count);
        for (a, b) in h.iter().zip(&h_all[first..first + count]) {
            // JSON numbers are shortest round-trip decimals; serde_json may read them 1 ulp off.
            assert!((a - b).abs() <= 1e-15 * a.abs(), "mesh {m}: {a} vs {b}");
        }
        let normals = npyz::NpyFile::new(&entries[&format!("mesh{m}/normals.npy")][..]).unwrap();
        assert_eq!(normals.shape(), &[count as u64, 3]);
    }
    // The larger octahedron has half the mean curvature.
    let (small, large) = (
        npy_f64(&entries["mesh0/mean_curvature.npy"]),
        npy_f64(&entries["mesh1/mean_curvature.npy"]),
    );
    assert!(small[0] > 0.0 && (large[0] - small[0] / 2.0).abs() < 1e-6);
    // A glTF with one mesh keeps the plain names of the other inputs.
    let r = post("application/x-npz", gltf_data_uri()).await;
    assert_eq!(r.status(), StatusCode::OK);
    let entries = npz_entries(&r.bytes().await.unwrap());
    let names: Vec<&str> = entries.keys().map(String::as_str).collect();
    assert_eq!(
        names,
        ["mean_curvature.npy", "normals.npy", "vertex_status.npy"]
    );
    s.shutdown().await.unwrap();
}

/// Submits the octahedron with `Prefer: respond-async`; returns the job's location.
async fn submit_async(s: &Server) -> String {
    let r = s
        .client
        .post(s.url("/v1/curvature"))
        .header("prefer", "respond-async")
        .body(obj())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::ACCEPTED);
    r.headers()["location"].to_str().unwrap().to_string()
}

/// Polls job `location` until it runs (a bounded number of times).
async fn wait_running(s: &Server, location: &str) {
    for _ in 0..2000 {
        let job = json_of(s.client.get(s.url(location)).send().await.unwrap()).await;
        if job["status"] == "running" {
            return;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    panic!("job {location} never started");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_goes_away_cancels_its_waiting_job() {
    // One worker; every job would sleep 30 s (cancellable) before computing.
    let s = Server::start(ServiceConfig {
        workers: 1,
        queue_capacity: 4,
        debug_job_delay_ms: 30_000,
        ..config()
    })
    .await;
    // A occupies the worker.
    let a = submit_async(&s).await;
    wait_running(&s, &a).await;
    // B waits for its result behind A; its client gives up and disconnects.
    let impatient = reqwest::Client::builder()
        .timeout(Duration::from_millis(300))
        .build()
        .unwrap();
    let gave_up = impatient
        .post(s.url("/v1/curvature"))
        .body(obj())
        .send()
        .await;
    assert!(gave_up.unwrap_err().is_timeout());
    // Once A is cancelled, the worker skips B (cancelled when its client left) and takes C at
    // once; had B not been cancelled, C would wait behind B's 30 s.
    s.client.delete(s.url(&a)).send().await.unwrap();
    let c = submit_async(&s).await;
    wait_running(&s, &c).await;
    s.client.delete(s.url(&c)).send().await.unwrap();
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn results_over_the_memory_budget_expire_oldest_first() {
    // A budget smaller than one result: only the newest result is kept.
    let s = Server::start(ServiceConfig {
        result_memory_bytes: 1,
        ..config()
    })
    .await;
    let mut results = Vec::new();
    for _ in 0..3 {
        let r = s.post("/v1/curvature", Some("model/obj"), obj()).await;
        assert_eq!(r.status(), StatusCode::OK);
        results.push(
            r.headers()["content-location"]
                .to_str()
                .unwrap()
                .to_string(),
        );
    }
    for old in &results[..2] {
        let r = s.client.get(s.url(old)).send().await.unwrap();
        problem(r, 410, "job-expired").await;
    }
    let r = s.client.get(s.url(&results[2])).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert_octahedron(&json_of(r).await, 6);
    s.shutdown().await.unwrap();
}

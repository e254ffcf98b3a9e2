//! The harness of the service tests: the real server started in-process on 127.0.0.1:0 with
//! `service::run`, the reqwest calls the tests make of it, the problem and result checks they
//! share, and the fixtures (one octahedron in every input format, one set of glTF documents).

use std::collections::BTreeMap;
use std::io::Read as _;
use std::ops::Deref;
use std::time::{Duration, Instant};

use base64::Engine as _;
use beltrami::engine::shapes::octahedron_sphere;
use beltrami::service::{self, ServiceConfig};
use reqwest::header::CONTENT_TYPE;
use reqwest::{Response, StatusCode};
use serde_json::{Value, json};
use tokio::sync::oneshot;

// ---------------------------------------------------------------- the server and its client

/// A server on an ephemeral port; dropped, it shuts down. It derefs to its [`Api`], the
/// client side of the tests.
pub struct Server {
    api: Api,
    stop: Option<oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<std::io::Result<()>>>,
}

/// The calls the tests make of a server: its base URL and a reqwest client. Cloned, it goes
/// into a spawned task or outlives [`Server::shutdown`].
#[derive(Clone)]
pub struct Api {
    pub base: String,
    pub client: reqwest::Client,
}

/// The configuration the tests start from: two workers, two compute threads.
pub fn config() -> ServiceConfig {
    ServiceConfig {
        workers: 2,
        compute_threads: 2,
        ..ServiceConfig::default()
    }
}

impl Server {
    pub async fn start(config: ServiceConfig) -> Self {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let base = format!("http://{}", listener.local_addr().unwrap());
        let (stop, rx) = oneshot::channel::<()>();
        let task = tokio::spawn(service::run(listener, config, async {
            let _ = rx.await;
        }));
        Server {
            api: Api {
                base,
                client: reqwest::Client::new(),
            },
            stop: Some(stop),
            task: Some(task),
        }
    }

    /// A server with [`config`].
    pub async fn default() -> Self {
        Self::start(config()).await
    }

    /// A handle on the server for a spawned task or for after [`Server::shutdown`].
    pub fn api(&self) -> Api {
        self.api.clone()
    }

    pub async fn shutdown(mut self) -> std::io::Result<()> {
        let _ = self.stop.take().unwrap().send(());
        self.task.take().unwrap().await.unwrap()
    }
}

impl Deref for Server {
    type Target = Api;
    fn deref(&self) -> &Api {
        &self.api
    }
}

/// Sends `request` with these headers (name, value) added.
async fn send_with(mut request: reqwest::RequestBuilder, headers: &[(&str, &str)]) -> Response {
    for (name, value) in headers {
        request = request.header(*name, *value);
    }
    request.send().await.unwrap()
}

impl Api {
    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    /// `host:port`, for raw TCP.
    pub fn address(&self) -> &str {
        self.base.trim_start_matches("http://")
    }

    /// `POST path` with `body`, and a `Content-Type` where one is given.
    pub async fn post(&self, path: &str, content_type: Option<&str>, body: Vec<u8>) -> Response {
        match content_type {
            Some(t) => self.post_with(path, &[("content-type", t)], body).await,
            None => self.post_with(path, &[], body).await,
        }
    }

    /// `POST path` with `body` as `content_type`, asking for `accept`.
    pub async fn post_accept(
        &self,
        path: &str,
        content_type: &str,
        accept: &str,
        body: Vec<u8>,
    ) -> Response {
        let headers = [("content-type", content_type), ("accept", accept)];
        self.post_with(path, &headers, body).await
    }

    /// `POST path` with `body` and these headers (name, value).
    pub async fn post_with(&self, path: &str, headers: &[(&str, &str)], body: Vec<u8>) -> Response {
        send_with(self.client.post(self.url(path)).body(body), headers).await
    }

    /// `POST /v1/curvature` of an OBJ `body` with `Prefer: prefer` (`respond-async`,
    /// `wait=N`).
    pub async fn post_obj_preferring(&self, prefer: &str, body: Vec<u8>) -> Response {
        let headers = [("content-type", "model/obj"), ("prefer", prefer)];
        self.post_with("/v1/curvature", &headers, body).await
    }

    /// `POST path` with a multipart form, asking for `accept` where one is given.
    pub async fn post_multipart(
        &self,
        path: &str,
        accept: Option<&str>,
        form: reqwest::multipart::Form,
    ) -> Response {
        let mut r = self.client.post(self.url(path)).multipart(form);
        if let Some(a) = accept {
            r = r.header("accept", a);
        }
        r.send().await.unwrap()
    }

    pub async fn get(&self, path: &str) -> Response {
        self.get_with(path, &[]).await
    }

    /// `GET path` with these headers (name, value).
    pub async fn get_with(&self, path: &str, headers: &[(&str, &str)]) -> Response {
        send_with(self.client.get(self.url(path)), headers).await
    }

    /// `GET path` of an HTML page that loads nothing from elsewhere: asserts 200,
    /// `text/html; charset=utf-8`, a doctype, and none of `external` in the page (compared in
    /// lower case). Returns the headers and the page.
    pub async fn self_contained_page(
        &self,
        path: &str,
        external: &[&str],
    ) -> (reqwest::header::HeaderMap, String) {
        let r = self.get(path).await;
        assert_eq!(r.status(), StatusCode::OK, "{path}");
        assert_eq!(r.headers()[CONTENT_TYPE], "text/html; charset=utf-8");
        let headers = r.headers().clone();
        let html = r.text().await.unwrap();
        assert!(html.starts_with("<!doctype html>"), "{path}");
        let lower = html.to_ascii_lowercase();
        for url in external {
            assert!(
                !lower.contains(url),
                "{path} must load nothing from elsewhere: {url}"
            );
        }
        (headers, html)
    }

    pub async fn delete(&self, path: &str) -> Response {
        self.client.delete(self.url(path)).send().await.unwrap()
    }

    /// `GET {location}/result`, asking for `accept` where one is given.
    pub async fn result(&self, location: &str, accept: Option<&str>) -> Response {
        let path = format!("{location}/result");
        match accept {
            Some(a) => self.get_with(&path, &[("accept", a)]).await,
            None => self.get(&path).await,
        }
    }

    /// The job document at `location`.
    pub async fn job(&self, location: &str) -> Value {
        json_of(self.get(location).await).await
    }

    /// Submits `body` to `path` with `Prefer: respond-async` (and a `Content-Type` where one is
    /// given); asserts the 202 and returns the job's location.
    pub async fn submit_async(
        &self,
        path: &str,
        content_type: Option<&str>,
        body: Vec<u8>,
    ) -> String {
        let prefer = ("prefer", "respond-async");
        let r = match content_type {
            Some(t) => {
                self.post_with(path, &[prefer, ("content-type", t)], body)
                    .await
            }
            None => self.post_with(path, &[prefer], body).await,
        };
        assert_eq!(r.status(), StatusCode::ACCEPTED);
        location_of(&r)
    }

    /// [`Api::submit_async`] of an OBJ `body` to `/v1/curvature`; returns the job's location.
    pub async fn submit_obj(&self, body: Vec<u8>) -> String {
        self.submit_async("/v1/curvature", Some("model/obj"), body)
            .await
    }

    /// Polls job `location` until it has finished (20 s at most); returns the job.
    pub async fn poll_until_finished(&self, location: &str) -> Value {
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            let job = self.job(location).await;
            if ["succeeded", "failed", "cancelled"].contains(&job["status"].as_str().unwrap()) {
                return job;
            }
            assert!(Instant::now() < deadline, "job did not finish: {job}");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    /// Polls job `location` (every 5 ms, `polls` times at most) until it runs.
    pub async fn wait_running(&self, location: &str, polls: usize) {
        for _ in 0..polls {
            if self.job(location).await["status"] == "running" {
                return;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        panic!("job {location} never started");
    }
}

/// The PostgreSQL server of the tests (shared with the store's conformance suite).
#[path = "../../src/service/jobs/store/test_postgres.rs"]
mod test_postgres;

/// `POST path` of `body` (OBJ) to `api` with `Idempotency-Key: key` and, if given, `Prefer`.
pub async fn post_keyed(
    api: &Api,
    path: &str,
    key: &str,
    prefer: Option<&str>,
    body: Vec<u8>,
) -> Response {
    let mut headers = vec![("idempotency-key", key), ("content-type", "model/obj")];
    if let Some(p) = prefer {
        headers.push(("prefer", p));
    }
    api.post_with(path, &headers, body).await
}

/// [`post_keyed`] to `/v1/curvature`, the route the idempotency tests submit to.
pub async fn post_curvature_keyed(
    api: &Api,
    key: &str,
    prefer: Option<&str>,
    body: Vec<u8>,
) -> Response {
    post_keyed(api, "/v1/curvature", key, prefer, body).await
}

/// The URL of a new, empty database on the tests' PostgreSQL server.
pub fn fresh_database_url() -> String {
    test_postgres::fresh_database_url()
}

/// Runs `statement` (no parameters) on the database at `url` and returns its rows, on a
/// blocking thread (the synchronous client runs a runtime of its own).
pub async fn sql(url: &str, statement: &str) -> Vec<postgres::Row> {
    let (url, statement) = (url.to_string(), statement.to_string());
    tokio::task::spawn_blocking(move || {
        let mut client = postgres::Client::connect(&url, postgres::NoTls)
            .unwrap_or_else(|e| panic!("connecting to {url}: {e}"));
        client
            .query(statement.as_str(), &[])
            .unwrap_or_else(|e| panic!("{statement}: {e}"))
    })
    .await
    .unwrap()
}

/// Where a test server keeps its jobs durably: a `--data-dir` or a `--database-url`.
pub enum Durable {
    Dir(TempDir),
    Database(String),
}

impl Durable {
    /// Each durable store, named: SQLite in a fresh directory `name`, PostgreSQL in a fresh
    /// database on the tests' server.
    pub fn each(name: &str) -> Vec<(&'static str, Durable)> {
        vec![
            ("sqlite", Durable::Dir(TempDir::new(name))),
            (
                "postgres",
                Durable::Database(test_postgres::fresh_database_url()),
            ),
        ]
    }

    /// `config` with its jobs kept here.
    pub fn config(&self, config: ServiceConfig) -> ServiceConfig {
        match self {
            Durable::Dir(dir) => ServiceConfig {
                data_dir: Some(dir.path().to_path_buf()),
                ..config
            },
            Durable::Database(url) => ServiceConfig {
                database_url: Some(url.clone()),
                ..config
            },
        }
    }
}

/// A fresh directory under the system's temporary one (for `--data-dir`), removed when
/// dropped.
pub struct TempDir(std::path::PathBuf);

impl TempDir {
    pub fn new(name: &str) -> Self {
        let unique = format!("beltrami-{name}-{}-{}", std::process::id(), uuid_like());
        let dir = std::env::temp_dir().join(unique);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }

    pub fn path(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A number unique within this process run (nanoseconds since the epoch plus a counter).
fn uuid_like() -> String {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default()
        .as_nanos();
    format!("{t}-{n}")
}

// ---------------------------------------------------------------- responses

/// The `Location` header of a 202.
pub fn location_of(r: &Response) -> String {
    r.headers()["location"].to_str().unwrap().to_string()
}

/// The `Content-Location` header of a result (`/v1/jobs/{id}/result`).
pub fn content_location_of(r: &Response) -> String {
    r.headers()["content-location"]
        .to_str()
        .unwrap()
        .to_string()
}

pub async fn json_of(r: Response) -> Value {
    r.json().await.unwrap()
}

/// Asserts a 200 JSON response and returns its body.
pub async fn ok_json(r: Response) -> Value {
    assert_eq!(r.status(), StatusCode::OK, "{:?}", r.headers());
    assert_eq!(r.headers()[CONTENT_TYPE], "application/json");
    json_of(r).await
}

/// Asserts a problem response (RFC 9457) of `status` and type `/problems/{slug}`; returns its
/// body.
pub async fn expect_problem(r: Response, status: u16, slug: &str) -> Value {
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

/// Asserts the curvature result of the octahedron (or its STL soup of `vertex_count`).
pub fn assert_octahedron(body: &Value, vertex_count: usize) {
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

pub fn contains_bytes(haystack: &[u8], needle: &[u8]) -> bool {
    haystack.windows(needle.len()).any(|w| w == needle)
}

/// Asserts a 200 `application/x-npz` response (`case` names it in a failure) and returns the
/// archive's entries by name.
pub async fn ok_npz(r: Response, case: &str) -> BTreeMap<String, Vec<u8>> {
    assert_eq!(r.status(), StatusCode::OK, "{case}");
    assert_eq!(r.headers()[CONTENT_TYPE], "application/x-npz", "{case}");
    npz_entries(&r.bytes().await.unwrap())
}

/// The names of an `.npz` archive's entries, in name order.
pub fn npz_names(entries: &BTreeMap<String, Vec<u8>>) -> Vec<&str> {
    entries.keys().map(String::as_str).collect()
}

/// The entries of an `.npz` archive by name.
pub fn npz_entries(bytes: &[u8]) -> BTreeMap<String, Vec<u8>> {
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

/// `127.0.0.1:PORT` with a port the system just handed out, for a server process to bind.
pub fn free_address() -> String {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    listener.local_addr().unwrap().to_string()
}

/// `beltrami serve --bind address --compute-threads 1` with its standard output discarded and
/// none of the environment that would change what it does (`BELTRAMI_DATA_DIR`,
/// `BELTRAMI_CRASH_AT`, `BELTRAMI_LOG_JSON`, `RUST_LOG`): a test adds its flags and its
/// stderr.
pub fn serve_command(address: &str) -> std::process::Command {
    let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_beltrami"));
    command
        .args(["serve", "--bind", address, "--compute-threads", "1"])
        .env_remove("BELTRAMI_DATA_DIR")
        .env_remove("BELTRAMI_CRASH_AT")
        .env_remove("BELTRAMI_LOG_JSON")
        .env_remove("RUST_LOG")
        .stdout(std::process::Stdio::null());
    command
}

/// Waits until `child`, a `beltrami serve` started on `address`, listens there (30 s at
/// most); panics, naming `what`, if it exits first or never listens.
pub fn wait_listening(child: &mut std::process::Child, address: &str, what: &str) {
    let deadline = Instant::now() + Duration::from_secs(30);
    while std::net::TcpStream::connect(address).is_err() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "{what} exited before listening"
        );
        assert!(
            Instant::now() < deadline,
            "{what} never listened on {address}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The faces of an OBJ text's `f` lines (plain vertex indices), 0-based.
pub fn obj_faces(text: &str) -> Vec<Vec<i32>> {
    text.lines()
        .filter_map(|l| l.strip_prefix("f "))
        .map(|f| {
            f.split(' ')
                .map(|i| i.parse::<i32>().unwrap() - 1)
                .collect()
        })
        .collect()
}

/// The numbers of a JSON array (panics on anything else).
pub fn json_f64s(array: &Value) -> Vec<f64> {
    array
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// The strings of a JSON array (panics on anything else).
pub fn json_strs(array: &Value) -> Vec<&str> {
    array
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_str().unwrap())
        .collect()
}

pub fn npy_f64(data: &[u8]) -> Vec<f64> {
    npyz::NpyFile::new(data).unwrap().into_vec().unwrap()
}

// ---------------------------------------------------------------- fixtures (an octahedron)

/// The octahedron's vertices, `+x, -x, +y, -y, +z, -z`: the library's own unit octahedron
/// (`octahedron_sphere` before any subdivision), which [`OCTA_F`] indexes.
pub fn octa_vertices() -> Vec<[f64; 3]> {
    let octahedron = octahedron_sphere(0);
    assert_eq!(octahedron.positions().len(), 6);
    octahedron.positions().to_vec()
}

/// Counter-clockwise seen from outside.
pub const OCTA_F: [[u32; 3]; 8] = [
    [0, 2, 4],
    [2, 1, 4],
    [1, 3, 4],
    [3, 0, 4],
    [2, 0, 5],
    [1, 2, 5],
    [3, 1, 5],
    [0, 3, 5],
];

/// The octahedron's vertex and face lines (`v`/`f` prefixes, face indices from `base`).
fn octa_text(v_prefix: &str, f_prefix: &str, base: u32) -> String {
    let mut s = String::new();
    for v in octa_vertices() {
        s += &format!("{v_prefix}{} {} {}\n", v[0], v[1], v[2]);
    }
    for f in OCTA_F {
        s += &format!(
            "{f_prefix}{} {} {}\n",
            f[0] + base,
            f[1] + base,
            f[2] + base
        );
    }
    s
}

pub fn obj() -> Vec<u8> {
    format!("# octahedron\n{}", octa_text("v ", "f ", 1)).into_bytes()
}

/// The unit octahedron sphere of `levels` subdivisions as OBJ (`4^levels * 4 + 2` vertices: a
/// JSON result of about 350 bytes per vertex).
pub fn sphere_obj(levels: u32) -> Vec<u8> {
    let (positions, faces) = octahedron_sphere(levels).into_parts();
    let mut s = String::new();
    for p in positions {
        s += &format!("v {} {} {}\n", p[0], p[1], p[2]);
    }
    for f in faces {
        s += &format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1);
    }
    s.into_bytes()
}

pub fn off() -> Vec<u8> {
    format!("OFF\n6 8 0\n{}", octa_text("", "3 ", 0)).into_bytes()
}

pub fn ply_header(format: &str, vertices: usize, faces: usize) -> String {
    format!(
        "ply\nformat {format} 1.0\nelement vertex {vertices}\nproperty float x\nproperty float y\n\
         property float z\nelement face {faces}\nproperty list uchar int vertex_indices\nend_header\n"
    )
}

pub fn ply_ascii() -> Vec<u8> {
    (ply_header("ascii", 6, 8) + &octa_text("", "3 ", 0)).into_bytes()
}

pub fn ply_binary() -> Vec<u8> {
    let mut out = ply_header("binary_little_endian", 6, 8).into_bytes();
    for v in octa_vertices() {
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

pub fn stl_ascii() -> Vec<u8> {
    let vertices = octa_vertices();
    let mut s = String::from("solid octa\n");
    for f in OCTA_F {
        s += "facet normal 0 0 0\nouter loop\n";
        for i in f {
            let v = vertices[i as usize];
            s += &format!("vertex {} {} {}\n", v[0], v[1], v[2]);
        }
        s += "endloop\nendfacet\n";
    }
    s += "endsolid octa\n";
    s.into_bytes()
}

pub fn stl_binary() -> Vec<u8> {
    let vertices = octa_vertices();
    let mut out = vec![0u8; 80];
    out.extend_from_slice(&(OCTA_F.len() as u32).to_le_bytes());
    for f in OCTA_F {
        out.extend_from_slice(&[0u8; 12]);
        for i in f {
            for c in vertices[i as usize] {
                out.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&[0, 0]);
    }
    out
}

pub fn json_mesh() -> Vec<u8> {
    serde_json::to_vec(&json!({"vertices": octa_vertices(), "faces": OCTA_F})).unwrap()
}

/// The octahedron as a JSON complex: each vertex `p` mapped to `embed(p)` (R^n), same faces.
pub fn octa_complex(embed: impl Fn(&[f64; 3]) -> Vec<f64>) -> Vec<u8> {
    let vertices: Vec<Vec<f64>> = octa_vertices().iter().map(embed).collect();
    serde_json::to_vec(&json!({ "vertices": vertices, "faces": OCTA_F })).unwrap()
}

pub fn glb() -> Vec<u8> {
    beltrami::formats::gltf::mesh_to_glb(
        &octa_vertices(),
        &OCTA_F,
        &[],
        None,
        &beltrami::formats::gltf::PlotStyle::default(),
        None,
    )
}

// ---------------------------------------------------------------- fixtures (glTF documents)

/// A glTF of the octahedron at several scales, one named mesh per `(name, scale)` sharing one
/// index accessor: the `.gltf` JSON, its buffer at `uri`, and the buffer (each mesh's f32
/// positions, 72 bytes each, then the 24 u32 indices).
pub fn octahedra_gltf(meshes: &[(&str, f32)], uri: Option<&str>) -> (Vec<u8>, Vec<u8>) {
    let mut bin = Vec::new();
    for (_, scale) in meshes {
        for v in octa_vertices() {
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
    let uri = match uri {
        Some(uri) => uri.to_string(),
        None => format!(
            "data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(&bin)
        ),
    };
    let n = meshes.len();
    let mut views: Vec<Value> = (0..n)
        .map(|k| json!({"buffer": 0, "byteOffset": 72 * k, "byteLength": 72}))
        .collect();
    views.push(json!({"buffer": 0, "byteOffset": 72 * n, "byteLength": 96}));
    let mut accessors: Vec<Value> = meshes
        .iter()
        .enumerate()
        .map(|(k, (_, scale))| {
            let r = f64::from(*scale);
            json!({"bufferView": k, "componentType": 5126, "count": 6, "type": "VEC3",
                   "min": [-r, -r, -r], "max": [r, r, r]})
        })
        .collect();
    accessors.push(json!({"bufferView": n, "componentType": 5125, "count": 24, "type": "SCALAR"}));
    let doc = json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": (0..n).collect::<Vec<_>>()}],
        "nodes": (0..n).map(|k| json!({"mesh": k})).collect::<Vec<_>>(),
        "meshes": meshes
            .iter()
            .enumerate()
            .map(|(k, (name, _))| json!({
                "name": name,
                "primitives": [{"attributes": {"POSITION": k}, "indices": n}]
            }))
            .collect::<Vec<_>>(),
        "buffers": [{"byteLength": bin.len(), "uri": uri}],
        "bufferViews": views,
        "accessors": accessors
    });
    (serde_json::to_vec(&doc).unwrap(), bin)
}

/// The octahedron (mesh `octa`) as a `.gltf` JSON whose buffer is the file at `uri`, and that
/// buffer.
pub fn gltf_parts(uri: &str) -> (Vec<u8>, Vec<u8>) {
    octahedra_gltf(&[("octa", 1.0)], Some(uri))
}

/// The octahedron (mesh `octa`) as a `.gltf` JSON with its buffer in a data URI.
pub fn gltf_data_uri() -> Vec<u8> {
    octahedra_gltf(&[("octa", 1.0)], None).0
}

/// A `.gltf` (data URI) with two meshes: the octahedron (`small`), and the octahedron scaled
/// by 2 (`large`).
pub fn two_mesh_gltf() -> Vec<u8> {
    octahedra_gltf(&[("small", 1.0), ("large", 2.0)], None).0
}

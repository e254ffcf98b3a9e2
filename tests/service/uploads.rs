//! Uploads the way browsers and tools send them: a form with one mesh file (`curl -F`), the
//! media types operating systems give mesh files, and the hints for the classic mistakes
//! (an empty body, `curl -d`, bytes contradicting the declared format).

use reqwest::StatusCode;
use reqwest::header::CONTENT_TYPE;
use reqwest::multipart::{Form, Part};

use super::support::*;

/// A form part: field name, bytes, file name, the part's `Content-Type`.
type FilePart = (
    &'static str,
    Vec<u8>,
    Option<&'static str>,
    Option<&'static str>,
);

/// A form of these parts.
fn form(parts: &[FilePart]) -> Form {
    parts
        .iter()
        .fold(Form::new(), |form, (name, bytes, file, content_type)| {
            let mut part = Part::bytes(bytes.clone());
            if let Some(f) = file {
                part = part.file_name(*f);
            }
            if let Some(t) = content_type {
                part = part.mime_str(t).unwrap();
            }
            form.part(*name, part)
        })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_form_with_one_mesh_file_on_every_mesh_route() {
    let s = Server::default().await;
    // What `curl -F file=@...` and browsers send: the format by the part's type, its file
    // name's extension, or its bytes.
    let octet = Some("application/octet-stream");
    let cases = [
        ("obj by name", obj(), Some("bunny.obj"), octet, 6),
        (
            "ply by type",
            ply_binary(),
            Some("scan"),
            Some("application/x-ply"),
            6,
        ),
        ("stl by name", stl_binary(), Some("PART.STL"), None, 24),
        (
            "stl by Windows' type",
            stl_ascii(),
            Some("part"),
            Some("application/vnd.ms-pki.stl"),
            24,
        ),
        ("off sniffed", off(), Some("mesh.dat"), octet, 6),
        (
            "json by type",
            json_mesh(),
            None,
            Some("application/json"),
            6,
        ),
        ("obj sniffed, no file name", obj(), None, None, 6),
    ];
    for (name, bytes, file, content_type, n) in cases {
        let parts = [("file", bytes.clone(), file, content_type)];
        let r = s.post_multipart("/v1/curvature", None, form(&parts)).await;
        assert_eq!(r.status(), StatusCode::OK, "{name}");
        assert_octahedron(&json_of(r).await, n);
        let r = s
            .post_multipart("/v1/smooth?steps=1", Some("model/obj"), form(&parts))
            .await;
        assert_eq!(r.status(), StatusCode::OK, "{name}: smooth");
        assert_eq!(r.headers()[CONTENT_TYPE], "model/obj", "{name}");
        let text = r.text().await.unwrap();
        assert_eq!(
            text.lines().filter(|l| l.starts_with("v ")).count(),
            n,
            "{name}"
        );
    }
    // A text field beside the file (an HTML form's other inputs) is no mesh part.
    let parts = [
        ("note", b"from the form".to_vec(), None, None),
        ("file", obj(), Some("bunny.obj"), octet),
    ];
    let r = s.post_multipart("/v1/curvature", None, form(&parts)).await;
    assert_octahedron(&ok_json(r).await, 6);
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_form_with_several_or_no_mesh_files_is_a_problem_naming_the_parts() {
    let s = Server::default().await;
    let parts = [
        ("a", obj(), Some("a.obj"), None),
        ("b", ply_ascii(), Some("b.ply"), None),
        ("c", b"just words".to_vec(), Some("notes.txt"), None),
    ];
    let r = s.post_multipart("/v1/curvature", None, form(&parts)).await;
    let body = expect_problem(r, 400, "several-mesh-parts").await;
    assert_eq!(
        body["parts"],
        serde_json::json!(["a.obj", "b.ply"]),
        "{body}"
    );
    let detail = body["detail"].as_str().unwrap();
    assert!(
        detail.contains("'a.obj' (obj)") && detail.contains("'b.ply' (ply)"),
        "{body}"
    );
    let parts = [("c", b"just words".to_vec(), Some("notes.txt"), None)];
    let r = s.post_multipart("/v1/smooth", None, form(&parts)).await;
    let body = expect_problem(r, 400, "invalid-mesh").await;
    let detail = body["detail"].as_str().unwrap();
    assert!(
        detail.contains("needs a mesh part") && detail.contains("OBJ, PLY, STL"),
        "{body}"
    );
    // An empty file part, and a part whose bytes contradict its name.
    let parts = [("file", Vec::new(), Some("empty.obj"), None)];
    let r = s.post_multipart("/v1/curvature", None, form(&parts)).await;
    let body = expect_problem(r, 400, "empty-body").await;
    assert!(
        body["detail"]
            .as_str()
            .unwrap()
            .contains("part 'empty.obj' is empty"),
        "{body}"
    );
    let parts = [("file", stl_binary(), Some("scan.ply"), None)];
    let r = s.post_multipart("/v1/curvature", None, form(&parts)).await;
    let body = expect_problem(r, 415, "format-mismatch").await;
    assert_eq!(
        (&body["declared"], &body["looks_like"]),
        (&"ply".into(), &"stl".into())
    );
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_operating_systems_media_types_are_accepted() {
    let s = Server::default().await;
    let cases = [
        ("application/vnd.ms-pki.stl", stl_binary(), 24),
        ("application/sla", stl_binary(), 24),
        ("model/x-stl-binary", stl_binary(), 24),
        ("model/x-stl-ascii", stl_ascii(), 24),
        ("application/x-ply", ply_ascii(), 6),
        ("model/x-ply", ply_binary(), 6),
        ("model/x-obj", obj(), 6),
        ("text/x-obj", obj(), 6),
        ("application/x-tgif", obj(), 6),
        ("model/x-off", off(), 6),
        // Sniffed: the generic type and model/* types this server has no reader for.
        ("application/octet-stream", ply_binary(), 6),
        ("model/vnd.unknown", off(), 6),
        ("model/3mf; charset=binary", obj(), 6),
    ];
    for (content_type, body, n) in cases {
        let r = s.post("/v1/curvature", Some(content_type), body).await;
        assert_eq!(r.status(), StatusCode::OK, "{content_type}");
        assert_octahedron(&json_of(r).await, n);
    }
    // An unknown type outside model/* is a 415 listing the accepted types.
    let r = s.post("/v1/curvature", Some("image/png"), obj()).await;
    let body = expect_problem(r, 415, "unsupported-media-type").await;
    let supported = json_strs(&body["supported"]);
    for t in [
        "model/obj",
        "application/vnd.ms-pki.stl",
        "application/x-ply",
        "model/x-obj",
    ] {
        assert!(supported.contains(&t), "{t} in {supported:?}");
    }
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_classic_mistakes_get_hints() {
    let s = Server::default().await;
    // An empty body, sniffed or declared, on a mesh or a field route.
    for (path, content_type) in [
        ("/v1/curvature", None),
        ("/v1/smooth", Some("model/obj")),
        ("/v1/fields/curvature", None),
    ] {
        let r = s.post(path, content_type, Vec::new()).await;
        let body = expect_problem(r, 400, "empty-body").await;
        assert!(
            body["detail"]
                .as_str()
                .unwrap()
                .contains("the body is empty"),
            "{path}: {body}"
        );
    }
    // `curl -d @bunny.obj`: form-encoded, its newlines stripped.
    let form = Some("application/x-www-form-urlencoded");
    let stripped: Vec<u8> = obj().into_iter().filter(|&b| b != b'\n').collect();
    let r = s.post("/v1/curvature", form, stripped).await;
    let body = expect_problem(r, 400, "form-encoded-body").await;
    assert!(
        body["detail"].as_str().unwrap().contains("--data-binary"),
        "{body}"
    );
    // `curl --data-binary @bunny.obj` sends the same type with the file intact: accepted.
    let r = s.post("/v1/curvature", form, obj()).await;
    assert_octahedron(&ok_json(r).await, 6);
    // Bytes whose signature contradicts the declared format say what they look like.
    for (content_type, body, looks_like) in [
        ("model/obj", glb(), "GLB"),
        ("application/ply", stl_binary(), "STL"),
        ("model/stl", ply_binary(), "PLY"),
        ("model/gltf-binary", json_mesh(), "JSON"),
    ] {
        let r = s.post("/v1/curvature", Some(content_type), body).await;
        let problem = expect_problem(r, 415, "format-mismatch").await;
        let detail = problem["detail"].as_str().unwrap();
        assert!(
            detail.contains(&format!("this looks like {looks_like}")),
            "{problem}"
        );
    }
    let r = s.post("/v1/smooth?format=obj", None, glb()).await;
    expect_problem(r, 415, "format-mismatch").await;
    s.shutdown().await.unwrap();
}

//! glTF through the real server: a `.gltf` with an external buffer as a multipart upload, and
//! a `.gltf` of several meshes as `.npz`.

use reqwest::StatusCode;
use reqwest::header::CONTENT_TYPE;
use reqwest::multipart::{Form, Part};

use super::support::*;

/// A multipart form of these parts (field name, bytes, file name).
fn form(parts: &[(&'static str, &[u8], &'static str)]) -> Form {
    parts
        .iter()
        .fold(Form::new(), |form, &(name, bytes, file)| {
            form.part(name, Part::bytes(bytes.to_vec()).file_name(file))
        })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn multipart_gltf_with_external_buffer() {
    let s = Server::default().await;
    let (doc, bin) = gltf_parts("octa%20data.bin");
    let scene = [
        ("gltf", &doc[..], "scene.gltf"),
        ("bin", &bin[..], "octa data.bin"),
    ];
    let r = s.post_multipart("/v1/curvature", None, form(&scene)).await;
    assert_eq!(r.status(), StatusCode::OK);
    let body = json_of(r).await;
    assert_octahedron(&body, 6);
    assert_eq!(body["meshes"][0]["name"], "octa");
    // GLB: the input document augmented.
    let r = s
        .post_multipart("/v1/curvature", Some("model/gltf-binary"), form(&scene))
        .await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()[CONTENT_TYPE], "model/gltf-binary");
    let bytes = r.bytes().await.unwrap();
    assert_eq!(&bytes[..4], b"glTF");
    assert!(contains_bytes(&bytes, b"_MEAN_CURVATURE") && contains_bytes(&bytes, b"\"octa\""));
    // Without the buffer part: a problem naming the missing file, not a 500.
    let r = s
        .post_multipart("/v1/curvature", None, form(&scene[..1]))
        .await;
    let body = expect_problem(r, 400, "invalid-mesh").await;
    assert!(body["detail"].as_str().unwrap().contains("octa"), "{body}");
    // Parts but no glTF among them: the malformed upload's 400, as documented.
    let notes = form(&[("data", b"not a mesh", "notes.txt")]);
    let r = s.post_multipart("/v1/curvature", None, notes).await;
    let body = expect_problem(r, 400, "invalid-mesh").await;
    assert!(
        body["detail"].as_str().unwrap().contains("glTF part"),
        "{body}"
    );
    // A .gltf body alone may not refer to external files.
    let r = s.post("/v1/curvature", Some("model/gltf+json"), doc).await;
    assert!(r.status().is_client_error());
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn npz_for_a_gltf_with_several_meshes() {
    let s = Server::default().await;
    let post = async |accept: &str, body: Vec<u8>| {
        let path = "/v1/curvature?quantities=mean_curvature,normals,vertex_status";
        s.post_accept(path, "model/gltf+json", accept, body).await
    };
    let entries = ok_npz(
        post("application/x-npz", two_mesh_gltf()).await,
        "two meshes",
    )
    .await;
    assert_eq!(
        npz_names(&entries),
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
    let h_all = json_f64s(&json["mean_curvature"]);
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
    let entries = ok_npz(post("application/x-npz", gltf_data_uri()).await, "one mesh").await;
    assert_eq!(
        npz_names(&entries),
        ["mean_curvature.npy", "normals.npy", "vertex_status.npy"]
    );
    s.shutdown().await.unwrap();
}

/// The JSON chunk of a GLB.
fn glb_json(glb: &[u8]) -> serde_json::Value {
    let container = beltrami::formats::gltf::container::split_container(glb).unwrap();
    serde_json::from_slice(container.json).unwrap()
}

/// A 1 x 1 PNG, for an image part.
const PNG: [u8; 69] = beltrami::formats::gltf::augment::WHITE_PNG;

/// A `.gltf` whose images were not all uploaded: its GLB results (the curvature plot and the
/// smoothed mesh) say which, in `Beltrami-Missing-Images` and in
/// `asset.extras.beltrami_missing_images`; other results and complete uploads say nothing.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn images_that_were_not_uploaded_are_named() {
    let s = Server::default().await;
    let (doc, bin) = gltf_parts("octa.bin");
    let mut doc: serde_json::Value = serde_json::from_slice(&doc).unwrap();
    doc["images"] = serde_json::json!([{"uri": "textures/duck%20skin.png"}, {"uri": "sky.png"}]);
    let doc = serde_json::to_vec(&doc).unwrap();
    let parts = [
        ("gltf", &doc[..], "scene.gltf"),
        ("bin", &bin[..], "octa.bin"),
        ("sky", &PNG[..], "sky.png"),
    ];
    for (route, accept) in [
        ("/v1/curvature", Some("model/gltf-binary")),
        ("/v1/smooth", None),
    ] {
        for (uploaded, expected) in [
            (2, Some(r#""textures/duck%20skin.png", "sky.png""#)),
            (3, Some(r#""textures/duck%20skin.png""#)),
        ] {
            let r = s
                .post_multipart(route, accept, form(&parts[..uploaded]))
                .await;
            assert_eq!(r.status(), StatusCode::OK, "{route}");
            let header = r
                .headers()
                .get("beltrami-missing-images")
                .map(|v| v.to_str().unwrap().to_string());
            assert_eq!(header.as_deref(), expected, "{route} with {uploaded} parts");
            let extras = glb_json(&r.bytes().await.unwrap())["asset"]["extras"].clone();
            let listed = json_strs(&extras["beltrami_missing_images"]);
            let expected_list: &[&str] = if uploaded == 2 {
                &["textures/duck%20skin.png", "sky.png"]
            } else {
                &["textures/duck%20skin.png"]
            };
            assert_eq!(listed, expected_list, "{route}");
        }
    }
    // JSON has no images to stand in for: no header.
    let r = s
        .post_multipart("/v1/curvature", None, form(&parts[..2]))
        .await;
    assert_eq!(r.status(), StatusCode::OK);
    assert!(r.headers().get("beltrami-missing-images").is_none());
    // Every image uploaded (none referenced): nothing said either.
    let (doc, bin) = gltf_parts("octa.bin");
    let complete = [
        ("gltf", &doc[..], "scene.gltf"),
        ("bin", &bin[..], "octa.bin"),
    ];
    let r = s.post_multipart("/v1/smooth", None, form(&complete)).await;
    assert!(r.headers().get("beltrami-missing-images").is_none());
    let json = glb_json(&r.bytes().await.unwrap());
    assert!(
        json["asset"]
            .get("extras")
            .is_none_or(|e| e.get("beltrami_missing_images").is_none())
    );
    s.shutdown().await.unwrap();
}

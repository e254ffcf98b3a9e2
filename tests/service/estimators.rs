//! `POST /v1/curvature?estimator=`: the neighbourhood estimators through the real server, their
//! parameters' problems, `summary.estimator`, and every representation.

use reqwest::StatusCode;
use reqwest::header::CONTENT_TYPE;
use serde_json::Value;

use super::support::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn estimator_parameters_are_checked() {
    let s = Server::default().await;
    let cases = [
        (
            "estimator=quadric",
            "estimator",
            "expected meyer, rusinkiewicz, jet or icc",
        ),
        ("estimator=icc&radius=-1", "radius", "from 0 to 16"),
        ("estimator=icc&radius=17", "radius", "got '17'"),
        ("estimator=icc&radius=x", "radius", "got 'x'"),
        ("radius=2", "radius", "one-ring"),
        (
            "estimator=jet&jet_degree=5",
            "jet_degree",
            "from 2 to 4, got '5'",
        ),
        ("estimator=jet&jet_degree=2.5", "jet_degree", "got '2.5'"),
        ("estimator=icc&jet_degree=3", "jet_degree", "not icc"),
    ];
    for (query, parameter, detail) in cases {
        let r = s
            .post(&format!("/v1/curvature?{query}"), Some("model/obj"), obj())
            .await;
        let body = expect_problem(r, 400, "invalid-parameter").await;
        assert_eq!(body["parameter"], parameter, "{query}: {body}");
        let text = body["detail"].as_str().unwrap();
        assert!(text.contains(detail), "{query}: {text}");
    }
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_estimator_answers_every_representation() {
    let s = Server::default().await;
    // The default result has no summary.estimator: it is what it always was.
    let body = ok_json(s.post("/v1/curvature", Some("model/obj"), obj()).await).await;
    assert!(
        body["summary"].get("estimator").is_none(),
        "{}",
        body["summary"]
    );
    for (query, name, radius_h) in [
        ("estimator=meyer", None, 0.0),
        ("estimator=rusinkiewicz", Some("rusinkiewicz"), 0.0),
        ("estimator=jet", Some("jet"), 2.0),
        ("estimator=jet&jet_degree=3&radius=1", Some("jet"), 1.0),
        ("estimator=icc", Some("icc"), 1.0),
        ("estimator=icc&radius=0", Some("icc"), 0.0),
    ] {
        let path = format!("/v1/curvature?{query}&color_by=gaussian_curvature");
        let body = ok_json(s.post(&path, Some("model/obj"), obj()).await).await;
        assert_eq!(body["vertex_count"], 6);
        for h in body["mean_curvature"].as_array().unwrap() {
            assert!(h.as_f64().unwrap() > 0.0, "{query}: {h}");
        }
        let summary = &body["summary"]["estimator"];
        match name {
            None => assert!(summary.is_null(), "{query}: {summary}"),
            Some(name) => {
                assert_eq!(summary["name"], name, "{query}");
                assert_eq!(summary["radius_h"], radius_h, "{query}");
                let h = summary["h"].as_f64().unwrap();
                assert!((h - 2f64.sqrt()).abs() < 1e-12, "{query}: h {h}");
                assert_eq!(summary["radius"].as_f64().unwrap(), radius_h * h);
                let sizes = &summary["neighbourhood"];
                let unit = if name == "icc" { "faces" } else { "vertices" };
                assert_eq!(sizes["unit"], unit, "{query}");
                let [min, median, max] =
                    ["min", "median", "max"].map(|k| sizes[k].as_u64().unwrap());
                assert!(
                    0 < min && min <= median && median <= max,
                    "{query}: {sizes}"
                );
            }
        }
        // The octahedron's six vertices are exactly a quadric's six coefficients, in too
        // symmetric a position to determine them: the jet flags them and keeps the paper's
        // values; the other estimators need no such count.
        for status in body["vertex_status"].as_array().unwrap() {
            if name == Some("jet") {
                assert_eq!(status, "sparse_neighbourhood", "{query}");
            } else {
                assert!(status != "sparse_neighbourhood", "{query}");
            }
        }
        let r = s
            .post_accept(&path, "model/obj", "application/x-npz", obj())
            .await;
        assert_eq!(r.status(), StatusCode::OK, "{query}");
        let entries = npz_entries(&r.bytes().await.unwrap());
        let h = npy_f64(&entries["mean_curvature.npy"]);
        assert_eq!(h.len(), 6);
        assert!(h.iter().all(|x| *x > 0.0), "{query}: {h:?}");
        let r = s
            .post_accept(&path, "model/obj", "model/gltf-binary", obj())
            .await;
        assert_eq!(r.status(), StatusCode::OK, "{query}");
        assert_eq!(r.headers()[CONTENT_TYPE], "model/gltf-binary");
        let bytes = r.bytes().await.unwrap();
        assert!(
            contains_bytes(&bytes, b"_GAUSSIAN_CURVATURE") && contains_bytes(&bytes, b"COLOR_0")
        );
    }
    // A glTF document adds the meshes' summaries up.
    let body = ok_json(
        s.post(
            "/v1/curvature?estimator=icc",
            Some("model/gltf-binary"),
            glb(),
        )
        .await,
    )
    .await;
    assert_eq!(body["summary"]["estimator"]["name"], "icc");
    let meshes: &Vec<Value> = body["meshes"].as_array().unwrap();
    assert_eq!(meshes[0]["summary"]["estimator"]["name"], "icc");
    s.shutdown().await.unwrap();
}

//! `POST /v1/curvature?estimator=`: the neighbourhood estimators through the real server, their
//! parameters' problems, `summary.estimator`, every representation, and the admission
//! estimate that counts them.

use std::path::Path;
use std::process::Command;

use beltrami::engine::estimators::{Estimator, EstimatorParams};
use beltrami::formats::MeshFormat;
use beltrami::pipeline::Task;
use beltrami::pipeline::params::CurvatureJobParams;
use beltrami::service::admission::estimate::peak_bytes;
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

/// The peak resident set, in bytes, of `beltrami curvature INPUT -o OUTPUT ARGS`, as GNU
/// time's `%M` reports it (the measure behind the estimate). Not the child's own `ru_maxrss`
/// from `wait4`: Linux carries the high-water mark of the memory a process `exec`s from into
/// it, and that would be this test process's.
fn curvature_cli_peak_rss(input: &Path, output: &Path, args: &[&str]) -> u64 {
    let out = Command::new("/usr/bin/time")
        .args(["-f", "%M", env!("CARGO_BIN_EXE_beltrami"), "curvature"])
        .arg(input)
        .arg("-o")
        .arg(output)
        .args(args)
        .output()
        .expect("/usr/bin/time runs (GNU time: apt-get install time)");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "beltrami curvature {args:?}: {stderr}"
    );
    let kib: u64 = stderr
        .lines()
        .last()
        .and_then(|line| line.trim().parse().ok())
        .unwrap_or_else(|| panic!("GNU time's %M (KiB) last on stderr: {stderr}"));
    kib * 1024
}

/// Admission counts the estimator: a curvature job's estimated peak with `rusinkiewicz`,
/// `icc` or `jet` exceeds the paper operator's, and bounds the peak of the CLI computing the
/// same job (the measure behind the estimate, `service::admission::estimate`) on the 65,538-
/// vertex sphere.
#[test]
fn the_admission_estimate_counts_the_estimator_and_bounds_its_peak() {
    let dir = TempDir::new("estimator-peak");
    let input = dir.path().join("sphere7.obj");
    std::fs::write(&input, sphere_obj(7)).unwrap();
    let body = std::fs::metadata(&input).unwrap().len();
    let estimate = |estimator| {
        let params = CurvatureJobParams {
            estimator: EstimatorParams {
                estimator,
                ..Default::default()
            },
            ..Default::default()
        };
        peak_bytes(&Task::Curvature(params), Some(MeshFormat::Obj), body)
    };
    let meyer = estimate(Estimator::Meyer);
    for estimator in [
        Estimator::Meyer,
        Estimator::Rusinkiewicz,
        Estimator::Icc,
        Estimator::Jet,
    ] {
        let name = estimator.to_string();
        let output = dir.path().join(format!("{name}.npz"));
        let peak = curvature_cli_peak_rss(&input, &output, &["--estimator", &name]);
        let estimated = estimate(estimator);
        eprintln!("{name}: peak {peak} bytes, estimated {estimated} ({body} body bytes)");
        if estimator != Estimator::Meyer {
            assert!(estimated > meyer, "{name}: {estimated} <= meyer's {meyer}");
        }
        assert!(
            peak <= estimated,
            "{name}: peak {peak} above the estimate {estimated}"
        );
    }
}

//! `POST /v1/smooth` through the real server: every output format, glTF in and out, the job
//! route, and the problems for bad parameters and unusable meshes.

use beltrami::engine::shapes::{cube, octahedron_sphere, with_normal_noise};
use beltrami::formats::obj::write_obj;
use beltrami::formats::{MeshFormat, ReadLimits};
use reqwest::StatusCode;
use reqwest::header::CONTENT_TYPE;
use serde_json::json;

use super::support::*;

/// A noisy unit sphere (1026 vertices) as OBJ.
fn noisy_sphere_obj() -> Vec<u8> {
    let clean = octahedron_sphere(4);
    let noisy = with_normal_noise(&clean, 0.03, 42);
    let mut out = Vec::new();
    write_obj(&mut out, &noisy).unwrap();
    out
}

fn rms_radius_error(p: &[[f64; 3]]) -> f64 {
    let sum: f64 = p
        .iter()
        .map(|x| ((x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt() - 1.0).powi(2))
        .sum();
    (sum / p.len() as f64).sqrt()
}

fn read_back(bytes: &[u8], format: MeshFormat) -> Vec<[f64; 3]> {
    beltrami::formats::read_mesh(bytes, format, &ReadLimits::default())
        .unwrap()
        .positions
}

/// `POST /v1/smooth?{query}` with a body of `media_type`, the same type back: the smoothed
/// file (asserting 200).
async fn smoothed(s: &Server, query: &str, media_type: &str, body: Vec<u8>) -> Vec<u8> {
    let path = format!("/v1/smooth?{query}");
    let r = s.post_accept(&path, media_type, media_type, body).await;
    assert_eq!(r.status(), StatusCode::OK, "{query}");
    r.bytes().await.unwrap().to_vec()
}

/// `POST /v1/smooth?{query}` with an OBJ body, OBJ back: the smoothed positions (asserting 200).
async fn smooth_obj(s: &Server, query: &str, body: &[u8]) -> Vec<[f64; 3]> {
    let out = smoothed(s, query, "model/obj", body.to_vec()).await;
    read_back(&out, MeshFormat::Obj)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn smoothing_returns_every_mesh_format_closer_to_the_sphere() {
    let s = Server::default().await;
    let body = noisy_sphere_obj();
    let before = rms_radius_error(&read_back(&body, MeshFormat::Obj));
    for (accept, format) in [
        ("model/obj", MeshFormat::Obj),
        ("application/ply", MeshFormat::Ply),
        ("model/stl", MeshFormat::Stl),
        ("model/x-off", MeshFormat::Off),
        ("application/json", MeshFormat::Json),
        ("model/gltf-binary", MeshFormat::Glb),
    ] {
        let path = "/v1/smooth?method=anisotropic&steps=4";
        let r = s.post_accept(path, "model/obj", accept, body.clone()).await;
        assert_eq!(r.status(), StatusCode::OK, "{accept}");
        assert_eq!(r.headers()[CONTENT_TYPE], accept);
        let bytes = r.bytes().await.unwrap();
        let positions = match format {
            MeshFormat::Json => {
                beltrami::formats::json::mesh::read_json_mesh(&bytes, &ReadLimits::default())
                    .unwrap()
                    .positions
            }
            MeshFormat::Glb => {
                let meshes =
                    beltrami::formats::gltf::read_gltf(&bytes, &|_| None, &ReadLimits::default())
                        .unwrap();
                meshes.meshes[0].mesh.positions.clone()
            }
            f => read_back(&bytes, f),
        };
        // STL is a triangle soup: 3 vertices per face; every other format keeps the vertices.
        let expected = if format == MeshFormat::Stl {
            3 * 2048
        } else {
            1026
        };
        assert_eq!(positions.len(), expected, "{accept}");
        let after = rms_radius_error(&positions);
        assert!(after < 0.5 * before, "{accept}: rms {before} -> {after}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn gltf_in_gltf_out_and_the_job_route() {
    let s = Server::default().await;
    // Default Accept: GLB; the document keeps its mesh name and vertex count.
    let r = s
        .post("/v1/smooth", Some("model/gltf+json"), gltf_data_uri())
        .await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()[CONTENT_TYPE], "model/gltf-binary");
    let bytes = r.bytes().await.unwrap();
    assert_eq!(&bytes[..4], b"glTF");
    let meshes =
        beltrami::formats::gltf::read_gltf(&bytes, &|_| None, &ReadLimits::default()).unwrap();
    assert_eq!(meshes.meshes[0].name.as_deref(), Some("octa"));
    assert_eq!(meshes.meshes[0].mesh.positions.len(), 6);
    // A glTF result is only GLB.
    let r = s
        .post_accept("/v1/smooth", "model/gltf-binary", "model/obj", glb())
        .await;
    let p = expect_problem(r, 406, "not-acceptable").await;
    assert_eq!(p["supported"], json!(["model/gltf-binary"]), "{p}");
    // Asynchronously, then the result in another format than the first fetch.
    let location = s
        .submit_async(
            "/v1/smooth?method=implicit",
            Some("model/obj"),
            noisy_sphere_obj(),
        )
        .await;
    let job = s.poll_until_finished(&location).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["kind"], "smooth");
    for (accept, format) in [
        ("model/x-off", MeshFormat::Off),
        ("model/obj", MeshFormat::Obj),
    ] {
        let r = s.result(&location, Some(accept)).await;
        assert_eq!(r.status(), StatusCode::OK);
        assert_eq!(read_back(&r.bytes().await.unwrap(), format).len(), 1026);
    }
    let r = s.result(&location, Some("application/x-npz")).await;
    let p = expect_problem(r, 406, "not-acceptable").await;
    let supported = [
        "model/gltf-binary",
        "model/obj",
        "application/ply",
        "model/stl",
        "model/x-off",
        "application/json",
    ];
    assert_eq!(p["supported"], json!(supported), "{p}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_smoothing_requests_are_problems() {
    let s = Server::default().await;
    for (query, parameter) in [
        ("method=fast", "method"),
        ("steps=0", "steps"),
        ("steps=100000", "steps"),
        ("time_step=-1", "time_step"),
        ("time_step=nan", "time_step"),
        ("threshold=0", "threshold"),
        ("min_weight=-2", "min_weight"),
        ("mollifier=median", "mollifier"),
        ("solver=cholesky", "solver"),
        ("preserve_volume=maybe", "preserve_volume"),
        ("quantities=k1", "quantities"),
    ] {
        let r = s
            .post(&format!("/v1/smooth?{query}"), Some("model/obj"), obj())
            .await;
        let body = expect_problem(r, 400, "invalid-parameter").await;
        assert_eq!(body["parameter"], parameter, "{query}: {body}");
    }
    // Every vertex at one point: no length scale to smooth at.
    let collapsed = b"v 1 1 1\nv 1 1 1\nv 1 1 1\nf 1 2 3\n".to_vec();
    let r = s
        .post("/v1/smooth?weld=none", Some("model/obj"), collapsed)
        .await;
    expect_problem(r, 422, "degenerate-mesh").await;
    // Out-of-range index, as for curvature.
    let bad_index = b"v 0 0 0\nv 1 0 0\nf 1 2 9\n".to_vec();
    let r = s.post("/v1/smooth", Some("model/obj"), bad_index).await;
    expect_problem(r, 422, "index-out-of-range").await;
}

/// Mean angle, in degrees, between the faces' normals of `p` and of `clean` (same faces).
fn mean_normal_error_deg(p: &[[f64; 3]], clean: &beltrami::engine::TriMesh) -> f64 {
    use beltrami::engine::vector::{cross, dot, normalized, sub};
    let normal = |q: &[[f64; 3]], f: &[u32; 3]| {
        let [a, b, c] = f.map(|i| &q[i as usize]);
        normalized(&cross(&sub(b, a), &sub(c, a))).unwrap_or([0.0; 3])
    };
    let sum: f64 = clean
        .faces()
        .iter()
        .map(|f| {
            let cos = dot(&normal(p, f), &normal(clean.positions(), f));
            cos.clamp(-1.0, 1.0).acos().to_degrees()
        })
        .sum();
    sum / clean.face_count() as f64
}

/// `mollifier` reaches the engine: on a cube with noise larger than an edge, the guided
/// classification keeps the cube much flatter than the linear one.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_mollifier_parameter_changes_the_anisotropic_result() {
    let s = Server::default().await;
    let clean = cube(30, 0.5);
    let mut body = Vec::new();
    write_obj(&mut body, &with_normal_noise(&clean, 0.04, 11)).unwrap();
    let mut errors = Vec::new();
    for mollifier in ["guided", "linear"] {
        let query = format!("method=anisotropic&mollifier={mollifier}");
        let positions = smooth_obj(&s, &query, &body).await;
        errors.push(mean_normal_error_deg(&positions, &clean));
    }
    assert!(
        errors[0] < 0.5 * errors[1],
        "guided, linear: {errors:?} degrees"
    );
}

/// `solver` reaches the engine, and both kinds of solve give the same surface: a noisy cube
/// under both flows, factored and iterated, within a millionth of an edge length.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn direct_and_iterative_solvers_give_the_same_surface() {
    let s = Server::default().await;
    let noisy = with_normal_noise(&cube(20, 0.5), 0.01, 12);
    let h = noisy.mean_edge_length();
    let mut body = Vec::new();
    write_obj(&mut body, &noisy).unwrap();
    for method in ["implicit", "anisotropic"] {
        let mut results = Vec::new();
        for solver in ["direct", "iterative"] {
            let query = format!("method={method}&solver={solver}");
            results.push(smooth_obj(&s, &query, &body).await);
        }
        let distance = |p: &[[f64; 3]], q: &[[f64; 3]]| {
            p.iter()
                .zip(q)
                .map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt())
                .fold(0.0, f64::max)
                / h
        };
        let apart = distance(&results[0], &results[1]);
        let moved = distance(&results[0], noisy.positions());
        assert!(
            apart < 1e-6 && moved > 1e-2,
            "{method}: apart {apart} h, moved {moved} h"
        );
    }
}

/// The noisy sphere as a user's OBJ: a comment, `mtllib`, an object, a group, a material and a
/// smoothing group, a colour on every `v`, and a `vt` and a `vn` per vertex named by every face
/// corner (`v/vt/vn`).
fn noisy_sphere_obj_with_records() -> String {
    let plain = String::from_utf8(noisy_sphere_obj()).unwrap();
    let mut out = String::from("# from a modeller\nmtllib sphere.mtl\no sphere\n");
    let (mut positions, mut faces) = (Vec::new(), Vec::new());
    for line in plain.lines() {
        if let Some(xyz) = line.strip_prefix("v ") {
            positions.push(xyz.to_string());
        } else if let Some(corners) = line.strip_prefix("f ") {
            let corners: Vec<String> = corners
                .split_whitespace()
                .map(|i| format!("{i}/{i}/{i}"))
                .collect();
            faces.push(format!("f {}", corners.join(" ")));
        }
    }
    for (k, xyz) in positions.iter().enumerate() {
        out += &format!("v {xyz} 0.5 0.25 {}\n", k % 2);
    }
    for k in 0..positions.len() {
        out += &format!("vt {} 0.5\nvn 0 0 1\n", k as f64 / positions.len() as f64);
    }
    out += "g shell\nusemtl paper\ns 1\n";
    for face in faces {
        out += &face;
        out += "\n";
    }
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_smoothed_obj_keeps_every_record_but_the_coordinates() {
    let s = Server::default().await;
    let body = noisy_sphere_obj_with_records();
    let query = "method=anisotropic&steps=4";
    let out = smoothed(&s, query, "model/obj", body.clone().into_bytes()).await;
    let out = String::from_utf8(out).unwrap();
    let (before, after): (Vec<&str>, Vec<&str>) = (body.lines().collect(), out.lines().collect());
    assert_eq!(before.len(), after.len());
    let mut new_positions = Vec::new();
    for (k, (b, a)) in before.iter().zip(&after).enumerate() {
        let (b_fields, a_fields): (Vec<&str>, Vec<&str>) =
            (b.split(' ').collect(), a.split(' ').collect());
        match b_fields[0] {
            // The coordinates change, the colour after them stays.
            "v" => {
                assert_eq!(a_fields[0], "v", "line {k}");
                assert_eq!(a_fields[4..], b_fields[4..], "line {k}");
                new_positions.push([1, 2, 3].map(|i| a_fields[i].parse::<f64>().unwrap()));
            }
            // Normals follow the smoothed sphere: outwards, unit length.
            "vn" => {
                let n = [1, 2, 3].map(|i| a_fields[i].parse::<f64>().unwrap());
                let length = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                assert!((length - 1.0).abs() < 1e-9, "line {k}: {a}");
            }
            _ => assert_eq!(a, b, "line {k}"),
        }
    }
    assert_eq!(new_positions, read_back(out.as_bytes(), MeshFormat::Obj));
    let noisy = rms_radius_error(&read_back(body.as_bytes(), MeshFormat::Obj));
    assert!(rms_radius_error(&new_positions) < 0.5 * noisy);
    // Each vertex's normal points away from the centre, as the sphere's does.
    let normals: Vec<[f64; 3]> = after
        .iter()
        .filter_map(|l| l.strip_prefix("vn "))
        .map(|l| {
            let n: Vec<f64> = l.split(' ').map(|x| x.parse().unwrap()).collect();
            [n[0], n[1], n[2]]
        })
        .collect();
    for (p, n) in new_positions.iter().zip(&normals) {
        let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        let cosine = (p[0] * n[0] + p[1] * n[1] + p[2] * n[2]) / r;
        assert!(cosine > 0.95, "{p:?} {n:?}");
    }
}

/// The noisy sphere as a user's binary big-endian PLY: a comment, vertex normals and colours,
/// a face flag and an `edge` element after the faces.
fn noisy_sphere_ply() -> Vec<u8> {
    let text = String::from_utf8(noisy_sphere_obj()).unwrap();
    let positions = read_back(text.as_bytes(), MeshFormat::Obj);
    let faces = obj_faces(&text);
    let mut out = format!(
        "ply\nformat binary_big_endian 1.0\ncomment from a scanner\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\nproperty float nx\n\
         property float ny\nproperty float nz\nproperty uchar red\nproperty uchar green\n\
         property uchar blue\nelement face {}\nproperty list uchar int vertex_indices\n\
         property uchar flags\nelement edge 1\nproperty int vertex1\nproperty int vertex2\n\
         end_header\n",
        positions.len(),
        faces.len()
    )
    .into_bytes();
    for (k, p) in positions.iter().enumerate() {
        for c in p {
            out.extend_from_slice(&(*c as f32).to_be_bytes());
        }
        out.extend_from_slice(&[0u8; 12]); // normals 0: rewritten
        out.extend_from_slice(&[k as u8, 128, 255]);
    }
    for (k, f) in faces.iter().enumerate() {
        out.push(f.len() as u8);
        for i in f {
            out.extend_from_slice(&i.to_be_bytes());
        }
        out.push(k as u8);
    }
    out.extend_from_slice(&0i32.to_be_bytes());
    out.extend_from_slice(&1i32.to_be_bytes());
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_smoothed_ply_keeps_its_encoding_and_every_property() {
    let s = Server::default().await;
    let body = noisy_sphere_ply();
    let out = smoothed(&s, "steps=4", "application/ply", body.clone()).await;
    // Same size, the header byte for byte, and every byte but x y z nx ny nz as it came.
    assert_eq!(out.len(), body.len());
    let header = body.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    assert_eq!(out[..header], body[..header]);
    let positions = read_back(&out, MeshFormat::Ply);
    let n = positions.len();
    const RECORD: usize = 27;
    for (v, position) in positions.iter().enumerate() {
        let at = header + v * RECORD;
        assert_eq!(
            out[at + 24..at + 27],
            body[at + 24..at + 27],
            "vertex {v}'s colour"
        );
        let xyz: Vec<f64> = (0..3)
            .map(|c| {
                f64::from(f32::from_be_bytes(
                    out[at + 4 * c..at + 4 * c + 4].try_into().unwrap(),
                ))
            })
            .collect();
        assert_eq!(&xyz, position, "vertex {v}");
        let normal: Vec<f64> = (3..6)
            .map(|c| {
                f64::from(f32::from_be_bytes(
                    out[at + 4 * c..at + 4 * c + 4].try_into().unwrap(),
                ))
            })
            .collect();
        let length = normal.iter().map(|x| x * x).sum::<f64>().sqrt();
        let r = xyz.iter().map(|x| x * x).sum::<f64>().sqrt();
        let cosine = (0..3).map(|c| xyz[c] * normal[c]).sum::<f64>() / r / length;
        assert!(
            (length - 1.0).abs() < 1e-6 && cosine > 0.9,
            "vertex {v}: {normal:?}"
        );
    }
    let rest = header + n * RECORD;
    assert_eq!(out[rest..], body[rest..], "faces and edges");
    let noisy = rms_radius_error(&read_back(&body, MeshFormat::Ply));
    assert!(rms_radius_error(&positions) < 0.5 * noisy);
    s.shutdown().await.unwrap();
}

/// `?estimator=` on the anisotropic smoother reaches the engine: each estimator's
/// classification gives a smoothed mesh (every vertex back, closer to the sphere); on the raw
/// noise (`mollify=0`) the paper's one-ring classification takes much of the noise for
/// features, the neighbourhood estimators' do not (on the default mollified copy all four
/// classify this sphere alike). An unknown name is the 400 naming the parameter and the
/// accepted names.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_anisotropic_smoother_classifies_with_each_estimator() {
    let s = Server::default().await;
    let body = noisy_sphere_obj();
    let before = rms_radius_error(&read_back(&body, MeshFormat::Obj));
    let mut raw_errors = Vec::new();
    for estimator in ["meyer", "rusinkiewicz", "jet", "icc"] {
        for mollify in ["", "&mollify=0"] {
            let query = format!("method=anisotropic&steps=4&estimator={estimator}{mollify}");
            let positions = smooth_obj(&s, &query, &body).await;
            assert_eq!(positions.len(), 1026, "{query}");
            let after = rms_radius_error(&positions);
            if mollify.is_empty() {
                assert!(after < 0.5 * before, "{query}: rms {before} -> {after}");
            } else {
                assert!(after < before, "{query}: rms {before} -> {after}");
                raw_errors.push((estimator, after));
            }
        }
    }
    let (_, meyer) = raw_errors[0];
    for (estimator, after) in &raw_errors[1..] {
        assert!(
            *after < 0.5 * meyer,
            "mollify=0: {estimator} rms {after}, meyer {meyer}"
        );
    }
    let r = s
        .post(
            "/v1/smooth?method=anisotropic&estimator=quadric",
            Some("model/obj"),
            body,
        )
        .await;
    let p = expect_problem(r, 400, "invalid-parameter").await;
    assert_eq!(p["parameter"], "estimator", "{p}");
    let detail = p["detail"].as_str().unwrap();
    assert!(
        detail.contains("expected meyer, rusinkiewicz, jet or icc"),
        "{detail}"
    );
    s.shutdown().await.unwrap();
}

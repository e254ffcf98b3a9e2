//! JSON complexes in R^n (n != 3) and of tetrahedra on the mesh routes, `POST /v1/curvature`
//! and `POST /v1/smooth`, through the real server: computed by the nD engine as
//! `/v1/fields/*` computes them, answered with the mesh routes' names (docs/api.md, "JSON mesh").

use beltrami::engine::shapes::octahedron_sphere;
use reqwest::StatusCode;
use reqwest::header::CONTENT_TYPE;
use serde_json::{Value, json};

use super::support::*;

/// An `n x n` grid of unit squares in R^2, each split along one diagonal.
fn square_grid_r2(n: usize) -> Value {
    let vertices: Vec<[f64; 2]> = (0..n * n)
        .map(|v| [(v % n) as f64, (v / n) as f64])
        .collect();
    let mut faces = Vec::new();
    for y in 0..n - 1 {
        for x in 0..n - 1 {
            let v = (y * n + x) as u32;
            let (right, up) = (v + 1, v + n as u32);
            faces.push([v, right, up + 1]);
            faces.push([v, up + 1, up]);
        }
    }
    json!({ "vertices": vertices, "faces": faces })
}

/// A rotation of R^4 that mixes every axis with every other: Givens rotations in the planes
/// (0, 3), (1, 3), (2, 3), (0, 1), (1, 2), applied in that order; row-major.
fn rotation_r4() -> [[f64; 4]; 4] {
    let mut r = [[0.0; 4]; 4];
    for (k, row) in r.iter_mut().enumerate() {
        row[k] = 1.0;
    }
    for (a, b, angle) in [
        (0, 3, 0.7),
        (1, 3, -1.1),
        (2, 3, 0.4),
        (0, 1, 2.3),
        (1, 2, -0.6f64),
    ] {
        let (s, c) = angle.sin_cos();
        for row in r.iter_mut() {
            let (x, y) = (row[a], row[b]);
            row[a] = c * x - s * y;
            row[b] = s * x + c * y;
        }
    }
    r
}

fn apply(r: &[[f64; 4]; 4], p: [f64; 4]) -> [f64; 4] {
    std::array::from_fn(|i| (0..4).map(|j| r[i][j] * p[j]).sum())
}

fn apply_transpose(r: &[[f64; 4]; 4], p: [f64; 4]) -> [f64; 4] {
    std::array::from_fn(|i| (0..4).map(|j| r[j][i] * p[j]).sum())
}

const RADIUS: f64 = 2.0;

/// The octahedron sphere of `levels` subdivisions and radius [`RADIUS`] in R^3 (CCW seen from
/// outside) and the same sphere embedded in R^4 as `(x, y, z, 0)`, rotated by [`rotation_r4`].
fn spheres(levels: u32) -> (Value, Value) {
    let (positions, faces) = octahedron_sphere(levels).into_parts();
    let r3: Vec<[f64; 3]> = positions.iter().map(|p| p.map(|c| RADIUS * c)).collect();
    let rotation = rotation_r4();
    let r4: Vec<[f64; 4]> = r3
        .iter()
        .map(|p| apply(&rotation, [p[0], p[1], p[2], 0.0]))
        .collect();
    (
        json!({ "vertices": r3, "faces": faces }),
        json!({ "vertices": r4, "faces": faces }),
    )
}

/// The `n^3` grid of unit cubes, each split into the 6 tetrahedra of its monotone paths, mapped
/// into R^4 by the linear map `(x, y, z) -> (x, y, z, x / 2)` (a flat 3-manifold).
fn kuhn_cubes_r4(n: usize) -> Value {
    let m = n + 1;
    let index = |x: usize, y: usize, z: usize| ((z * m + y) * m + x) as u32;
    let vertices: Vec<[f64; 4]> = (0..m * m * m)
        .map(|v| {
            let (x, y, z) = ((v % m) as f64, ((v / m) % m) as f64, (v / (m * m)) as f64);
            [x, y, z, 0.5 * x]
        })
        .collect();
    let mut tets = Vec::new();
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                for axes in [
                    [0, 1, 2],
                    [0, 2, 1],
                    [1, 0, 2],
                    [1, 2, 0],
                    [2, 0, 1],
                    [2, 1, 0],
                ] {
                    let mut c = [x, y, z];
                    let mut tet = [index(x, y, z); 4];
                    for (k, axis) in axes.into_iter().enumerate() {
                        c[axis] += 1;
                        tet[k + 1] = index(c[0], c[1], c[2]);
                    }
                    tets.push(tet);
                }
            }
        }
    }
    json!({ "vertices": vertices, "tets": tets })
}

/// `POST path` with `body` as JSON, asking for `accept` where one is given.
async fn post_json(
    s: &Server,
    path: &str,
    accept: Option<&str>,
    body: &Value,
) -> reqwest::Response {
    let body = serde_json::to_vec(body).unwrap();
    match accept {
        Some(a) => s.post_accept(path, "application/json", a, body).await,
        None => s.post(path, Some("application/json"), body).await,
    }
}

/// `POST path` with `body` as JSON: the 200 JSON result.
async fn json_result(s: &Server, path: &str, body: &Value) -> Value {
    ok_json(post_json(s, path, None, body).await).await
}

fn numbers(v: &Value) -> Vec<Option<f64>> {
    v.as_array().unwrap().iter().map(Value::as_f64).collect()
}

/// Each row of `in_r4` (length 4), turned back by `rotation`, is the same row of `in_r3` in
/// the first three coordinates and 0 in the fourth, within `tolerance`.
fn assert_rotated_rows(
    in_r3: &[Value],
    in_r4: &[Value],
    rotation: &[[f64; 4]; 4],
    tolerance: f64,
    what: &str,
) {
    assert_eq!(in_r3.len(), in_r4.len());
    for (v, (a, b)) in in_r3.iter().zip(in_r4).enumerate() {
        let (a, b) = (json_f64s(a), json_f64s(b));
        assert_eq!(b.len(), 4, "{what} at {v}");
        let back = apply_transpose(rotation, [b[0], b[1], b[2], b[3]]);
        for c in 0..3 {
            assert!(
                (back[c] - a[c]).abs() < tolerance,
                "{what} at {v}: {back:?} vs {a:?}"
            );
        }
        assert!(
            back[3].abs() < tolerance,
            "{what} at {v} leaves R^3: {back:?}"
        );
    }
}

/// The fields R^n does not define are absent.
fn assert_no_normal_fields(body: &Value) {
    for key in [
        "normals",
        "k1",
        "k2",
        "principal_direction_1",
        "principal_direction_2",
    ] {
        assert!(body.get(key).is_none(), "{key} in {body}");
    }
}

/// A flat grid in R^2: K_G = 0 and |H| = 0 at every interior vertex, null on the boundary;
/// the summary's Gauss-Bonnet terms; the field route's document within the mesh result.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn flat_square_grid_in_r2_has_no_curvature() {
    let s = Server::default().await;
    let n = 7;
    let grid = square_grid_r2(n);
    let body = json_result(&s, "/v1/curvature", &grid).await;
    assert_eq!(
        (
            &body["dimension"],
            &body["manifold_dimension"],
            &body["vertex_count"],
            &body["face_count"],
            &body["cell_count"]
        ),
        (
            &json!(2),
            &json!(2),
            &json!(n * n),
            &json!(2 * (n - 1) * (n - 1)),
            &json!(2 * (n - 1) * (n - 1))
        )
    );
    assert_no_normal_fields(&body);
    let (h, k) = (
        numbers(&body["mean_curvature"]),
        numbers(&body["gaussian_curvature"]),
    );
    let status = body["vertex_status"].as_array().unwrap();
    let mut interior = 0;
    for v in 0..n * n {
        let (x, y) = (v % n, v / n);
        if x == 0 || y == 0 || x == n - 1 || y == n - 1 {
            assert_eq!(status[v], "boundary", "vertex {v}");
            assert_eq!(h[v], None, "vertex {v}");
            continue;
        }
        interior += 1;
        assert_eq!(status[v], "ok", "vertex {v}");
        assert!(h[v].unwrap().abs() < 1e-12, "H at {v}: {:?}", h[v]);
        assert!(k[v].unwrap().abs() < 1e-12, "K_G at {v}: {:?}", k[v]);
    }
    assert_eq!(interior, (n - 2) * (n - 2));
    // mean_curvature is |K| / 2, the field route's mean_curvature_norm halved.
    for (a, b) in h.iter().zip(numbers(&body["mean_curvature_norm"])) {
        assert_eq!(a.map(|x| 2.0 * x), b);
    }
    assert_eq!(body["mixed_area"], body["area"]);
    let summary = &body["summary"];
    assert_eq!(summary["euler_characteristic"], 1);
    assert_eq!(summary["boundary_loops"], 1);
    assert_eq!(summary["status_counts"]["ok"], interior);
    assert_eq!(summary["status_counts"]["boundary"], n * n - interior);
    let area = summary["total_area"].as_f64().unwrap();
    assert!((area - ((n - 1) * (n - 1)) as f64).abs() < 1e-12, "{area}");
    assert!(summary["total_gaussian_curvature"].as_f64().unwrap().abs() < 1e-12);
    let turning = summary["total_boundary_turning"].as_f64().unwrap();
    assert!((turning - std::f64::consts::TAU).abs() < 1e-12, "{turning}");
    assert!(summary["gauss_bonnet_residual"].as_f64().unwrap().abs() < 1e-12);
    // The field route's document for the same complex is in this one, member for member (the
    // per-vertex arrays, `status_counts`, `cell_count`, `grid`, ...).
    let field = json_result(&s, "/v1/fields/curvature", &grid).await;
    let field = field.as_object().unwrap();
    assert!(field.contains_key("mean_curvature_normal") && field.contains_key("grid"));
    for (key, value) in field {
        assert_eq!(&body[key], value, "{key}");
    }
    s.shutdown().await.unwrap();
}

/// A sphere embedded in R^4 as (x, y, z, 0) and rotated: |H| = 1/r and K_G = 1/r^2 as on the
/// sphere in R^3, whose `/v1/curvature` values it has to 1e-12 (rounding of the rotation).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rotated_sphere_in_r4_has_the_r3_spheres_curvature() {
    let s = Server::default().await;
    let (r3, r4) = spheres(4);
    let d3 = json_result(&s, "/v1/curvature", &r3).await;
    let d4 = json_result(&s, "/v1/curvature", &r4).await;
    assert_eq!(d4["dimension"], 4);
    assert_eq!(d4["vertex_count"], d3["vertex_count"]);
    assert_eq!(d4["face_count"], d3["face_count"]);
    assert_no_normal_fields(&d4);
    let vertices = d3["vertex_count"].as_u64().unwrap() as usize;
    for key in ["mean_curvature", "gaussian_curvature", "mixed_area"] {
        let (a, b) = (numbers(&d3[key]), numbers(&d4[key]));
        assert_eq!(a.len(), vertices);
        for (v, (x, y)) in a.iter().zip(&b).enumerate() {
            // The R^3 sphere is wound counter-clockwise: its signed H is +|H|.
            let (x, y) = (x.unwrap(), y.unwrap());
            assert!((x - y).abs() < 1e-12, "{key} at {v}: R^3 {x}, R^4 {y}");
        }
    }
    // Against the smooth sphere: the octahedron sphere's accuracy (README, Accuracy).
    let mean_error = |key: &str, exact: f64| {
        numbers(&d4[key])
            .iter()
            .map(|x| (x.unwrap() - exact).abs() / exact)
            .sum::<f64>()
            / vertices as f64
    };
    let (h_error, k_error) = (
        mean_error("mean_curvature", 1.0 / RADIUS),
        mean_error("gaussian_curvature", 1.0 / (RADIUS * RADIUS)),
    );
    assert!(h_error < 1e-4, "mean |H - 1/r| r = {h_error}");
    assert!(k_error < 5e-3, "mean |K - 1/r^2| r^2 = {k_error}");
    // K in R^4 is the rotated K in R^3 (the mean curvature normal), rows of length 4.
    let rotation = rotation_r4();
    let (k3, k4) = (
        d3["mean_curvature_normal"].as_array().unwrap(),
        d4["mean_curvature_normal"].as_array().unwrap(),
    );
    assert_rotated_rows(k3, k4, &rotation, 1e-12, "K");
    let (s3, s4) = (&d3["summary"], &d4["summary"]);
    assert_eq!(s4["euler_characteristic"], 2);
    // (R^3 flags every vertex `clamped`, an informative flag of k1, k2, which R^4 lacks.)
    assert_eq!(s4["status_counts"]["ok"], vertices);
    for key in ["total_area", "total_gaussian_curvature", "mean_edge_length"] {
        let (a, b) = (s3[key].as_f64().unwrap(), s4[key].as_f64().unwrap());
        assert!((a - b).abs() < 1e-12 * a.abs(), "{key}: {a} vs {b}");
    }
    assert!(s4["gauss_bonnet_residual"].as_f64().unwrap().abs() < 1e-9);
    s.shutdown().await.unwrap();
}

/// A tetrahedral 3-manifold (a flat block in R^4): K = 0 inside, null on the boundary, the
/// barycentric volumes, V - E + F - T = 1, and the quantities a 3-manifold lacks are 422s.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tetrahedral_complex_in_r4() {
    let s = Server::default().await;
    let n = 3;
    let block = kuhn_cubes_r4(n);
    let body = json_result(&s, "/v1/curvature", &block).await;
    let vertices = (n + 1).pow(3);
    let tets = 6 * n * n * n;
    assert_eq!(body["manifold_dimension"], 3);
    assert_eq!(body["dimension"], 4);
    assert_eq!(body["vertex_count"], vertices);
    assert_eq!(body["cell_count"], tets);
    assert_no_normal_fields(&body);
    for key in ["gaussian_curvature", "angle_defect", "mixed_area", "area"] {
        assert!(body.get(key).is_none(), "{key}");
    }
    // The image of a unit cube under (x, y, z) -> (x, y, z, x / 2) has volume sqrt(5) / 2.
    let cube = 1.25f64.sqrt();
    let (h, volume) = (numbers(&body["mean_curvature"]), numbers(&body["volume"]));
    let status = body["vertex_status"].as_array().unwrap();
    let m = n + 1;
    for v in 0..vertices {
        let c = [v % m, (v / m) % m, v / (m * m)];
        if c.iter().any(|&x| x == 0 || x == n) {
            assert_eq!((&status[v], h[v]), (&json!("boundary"), None), "vertex {v}");
        } else {
            assert_eq!(status[v], "ok", "vertex {v}");
            assert!(h[v].unwrap().abs() < 1e-12, "H at {v}: {:?}", h[v]);
            assert!((volume[v].unwrap() - cube).abs() < 1e-12, "{:?}", volume[v]);
        }
    }
    let summary = &body["summary"];
    assert_eq!(summary["euler_characteristic"], 1);
    assert_eq!(summary["edges"], body["summary"]["edges"]);
    // face_count: the distinct triangles of the tetrahedra (V - E + F - T = 1).
    let (e, f) = (
        summary["edges"].as_i64().unwrap(),
        body["face_count"].as_i64().unwrap(),
    );
    assert_eq!(vertices as i64 - e + f - tets as i64, 1);
    assert_eq!(summary["faces"], body["face_count"]);
    let total = summary["total_volume"].as_f64().unwrap();
    assert!((total - cube * (n * n * n) as f64).abs() < 1e-12, "{total}");
    for q in [
        "gaussian_curvature",
        "mixed_area",
        "angle_defect",
        "normals",
    ] {
        let r = post_json(&s, &format!("/v1/curvature?quantities={q}"), None, &block).await;
        let p = expect_problem(r, 422, "undefined-quantity").await;
        assert_eq!(
            (&p["quantity"], &p["dimension"], &p["manifold_dimension"]),
            (&json!(q), &json!(4), &json!(3)),
            "{p}"
        );
    }
    s.shutdown().await.unwrap();
}

/// `?quantities=` narrows the result as for R^3 (vertex_status always kept); a quantity R^n
/// does not define is a 422 naming it and the dimension.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn quantities_narrow_the_result_and_undefined_ones_are_422() {
    let s = Server::default().await;
    let (_, r4) = spheres(2);
    let path = "/v1/curvature?quantities=mean_curvature,integrated_mean_curvature_normal";
    let body = json_result(&s, path, &r4).await;
    assert_eq!(
        body["quantities"],
        json!([
            "mean_curvature",
            "integrated_mean_curvature_normal",
            "vertex_status"
        ])
    );
    for key in [
        "mean_curvature_norm",
        "mean_curvature_normal",
        "gaussian_curvature",
        "angle_defect",
        "area",
        "mixed_area",
    ] {
        assert!(body.get(key).is_none(), "{key} in a narrowed result");
    }
    let vertices = body["vertex_count"].as_u64().unwrap() as usize;
    assert_eq!(body["vertex_status"].as_array().unwrap().len(), vertices);
    let full = json_result(&s, "/v1/curvature", &r4).await;
    assert_eq!(body["mean_curvature"], full["mean_curvature"]);
    // integrated_mean_curvature_normal = K A, rows of length 4.
    let (ka, k, a) = (
        body["integrated_mean_curvature_normal"].as_array().unwrap(),
        full["mean_curvature_normal"].as_array().unwrap(),
        numbers(&full["mixed_area"]),
    );
    for v in 0..vertices {
        let (row, k) = (ka[v].as_array().unwrap(), k[v].as_array().unwrap());
        assert_eq!(row.len(), 4);
        for c in 0..4 {
            let want = k[c].as_f64().unwrap() * a[v].unwrap();
            assert!(
                (row[c].as_f64().unwrap() - want).abs() < 1e-15,
                "vertex {v}"
            );
        }
    }
    for q in ["k1", "k2", "normals", "principal_direction_1"] {
        let r = post_json(
            &s,
            &format!("/v1/curvature?quantities={q},mean_curvature"),
            None,
            &r4,
        )
        .await;
        let p = expect_problem(r, 422, "undefined-quantity").await;
        assert_eq!(
            (&p["quantity"], &p["dimension"]),
            (&json!(q), &json!(4)),
            "{p}"
        );
        assert_eq!(p["parameter"], "quantities");
        let detail = p["detail"].as_str().unwrap();
        assert!(detail.contains(q) && detail.contains("R^4"), "{detail}");
    }
    // Welding needs a tolerance R^n does not have: only exact (default) and none are taken.
    for (weld, status) in [("exact", 200), ("none", 200), ("1e-6", 422)] {
        let r = post_json(&s, &format!("/v1/curvature?weld={weld}"), None, &r4).await;
        assert_eq!(r.status().as_u16(), status, "weld={weld}");
    }
    s.shutdown().await.unwrap();
}

/// `application/x-npz`: one array per field of the JSON result, same names, `(V,)` or
/// `(V, n)`; the field route offers it for JSON complexes too.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn npz_round_trip_of_a_complex() {
    let s = Server::default().await;
    let (_, r4) = spheres(2);
    let json = json_result(&s, "/v1/curvature", &r4).await;
    let r = post_json(&s, "/v1/curvature", Some("application/x-npz"), &r4).await;
    let entries = ok_npz(r, "/v1/curvature").await;
    let vertices = json["vertex_count"].as_u64().unwrap() as usize;
    let mut names: Vec<String> = json["quantities"]
        .as_array()
        .unwrap()
        .iter()
        .map(|q| format!("{}.npy", q.as_str().unwrap()))
        .collect();
    names.sort();
    assert_eq!(npz_names(&entries), names);
    for (name, data) in &entries {
        let field = name.trim_end_matches(".npy");
        let npy = npyz::NpyFile::new(&data[..]).unwrap();
        if field == "vertex_status" {
            assert_eq!(npy.shape(), &[vertices as u64]);
            let statuses: Vec<Vec<u8>> = npy.into_vec().unwrap();
            for (a, b) in statuses.iter().zip(json[field].as_array().unwrap()) {
                assert_eq!(a.as_slice(), b.as_str().unwrap().as_bytes());
            }
            continue;
        }
        let expected: Vec<f64> = match &json[field] {
            Value::Array(rows) if rows[0].is_array() => {
                assert_eq!(npy.shape(), &[vertices as u64, 4], "{field}");
                rows.iter()
                    .flat_map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
                    .collect()
            }
            Value::Array(values) => {
                assert_eq!(npy.shape(), &[vertices as u64], "{field}");
                values
                    .iter()
                    .map(|x| x.as_f64().unwrap_or(f64::NAN))
                    .collect()
            }
            other => panic!("{field}: {other}"),
        };
        let got = npy_f64(data);
        for (a, b) in got.iter().zip(&expected) {
            assert!((a - b).abs() <= 1e-15 * a.abs(), "{field}: {a} vs {b}");
        }
    }
    // The field route: a JSON complex's curvature as .npz, arrays of (V,) and (V, n).
    let r = post_json(&s, "/v1/fields/curvature", Some("application/x-npz"), &r4).await;
    let entries = ok_npz(r, "/v1/fields/curvature").await;
    let normal = npyz::NpyFile::new(&entries["mean_curvature_normal.npy"][..]).unwrap();
    assert_eq!(normal.shape(), &[vertices as u64, 4]);
    let norms = npy_f64(&entries["mean_curvature_norm.npy"]);
    assert_eq!(norms.len(), vertices);
    assert!(entries.contains_key("vertex_flags.npy"));
    s.shutdown().await.unwrap();
}

/// GLB cannot hold points in R^n: a 406 problem listing what is offered, synchronously and
/// from `GET /v1/jobs/{id}/result` (the body is parsed after the route's negotiation).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn glb_of_a_complex_is_406() {
    let s = Server::default().await;
    let (_, r4) = spheres(1);
    let r = post_json(&s, "/v1/curvature", Some("model/gltf-binary"), &r4).await;
    let p = expect_problem(r, 406, "not-acceptable").await;
    assert_eq!(
        p["supported"],
        json!(["application/json", "application/x-npz"])
    );
    // A preference among several: the best one a complex has.
    let r = post_json(
        &s,
        "/v1/curvature",
        Some("model/gltf-binary, application/x-npz;q=0.5"),
        &r4,
    )
    .await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()[CONTENT_TYPE], "application/x-npz");
    let tets = kuhn_cubes_r4(1);
    let r = post_json(&s, "/v1/curvature", Some("model/gltf-binary"), &tets).await;
    expect_problem(r, 406, "not-acceptable").await;
    // Asynchronously: the job succeeds; its result is a 406 as GLB and JSON otherwise.
    for (route, supported) in [
        (
            "/v1/curvature",
            json!(["application/json", "application/x-npz"]),
        ),
        ("/v1/smooth?steps=1", json!(["application/json"])),
    ] {
        let body = serde_json::to_vec(&r4).unwrap();
        let location = s.submit_async(route, Some("application/json"), body).await;
        let job = s.poll_until_finished(&location).await;
        assert_eq!(job["status"], "succeeded", "{job}");
        let r = s.result(&location, Some("model/gltf-binary")).await;
        let p = expect_problem(r, 406, "not-acceptable").await;
        assert_eq!(p["supported"], supported, "{route}");
        let body = ok_json(s.result(&location, None).await).await;
        assert_eq!(body["vertices"].is_array(), route.starts_with("/v1/smooth"));
    }
    s.shutdown().await.unwrap();
}

/// `/v1/smooth` (implicit, the default) on the rotated sphere in R^4: rows of length 4, the same
/// faces, and the R^3 sphere's implicit flow rotated (without volume preservation, which R^n
/// does not have); any Accept but JSON is a 406.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn implicit_smoothing_of_the_sphere_in_r4_shrinks_it_like_in_r3() {
    let s = Server::default().await;
    let (r3, r4) = spheres(3);
    let query = "steps=2&time_step=1";
    let smooth4 = json_result(&s, &format!("/v1/smooth?{query}"), &r4).await;
    let smooth3 = ok_json(
        post_json(
            &s,
            &format!("/v1/smooth?{query}&preserve_volume=false"),
            Some("application/json"),
            &r3,
        )
        .await,
    )
    .await;
    assert_eq!(smooth4["faces"], r4["faces"]);
    assert!(smooth4.get("tets").is_none());
    let rotation = rotation_r4();
    let (rows3, rows4) = (
        smooth3["vertices"].as_array().unwrap(),
        smooth4["vertices"].as_array().unwrap(),
    );
    assert_eq!(rows3.len(), rows4.len());
    let radius = |p: &[f64]| p.iter().map(|x| x * x).sum::<f64>().sqrt();
    let (mut mean3, mut mean4) = (0.0, 0.0);
    assert_rotated_rows(rows3, rows4, &rotation, 1e-9, "position");
    for (a, b) in rows3.iter().zip(rows4) {
        mean3 += radius(&json_f64s(a));
        mean4 += radius(&json_f64s(b));
    }
    let count = rows3.len() as f64;
    let (mean3, mean4) = (mean3 / count, mean4 / count);
    assert!(
        mean4 < 0.99 * RADIUS,
        "the flow shrinks the sphere: {mean4}"
    );
    assert!((mean3 - mean4).abs() < 1e-9, "{mean3} vs {mean4}");
    // Parameters that describe what the nD flow does anyway are taken.
    for query in [
        "fix_boundary=false",
        "preserve_volume=false",
        "weld=none",
        "rebuild_operator=false&solver=iterative",
    ] {
        let r = post_json(&s, &format!("/v1/smooth?steps=1&{query}"), None, &r4).await;
        assert_eq!(r.status(), StatusCode::OK, "{query}");
    }
    for accept in ["model/gltf-binary", "model/obj", "model/*"] {
        let r = post_json(&s, "/v1/smooth?steps=1", Some(accept), &r4).await;
        let p = expect_problem(r, 406, "not-acceptable").await;
        assert_eq!(p["supported"], json!(["application/json"]), "{accept}");
    }
    // A tetrahedral complex comes back with its tets.
    let tets = kuhn_cubes_r4(2);
    let out = ok_json(post_json(&s, "/v1/smooth?steps=1", Some("*/*"), &tets).await).await;
    assert_eq!(out["tets"], tets["tets"]);
    assert_eq!(
        out["vertices"].as_array().unwrap()[0]
            .as_array()
            .unwrap()
            .len(),
        4
    );
    s.shutdown().await.unwrap();
}

/// `method=anisotropic` (section 6.3, surfaces in R^3) is a 422 that points to the field
/// route's edge-stopping flow; so is any anisotropic-only parameter off its default.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn anisotropic_smoothing_of_a_complex_is_422() {
    let s = Server::default().await;
    let (_, r4) = spheres(1);
    let r = post_json(&s, "/v1/smooth?method=anisotropic", None, &r4).await;
    let p = expect_problem(r, 422, "unsupported-parameter").await;
    assert_eq!(p["parameter"], "method");
    assert_eq!(p["alternative"], "/v1/fields/smooth?method=anisotropic");
    assert_eq!(p["dimension"], 4);
    assert!(
        p["detail"]
            .as_str()
            .unwrap()
            .contains("/v1/fields/smooth?method=anisotropic"),
        "{p}"
    );
    let flat = square_grid_r2(4);
    let r = post_json(&s, "/v1/smooth?method=anisotropic&steps=2", None, &flat).await;
    expect_problem(r, 422, "unsupported-parameter").await;
    for (query, parameter) in [
        ("threshold=0.7", "threshold"),
        ("min_weight=0", "min_weight"),
        ("mollify=0", "mollify"),
        ("mollifier=linear", "mollifier"),
        ("straighten_features=true", "straighten_features"),
        ("weld=1e-6", "weld"),
    ] {
        let r = post_json(&s, &format!("/v1/smooth?{query}"), None, &r4).await;
        let p = expect_problem(r, 422, "unsupported-parameter").await;
        assert_eq!(p["parameter"], parameter, "{query}");
    }
    // At their defaults they are ignored.
    let r = post_json(
        &s,
        "/v1/smooth?steps=1&threshold=0.5&min_weight=-0.1&mollify=8&mollifier=guided",
        None,
        &r4,
    )
    .await;
    assert_eq!(r.status(), StatusCode::OK);
    s.shutdown().await.unwrap();
}

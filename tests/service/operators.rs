//! `POST /v1/operators` through the real server: the stiffness `L` (exact cotangents on a
//! square, symmetric, zero row sums, `L 1 = 0`), the mass `M` (summing to the area), welding
//! and `vertex_map`, the three representations with their negotiation, complexes in R^n and of
//! tetrahedra, jobs, the problems, and a real third-party read: scipy's `load_npz` on the
//! answer, compared with libigl's `cotmatrix` and `massmatrix` (`operators_check.py`).

use std::path::Path;
use std::process::Command;

use reqwest::StatusCode;
use reqwest::header::CONTENT_TYPE;
use serde_json::{Value, json};

use super::support::*;

/// The unit square `0 (0,0) 1 (1,0) 2 (1,1) 3 (0,1)` as two right triangles sharing the
/// diagonal 0-2: every boundary edge faces a 45 degree corner (`w = cot 45 / 2 = 1/2`), the
/// diagonal two right angles (`w = 0`).
fn square_obj() -> Vec<u8> {
    b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n".to_vec()
}

/// The exact `L` of [`square_obj`].
const SQUARE_L: [[f64; 4]; 4] = [
    [1.0, -0.5, 0.0, -0.5],
    [-0.5, 1.0, -0.5, 0.0],
    [0.0, -0.5, 1.0, -0.5],
    [-0.5, 0.0, -0.5, 1.0],
];

/// A COO JSON answer as a dense matrix (checking shape and the triplets' lengths).
fn dense(body: &Value) -> Vec<Vec<f64>> {
    let n = body["shape"][0].as_u64().unwrap() as usize;
    assert_eq!(body["shape"], json!([n, n]), "{body}");
    let (rows, cols, values) = (
        body["rows"].as_array().unwrap(),
        body["cols"].as_array().unwrap(),
        body["values"].as_array().unwrap(),
    );
    assert!(rows.len() == cols.len() && cols.len() == values.len());
    let mut m = vec![vec![0.0; n]; n];
    for ((r, c), v) in rows.iter().zip(cols).zip(values) {
        let (r, c) = (r.as_u64().unwrap() as usize, c.as_u64().unwrap() as usize);
        assert_eq!(m[r][c], 0.0, "entry ({r}, {c}) stored once");
        m[r][c] = v.as_f64().unwrap();
    }
    m
}

/// `L = L^T` exactly, every row sums to 0 and `L 1 = 0` within `tolerance` of the diagonal.
fn assert_laplacian(l: &[Vec<f64>], tolerance: f64) {
    for (i, row) in l.iter().enumerate() {
        for (j, &x) in row.iter().enumerate() {
            assert_eq!(x.to_bits(), l[j][i].to_bits(), "L[{i}][{j}] = L[{j}][{i}]");
            if i != j {
                assert!(x <= 0.0, "off-diagonal L[{i}][{j}] = {x} <= 0 here");
            }
        }
        let sum: f64 = row.iter().sum();
        assert!(
            sum.abs() <= tolerance * row[i].abs(),
            "row {i} sums to {sum}"
        );
    }
}

async fn operator_json(s: &Server, query: &str, content_type: &str, body: Vec<u8>) -> Value {
    let r = s
        .post_accept(
            &format!("/v1/operators{query}"),
            content_type,
            "application/json",
            body,
        )
        .await;
    ok_json(r).await
}

/// The mass matrix `M` (`?matrix=mass`) of `body` as COO JSON, with `&area={area}` unless
/// `area` is empty (the default, mixed).
async fn mass_json(s: &Server, area: &str, content_type: &str, body: Vec<u8>) -> Value {
    let query = match area {
        "" => "?matrix=mass".to_string(),
        area => format!("?matrix=mass&area={area}"),
    };
    operator_json(s, &query, content_type, body).await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn laplacian_and_mass_of_a_square_are_exact() {
    let s = Server::default().await;
    let body = operator_json(&s, "?matrix=laplacian", "model/obj", square_obj()).await;
    assert_eq!(body["matrix"], "laplacian");
    assert_eq!(body["area"], Value::Null);
    assert_eq!(body["cells"], "mesh");
    assert_eq!(body["vertex_map"], json!([0, 1, 2, 3]));
    let l = dense(&body);
    for (i, row) in SQUARE_L.iter().enumerate() {
        assert_eq!(l[i], row, "row {i}");
    }
    assert_laplacian(&l, 0.0);
    // The default matrix is L.
    let default = operator_json(&s, "", "model/obj", square_obj()).await;
    assert_eq!(default, body);
    // M: mixed (here the Voronoi shares of right triangles: 1/4 each) and barycentric.
    for (area, expected) in [
        ("", [0.25; 4]),
        ("mixed", [0.25; 4]),
        ("voronoi", [0.25; 4]),
        ("barycentric", [1.0 / 3.0, 1.0 / 6.0, 1.0 / 3.0, 1.0 / 6.0]),
    ] {
        let body = mass_json(&s, area, "model/obj", square_obj()).await;
        let m = dense(&body);
        assert_eq!(body["rows"], json!([0, 1, 2, 3]), "{area}: diagonal");
        let diagonal: Vec<f64> = (0..4).map(|i| m[i][i]).collect();
        for (got, want) in diagonal.iter().zip(expected) {
            assert!((got - want).abs() < 1e-15, "{area}: {diagonal:?}");
        }
        assert!((diagonal.iter().sum::<f64>() - 1.0).abs() < 1e-15, "area 1");
        let kind = if area.is_empty() { "mixed" } else { area };
        assert_eq!(body["area"], kind);
    }
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn welded_soup_has_the_meshs_operator_and_a_vertex_map() {
    let s = Server::default().await;
    let mesh = operator_json(&s, "", "model/obj", obj()).await;
    let l = dense(&mesh);
    assert_eq!(l.len(), 6);
    assert_laplacian(&l, 1e-15);
    // Every edge of the octahedron faces two 60 degree corners: w = cot 60 = 1/sqrt(3).
    let w = 1.0 / 3f64.sqrt();
    assert!((l[0][2] + w).abs() < 1e-15 && (l[0][0] - 4.0 * w).abs() < 1e-14);
    assert_eq!(l[0][1], 0.0, "opposite vertices are not neighbours");
    // L x = 0 for constants, to rounding.
    for row in &l {
        let lx: f64 = row.iter().map(|x| x * 7.5).sum();
        assert!(lx.abs() < 1e-13, "{lx}");
    }
    // The STL triangle soup: 24 input vertices welded to the octahedron's 6.
    let soup = operator_json(&s, "", "model/stl", stl_ascii()).await;
    assert_eq!(soup["shape"], json!([6, 6]));
    assert_eq!(soup["input_vertex_count"], 24);
    let map: Vec<usize> = soup["vertex_map"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as usize)
        .collect();
    assert_eq!(map.len(), 24);
    let mut rows = map.clone();
    rows.sort();
    rows.dedup();
    assert_eq!(rows, [0, 1, 2, 3, 4, 5], "every row has an input vertex");
    assert_laplacian(&dense(&soup), 1e-15);
    // weld=none keeps the soup apart: 8 separate triangles.
    let apart = operator_json(&s, "?weld=none", "model/stl", stl_ascii()).await;
    assert_eq!(apart["shape"], json!([24, 24]));
    // M sums to the area, 8 equilateral triangles of side sqrt(2): 4 sqrt(3).
    for area in ["mixed", "barycentric", "voronoi"] {
        let body = mass_json(&s, area, "model/stl", stl_ascii()).await;
        let total: f64 = json_f64s(&body["values"]).iter().sum();
        assert!((total - 4.0 * 3f64.sqrt()).abs() < 1e-13, "{area}: {total}");
    }
    s.shutdown().await.unwrap();
}

/// A MatrixMarket answer: its `%` lines, its size line (rows, columns, entries) and its
/// entries (1-based row, column, value).
type MatrixMarket<'a> = (
    Vec<&'a str>,
    (usize, usize, usize),
    Vec<(usize, usize, f64)>,
);

/// The MatrixMarket lines of an answer: banner, comments, size line, entries.
fn matrix_market(text: &str) -> MatrixMarket<'_> {
    let lines: Vec<&str> = text.lines().collect();
    let comments: Vec<&str> = lines
        .iter()
        .take_while(|l| l.starts_with('%'))
        .copied()
        .collect();
    let rest = &lines[comments.len()..];
    let size: Vec<usize> = rest[0].split(' ').map(|x| x.parse().unwrap()).collect();
    let entries = rest[1..]
        .iter()
        .map(|l| {
            let p: Vec<&str> = l.split(' ').collect();
            (
                p[0].parse().unwrap(),
                p[1].parse().unwrap(),
                p[2].parse().unwrap(),
            )
        })
        .collect();
    (comments, (size[0], size[1], size[2]), entries)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn representations_by_accept() {
    let s = Server::default().await;
    // MatrixMarket without Accept, for */*, text/* and text/plain.
    for accept in [
        None,
        Some("*/*"),
        Some("text/*"),
        Some("text/plain"),
        Some("text/x-matrix-market"),
    ] {
        let mut headers = vec![("content-type", "model/obj")];
        if let Some(a) = accept {
            headers.push(("accept", a));
        }
        let r = s.post_with("/v1/operators", &headers, square_obj()).await;
        assert_eq!(r.status(), StatusCode::OK, "{accept:?}");
        assert_eq!(
            r.headers()[CONTENT_TYPE],
            "text/x-matrix-market",
            "{accept:?}"
        );
        let text = r.text().await.unwrap();
        let (comments, size, entries) = matrix_market(&text);
        assert_eq!(
            comments[0],
            "%%MatrixMarket matrix coordinate real symmetric"
        );
        assert!(comments.contains(&"% vertex_map 4"), "{text}");
        assert!(comments.contains(&"% 0 1 2 3"), "{text}");
        // The lower triangle of the 4 x 4 pattern: 4 diagonal and 5 edges (diagonal 0-2 too).
        assert_eq!(size, (4, 4, 9));
        for (i, j, v) in entries {
            assert!(j <= i, "lower triangle");
            assert_eq!(v, SQUARE_L[i - 1][j - 1], "({i}, {j})");
        }
    }
    // .npz for application/x-npz, application/zip and application/*.
    for accept in ["application/x-npz", "application/zip", "application/*"] {
        let r = s
            .post_accept("/v1/operators", "model/obj", accept, square_obj())
            .await;
        let entries = ok_npz(r, accept).await;
        assert_eq!(
            npz_names(&entries),
            [
                "data.npy",
                "format.npy",
                "indices.npy",
                "indptr.npy",
                "shape.npy",
                "vertex_map.npy"
            ]
        );
        // CSR row by row, columns ascending (the diagonal 0-2 stored as 0).
        let data = npy_f64(&entries["data.npy"]);
        let expected = [
            1.0, -0.5, 0.0, -0.5, -0.5, 1.0, -0.5, 0.0, -0.5, 1.0, -0.5, -0.5, -0.5, 1.0,
        ];
        assert_eq!(data, expected, "{accept}");
    }
    // Nothing else: a 406 naming what there is.
    let r = s
        .post_accept(
            "/v1/operators",
            "model/obj",
            "model/gltf-binary",
            square_obj(),
        )
        .await;
    let problem = expect_problem(r, 406, "not-acceptable").await;
    assert_eq!(
        problem["supported"],
        json!([
            "text/x-matrix-market",
            "application/x-npz",
            "application/json"
        ])
    );
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn complexes_jobs_and_problems() {
    let s = Server::default().await;
    // The octahedron in R^4 (an isometric embedding) has the octahedron's L.
    let in_r3 = dense(&operator_json(&s, "", "model/obj", obj()).await);
    let r4 = operator_json(
        &s,
        "",
        "application/json",
        octa_complex(|p| vec![p[0], p[1], p[2], 0.0]),
    )
    .await;
    assert_eq!(r4["cells"], "triangles");
    assert_eq!(r4["dimension"], 4);
    assert_eq!(r4["vertex_map"], json!([0, 1, 2, 3, 4, 5]));
    let l4 = dense(&r4);
    for (a, b) in l4.iter().flatten().zip(in_r3.iter().flatten()) {
        assert!((a - b).abs() < 1e-14, "{a} vs {b}");
    }
    // One tetrahedron: L symmetric with zero row sums, M the barycentric volumes (1/6 / 4).
    let tet = serde_json::to_vec(&json!({
        "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]],
        "tets": [[0, 1, 2, 3]],
    }))
    .unwrap();
    let body = operator_json(&s, "", "application/json", tet.clone()).await;
    assert_eq!(body["cells"], "tetrahedra");
    assert_laplacian(&dense(&body), 1e-15);
    let mass = mass_json(&s, "mixed", "application/json", tet).await;
    assert_eq!(mass["area"], "barycentric");
    for v in mass["values"].as_array().unwrap() {
        assert!((v.as_f64().unwrap() - 1.0 / 24.0).abs() < 1e-16, "{mass}");
    }
    // A complex is never welded.
    let r = s
        .post(
            "/v1/operators?weld=1e-6",
            Some("application/json"),
            octa_complex(|p| vec![p[0], p[1], p[2], 0.0]),
        )
        .await;
    expect_problem(r, 422, "unsupported-parameter").await;
    // As a job: kind `operators`, the result fetched again in another representation.
    let location = s
        .submit_async("/v1/operators?matrix=mass", Some("model/obj"), square_obj())
        .await;
    let job = s.poll_until_finished(&location).await;
    assert_eq!(job["kind"], "operators");
    assert_eq!(job["status"], "succeeded");
    let r = s.result(&location, Some("application/json")).await;
    assert_eq!(ok_json(r).await["matrix"], "mass");
    let r = s.result(&location, None).await;
    assert_eq!(r.headers()[CONTENT_TYPE], "text/x-matrix-market");
    // Problems as on the other routes.
    let r = s
        .post("/v1/operators?matrix=stiffness", Some("model/obj"), obj())
        .await;
    let p = expect_problem(r, 400, "invalid-parameter").await;
    assert_eq!(p["parameter"], "matrix");
    let r = s
        .post("/v1/operators?colormap=viridis", Some("model/obj"), obj())
        .await;
    expect_problem(r, 400, "invalid-parameter").await;
    let r = s
        .post(
            "/v1/operators",
            Some("model/obj"),
            b"v 0 0 0\nf 1 2 3\n".to_vec(),
        )
        .await;
    assert_eq!(r.status().as_u16() / 100, 4);
    let r = s.post("/v1/operators", Some("model/obj"), Vec::new()).await;
    expect_problem(r, 400, "empty-body").await;
    s.shutdown().await.unwrap();
}

/// scipy reads the `.npz` answer with `load_npz`, and it equals `-igl.cotmatrix` and
/// `igl.massmatrix` on an irregular mesh with obtuse triangles (`operators_check.py`).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scipy_reads_the_npz_and_it_matches_libigl() {
    let s = Server::default().await;
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/service/operators_check.py");
    let base = s.base.clone();
    let output = tokio::task::spawn_blocking(move || {
        Command::new("python3")
            .arg(&script)
            .arg(&base)
            .output()
            .unwrap_or_else(|e| panic!("python3 cannot be run ({e}): install Python 3"))
    })
    .await
    .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        output.status.success(),
        "operators_check.py failed (it needs numpy, scipy and libigl: \
         `python3 -m pip install numpy scipy libigl`):\n{stdout}\n{stderr}"
    );
    assert!(
        stdout.contains("operators: scipy load_npz and libigl agree"),
        "{stdout}"
    );
    s.shutdown().await.unwrap();
}

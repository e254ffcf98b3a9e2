//! Request parsing through the real server: how every POST route reads its body, headers and
//! query string.

use super::*;

/// A PLY header of thousands of lines is refused at the limit (413, naming it and the line)
/// at once, instead of being parsed in quadratic time.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ply_headers_are_bounded() {
    let s = Server::default().await;
    let elements: String = (0..100_000).map(|i| format!("element e{i} 0\n")).collect();
    let body = format!(
        "ply\nformat ascii 1.0\n{elements}element vertex 3\nproperty float x\nproperty float y\n\
         property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\
         0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"
    );
    let start = Instant::now();
    let r = s
        .post("/v1/curvature", Some("application/ply"), body.into_bytes())
        .await;
    let body = problem(r, 413, "limit-exceeded").await;
    assert!(
        start.elapsed() < Duration::from_secs(5),
        "{:?}",
        start.elapsed()
    );
    assert_eq!(
        (&body["format"], &body["limit"], &body["line"]),
        (&json!("ply"), &json!(4096), &json!(4097)),
        "{body}"
    );
    assert!(
        body["detail"].as_str().unwrap().contains("4096 lines"),
        "{body}"
    );
    s.shutdown().await.unwrap();
}

//! Request bodies with a `Content-Encoding`: gzip is decoded under the same body limit as a
//! plain body (counted in decoded bytes, so a compression bomb is a 413), any other coding is a
//! 415 `unsupported-content-encoding`, and compressed bytes are never parsed as a mesh.

use std::io::Write as _;

use beltrami::service::ServiceConfig;
use flate2::Compression;
use flate2::write::GzEncoder;
use reqwest::StatusCode;
use serde_json::json;

use super::support::*;

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut encoder = GzEncoder::new(Vec::new(), Compression::default());
    encoder.write_all(bytes).unwrap();
    encoder.finish().unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gzip_request_body_is_read_like_the_plain_one() {
    let s = Server::default().await;
    let plain = ok_json(s.post("/v1/curvature", Some("model/obj"), obj()).await).await;
    let declared = [("content-type", "model/obj"), ("content-encoding", "gzip")];
    let r = s.post_with("/v1/curvature", &declared, gzip(&obj())).await;
    let decoded = ok_json(r).await;
    assert_eq!(decoded["mean_curvature"], plain["mean_curvature"]);
    // Sniffed after decoding: the format comes from the decoded bytes.
    let sniffed = [("content-encoding", "GZIP, identity")];
    let r = s
        .post_with("/v1/curvature", &sniffed, gzip(&ply_binary()))
        .await;
    let decoded = ok_json(r).await;
    assert_eq!(decoded["mean_curvature"].as_array().unwrap().len(), 6);
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_compression_bomb_is_a_413_and_other_codings_are_a_415() {
    let limit = 64 * 1024;
    let s = Server::start(ServiceConfig {
        body_limit_bytes: limit,
        ..config()
    })
    .await;
    // 1 MiB of one comment line: a few kB compressed, 16 times the limit decoded.
    let mut large = obj();
    large.push(b'#');
    large.extend(std::iter::repeat_n(b' ', 1 << 20));
    large.push(b'\n');
    let bomb = gzip(&large);
    assert!(bomb.len() < limit / 4, "{} bytes compressed", bomb.len());
    let declared = [("content-type", "model/obj"), ("content-encoding", "gzip")];
    let r = s.post_with("/v1/curvature", &declared, bomb).await;
    let p = expect_problem(r, 413, "limit-exceeded").await;
    assert_eq!(p["limit"], limit);

    for coding in ["br", "zstd", "gzip, deflate", "gzip, gzip"] {
        let headers = [("content-type", "model/obj"), ("content-encoding", coding)];
        let r = s.post_with("/v1/curvature", &headers, obj()).await;
        let p = expect_problem(r, 415, "unsupported-content-encoding").await;
        assert_eq!(p["content_encoding"], coding, "{coding}");
        assert_eq!(p["supported"], json!(["gzip", "identity"]), "{coding}");
    }

    // A broken gzip stream is refused, not read as the bytes it happens to decode to.
    let mut broken = gzip(&obj());
    broken.truncate(broken.len() / 2);
    let r = s.post_with("/v1/curvature", &declared, broken).await;
    assert_eq!(r.status(), StatusCode::BAD_REQUEST);
    s.shutdown().await.unwrap();
}

//! Response compression: every offered coding (zstd, gzip) decodes to the identity answer's
//! bytes, for a small body (compressed inline) and a large one (in chunks on the blocking
//! threads), and `/healthz` answers while four large compressed answers stream (its latency is
//! measured in `benches/compression.py`, not asserted here).

use std::io::Read as _;
use std::time::{Duration, Instant};

use beltrami::service::ServiceConfig;
use reqwest::StatusCode;
use reqwest::header::{CONTENT_ENCODING, CONTENT_LENGTH, VARY};

use super::support::*;

fn decode(coding: &str, bytes: &[u8]) -> Vec<u8> {
    match coding {
        "gzip" => {
            // One gzip member: `GzDecoder` stops after the first, so a stream of several
            // members would come out short.
            let mut out = Vec::new();
            flate2::read::GzDecoder::new(bytes)
                .read_to_end(&mut out)
                .unwrap();
            out
        }
        "zstd" => zstd::decode_all(bytes).unwrap(),
        other => panic!("unexpected coding {other}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_offered_coding_decodes_to_the_identity_bytes() {
    let s = Server::default().await;
    // The octahedron's JSON is a few kB (inline); the level-6 sphere's about 6 MB, two chunks.
    for (what, mesh) in [("octahedron", obj()), ("sphere 6", sphere_obj(6))] {
        let location = s.submit_obj(mesh).await;
        s.poll_until_finished(&location).await;
        let result = format!("{location}/result");
        let identity = s.get(&result).await;
        assert_eq!(identity.status(), StatusCode::OK, "{what}");
        assert!(!identity.headers().contains_key(CONTENT_ENCODING), "{what}");
        let vary: Vec<_> = identity.headers().get_all(VARY).iter().collect();
        assert!(
            vary.iter().any(|v| *v == "accept-encoding"),
            "{what}: {vary:?}"
        );
        let identity = identity.bytes().await.unwrap();
        for (accept, coding) in [
            ("gzip", "gzip"),
            ("x-gzip", "gzip"),
            ("zstd", "zstd"),
            ("gzip, deflate, br, zstd", "zstd"),
            ("zstd;q=0.5, gzip", "gzip"),
        ] {
            let r = s.get_with(&result, &[("accept-encoding", accept)]).await;
            assert_eq!(r.status(), StatusCode::OK, "{what} {accept}");
            assert_eq!(r.headers()[CONTENT_ENCODING], coding, "{what} {accept}");
            let compressed = r.bytes().await.unwrap();
            // gzip level 1 keeps about 56 % of a large JSON result, zstd level 1 33 %.
            assert!(compressed.len() < identity.len() * 2 / 3, "{what} {accept}");
            let decoded = decode(coding, &compressed);
            assert!(decoded == identity, "{what} {accept}: decoded bytes differ");
        }
        for accept in ["identity", "br", "gzip;q=0"] {
            let r = s.get_with(&result, &[("accept-encoding", accept)]).await;
            assert!(
                !r.headers().contains_key(CONTENT_ENCODING),
                "{what} {accept}"
            );
            assert!(r.bytes().await.unwrap() == identity, "{what} {accept}");
        }
    }
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn healthz_answers_while_four_large_compressed_answers_stream() {
    let s = Server::default().await;
    let mut locations = Vec::new();
    for _ in 0..4 {
        let location = s.submit_obj(sphere_obj(7)).await;
        locations.push(location);
    }
    for location in &locations {
        s.poll_until_finished(location).await;
    }
    let fetches: Vec<_> = locations
        .iter()
        .map(|location| {
            let api = s.api();
            let result = format!("{location}/result");
            tokio::spawn(async move {
                let r = api.get_with(&result, &[("accept-encoding", "gzip")]).await;
                assert_eq!(r.status(), StatusCode::OK);
                assert_eq!(r.headers()[CONTENT_ENCODING], "gzip");
                let body = r.bytes().await.unwrap();
                decode("gzip", &body).len()
            })
        })
        .collect();
    let mut answered = 0;
    let mut slowest = Duration::ZERO;
    while !fetches.iter().all(|f| f.is_finished()) {
        let start = Instant::now();
        let r = s.get("/healthz").await;
        assert_eq!(r.status(), StatusCode::OK);
        slowest = slowest.max(start.elapsed());
        answered += 1;
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    for f in fetches {
        assert!(
            f.await.unwrap() > 10_000_000,
            "a level-7 sphere's JSON is over 10 MB"
        );
    }
    assert!(
        answered >= 1,
        "/healthz answered while the results streamed"
    );
    eprintln!(
        "/healthz answered {answered} times while 4 gzip answers streamed; slowest {slowest:?}"
    );
    s.shutdown().await.unwrap();
}

/// A result larger than one chunk (4 MiB) streams from its render: answered without
/// `Content-Length` (chunked), complete; a small one is answered whole with its length.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_large_result_streams_from_its_render_and_a_small_one_has_its_length() {
    let s = Server::default().await;
    for (what, mesh, vertices, streamed) in [
        ("octahedron", obj(), 6, false),
        ("sphere 6", sphere_obj(6), 16_386, true),
    ] {
        let r = s.post("/v1/curvature", Some("model/obj"), mesh).await;
        assert_eq!(r.status(), StatusCode::OK, "{what}");
        let length = r.headers().get(CONTENT_LENGTH).cloned();
        let body = r.bytes().await.unwrap();
        match length {
            Some(length) => {
                assert!(!streamed, "{what}: answered with Content-Length {length:?}");
                assert_eq!(length.to_str().unwrap(), body.len().to_string(), "{what}");
            }
            None => assert!(streamed, "{what}: answered without Content-Length"),
        }
        assert_eq!(streamed, body.len() > 4 << 20, "{what}: {} B", body.len());
        let json: serde_json::Value = serde_json::from_slice(&body).unwrap();
        assert_eq!(json["vertex_count"], vertices, "{what}");
        assert_eq!(
            json["mean_curvature"].as_array().unwrap().len(),
            vertices,
            "{what}"
        );
    }
    s.shutdown().await.unwrap();
}

/// After a restart a durable store serves its results from the store (a file or database
/// rows, streamed: the body's size is unknown to the compression), compressed like any other.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_result_streamed_from_a_durable_store_is_compressed_too() {
    for (name, store) in Durable::each("compressed-stored") {
        let on_store = || {
            store.config(ServiceConfig {
                shutdown_grace_s: 0,
                ..config()
            })
        };
        let s = Server::start(on_store()).await;
        let location = s.submit_obj(sphere_obj(5)).await;
        assert_eq!(
            s.poll_until_finished(&location).await["status"],
            "succeeded"
        );
        s.shutdown().await.unwrap();

        let s = Server::start(on_store()).await;
        let result = format!("{location}/result");
        let identity = s.get(&result).await.bytes().await.unwrap();
        assert!(identity.len() > 1 << 20, "{name}: {} B", identity.len());
        for (accept, coding) in [("gzip", "gzip"), ("zstd", "zstd")] {
            let r = s.get_with(&result, &[("accept-encoding", accept)]).await;
            assert_eq!(r.status(), StatusCode::OK, "{name} {accept}");
            assert_eq!(r.headers()[CONTENT_ENCODING], coding, "{name} {accept}");
            assert!(!r.headers().contains_key(CONTENT_LENGTH), "{name} {accept}");
            let decoded = decode(coding, &r.bytes().await.unwrap());
            assert!(decoded == identity, "{name} {accept}: decoded bytes differ");
        }
        s.shutdown().await.unwrap();
    }
}

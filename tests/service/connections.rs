//! Connection-level bounds, driven over raw TCP: a request head or body that trickles in
//! slowly (slowloris) does not hold a connection for ever.

use std::time::{Duration, Instant};

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use super::support::{Server, config, obj};

/// Reads until the peer closes (or `give_up` passes): the bytes and whether it closed.
async fn read_until_closed(stream: &mut TcpStream, give_up: Duration) -> (Vec<u8>, bool) {
    let deadline = Instant::now() + give_up;
    let mut received = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match tokio::time::timeout(left, stream.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) => return (received, true),
            Ok(Ok(n)) => received.extend_from_slice(&buf[..n]),
            Err(_) => return (received, false),
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_request_head_that_never_ends_is_cut_off() {
    let server = Server::start(beltrami::service::ServiceConfig {
        header_read_timeout_s: 1,
        debug_job_delay_ms: 2500,
        ..config()
    })
    .await;
    let mut slow = TcpStream::connect(server.address()).await.unwrap();
    slow.write_all(b"POST /v1/curvature HTTP/1.1\r\nHost: beltrami\r\n")
        .await
        .unwrap();
    // The head is never finished: the server must close the connection after its 1 s,
    // well before this test gives up.
    let (_, closed) = read_until_closed(&mut slow, Duration::from_secs(20)).await;
    assert!(
        closed,
        "a half-sent request head held the connection for 20 s"
    );

    // An idle kept-alive connection is closed the same way, and the server still serves.
    let mut idle = TcpStream::connect(server.address()).await.unwrap();
    idle.write_all(b"GET /healthz HTTP/1.1\r\nHost: beltrami\r\n\r\n")
        .await
        .unwrap();
    let (answer, closed) = read_until_closed(&mut idle, Duration::from_secs(20)).await;
    assert!(closed, "an idle kept-alive connection stayed open for 20 s");
    assert!(
        answer.starts_with(b"HTTP/1.1 200"),
        "{}",
        String::from_utf8_lossy(&answer)
    );
    assert_eq!(server.get("/healthz").await.status(), 200);
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_body_that_trickles_in_gets_a_408_problem() {
    let server = Server::start(beltrami::service::ServiceConfig {
        body_read_timeout_s: 1,
        ..config()
    })
    .await;
    for (path, content_type) in [
        ("/v1/curvature", "model/obj"),
        ("/v1/smooth", "model/obj"),
        ("/v1/fields/curvature", "application/json"),
    ] {
        let mut slow = TcpStream::connect(server.address()).await.unwrap();
        let head = format!(
            "POST {path} HTTP/1.1\r\nHost: beltrami\r\nContent-Type: {content_type}\r\n\
             Content-Length: 100000\r\n\r\nv 0 0 0\n"
        );
        slow.write_all(head.as_bytes()).await.unwrap();
        let (answer, closed) = read_until_closed(&mut slow, Duration::from_secs(20)).await;
        let text = String::from_utf8_lossy(&answer);
        assert!(closed, "{path}: the connection stayed open: {text}");
        assert!(text.starts_with("HTTP/1.1 408"), "{path}: {text}");
        assert!(
            text.to_ascii_lowercase()
                .contains("content-type: application/problem+json"),
            "{path}: {text}"
        );
        assert!(
            text.contains("\"type\":\"") && text.contains("request-timeout"),
            "{text}"
        );
        assert!(text.contains("\"limit_s\":1"), "{path}: {text}");
    }
    // A body sent at once is unaffected by the bound.
    let ok = server.post("/v1/curvature", Some("model/obj"), obj()).await;
    assert_eq!(ok.status(), 200);
    server.shutdown().await.unwrap();
}

/// An error answered before the body was read closes the connection and says so, so that a
/// client does not send its next request on a connection the server is about to close.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_error_before_the_body_is_read_says_connection_close() {
    let server = Server::start(beltrami::service::ServiceConfig {
        body_limit_bytes: 64 * 1024,
        ..config()
    })
    .await;
    for _ in 0..20 {
        let r = server
            .post("/v1/curvature", Some("model/obj"), vec![b'#'; 100 * 1024])
            .await;
        assert_eq!(r.status(), 413);
        assert_eq!(r.headers()["connection"], "close");
        let r = server
            .post("/v1/curvature?steps=x", Some("image/png"), obj())
            .await;
        assert!(r.status().is_client_error());
        assert_eq!(r.headers()["connection"], "close");
        // A success keeps the connection.
        let ok = server.post("/v1/curvature", Some("model/obj"), obj()).await;
        assert_eq!(ok.status(), 200);
        assert!(ok.headers().get("connection").is_none());
    }
    server.shutdown().await.unwrap();
}

//! The HTTP/1.1 accept loop: hyper connections with a header-read timeout.
//!
//! `axum::serve` gives its connections no timer, so a client that opens a connection and
//! sends a request head slowly (or not at all) holds it, and a socket, for ever (slowloris).
//! This loop serves the same router with hyper's HTTP/1 builder and a tokio timer, so that a
//! request head (and the wait for the next one on a kept-alive connection) must arrive within
//! `header_read_timeout`; hyper then closes the connection. Request bodies have their own bound
//! in the routes (`ServiceConfig::body_read_timeout_s`, answered 408).
//!
//! Shutdown follows `axum::serve`'s graceful shutdown: once `stop` resolves the listener is
//! closed, every connection finishes the request it is answering and closes, and the loop
//! returns when the last connection has.

use std::io;
use std::pin::pin;
use std::time::Duration;

use axum::Router;
use axum::extract::ConnectInfo;
use hyper::server::conn::http1;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use tokio::net::TcpListener;
use tokio::sync::watch;
use tower::ServiceExt as _;

/// Serves `app` on `listener` until `stop` resolves, then closes gracefully (module docs).
pub async fn serve(
    listener: TcpListener,
    app: Router,
    header_read_timeout: Duration,
    stop: impl Future<Output = ()>,
) -> io::Result<()> {
    // Every connection holds a receiver of `closing`: the loop sends on it to start their
    // graceful shutdown, and `Sender::closed` resolves once the last of them is gone.
    let (closing, closing_rx) = watch::channel(false);
    let mut stop = pin!(stop);
    loop {
        let accepted = tokio::select! {
            accepted = listener.accept() => accepted,
            () = &mut stop => break,
        };
        let (stream, peer) = match accepted {
            Ok(accepted) => accepted,
            Err(e) => {
                // Per-connection failures (reset before accept) are the client's; running out
                // of descriptors is transient: back off instead of spinning.
                if !is_connection_error(&e) {
                    tracing::warn!(error = %e, "accept failed; retrying in 1 s");
                    tokio::time::sleep(Duration::from_secs(1)).await;
                }
                continue;
            }
        };
        let _ = stream.set_nodelay(true);
        // The peer's address, for the per-client bound (`ConnectInfo`, as `axum::serve` gives).
        let service = TowerToHyperService::new(app.clone().map_request(
            move |mut request: hyper::Request<hyper::body::Incoming>| {
                request.extensions_mut().insert(ConnectInfo(peer));
                request
            },
        ));
        let mut closing_rx = closing_rx.clone();
        tokio::spawn(async move {
            let mut builder = http1::Builder::new();
            builder
                .timer(TokioTimer::new())
                .header_read_timeout(header_read_timeout);
            let mut connection = pin!(
                builder
                    .serve_connection(TokioIo::new(stream), service)
                    .with_upgrades()
            );
            let mut shutting_down = false;
            loop {
                tokio::select! {
                    result = connection.as_mut() => {
                        if let Err(e) = result {
                            tracing::debug!(error = %e, "connection closed with an error");
                        }
                        break;
                    }
                    _ = closing_rx.wait_for(|c| *c), if !shutting_down => {
                        shutting_down = true;
                        connection.as_mut().graceful_shutdown();
                    }
                }
            }
            // `closing_rx` drops here, which is what the loop's `closed()` waits for.
        });
    }
    drop(listener);
    drop(closing_rx);
    let _ = closing.send(true);
    closing.closed().await;
    Ok(())
}

/// Errors of one incoming connection, not of the listener.
fn is_connection_error(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::ConnectionRefused
            | io::ErrorKind::ConnectionAborted
            | io::ErrorKind::ConnectionReset
    )
}

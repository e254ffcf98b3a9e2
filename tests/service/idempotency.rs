//! `Idempotency-Key` on the job routes, with the in-memory and the durable store: the same
//! request gets the same job, another request with the key a 422, a duplicate while the first
//! is being accepted a 409; keys expire with their job and survive a restart on a durable
//! store (`--data-dir`, `--database-url`).

use std::time::Duration;

use beltrami::service::ServiceConfig;
use reqwest::StatusCode;
use tokio::io::AsyncWriteExt as _;

use super::support::*;

/// The stores the tests run against: a name, and where a durable one keeps its jobs.
fn stores() -> Vec<(&'static str, Option<Durable>)> {
    let durable = Durable::each("idempotency").into_iter();
    std::iter::once(("memory", None))
        .chain(durable.map(|(name, store)| (name, Some(store))))
        .collect()
}

/// `base` on `store`: with the durable store's directory or database, if it is one.
fn store_config(store: &Option<Durable>, base: ServiceConfig) -> ServiceConfig {
    match store {
        Some(store) => store.config(base),
        None => base,
    }
}

/// Runs `test` once per store of [`stores`] on a server started with `base` on that store,
/// then shuts the server down; `test` gets the store's name for its messages.
async fn on_each_store(base: ServiceConfig, test: impl AsyncFn(&'static str, &Server)) {
    for (name, store) in stores() {
        let s = Server::start(store_config(&store, base.clone())).await;
        test(name, &s).await;
        s.shutdown().await.unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_same_request_gets_the_same_job() {
    on_each_store(config(), async |name, s| {
        let first = post_curvature_keyed(s, "async-1", Some("respond-async"), obj()).await;
        assert_eq!(first.status(), StatusCode::ACCEPTED, "{name}");
        let again = post_curvature_keyed(s, "async-1", Some("respond-async"), obj()).await;
        assert_eq!(again.status(), StatusCode::ACCEPTED, "{name}");
        assert_eq!(location_of(&again), location_of(&first), "{name}");
        assert_eq!(
            again.headers()["preference-applied"],
            "respond-async",
            "{name}"
        );
        // A waiting duplicate of it gets the job's result.
        let waited = post_curvature_keyed(s, "async-1", None, obj()).await;
        assert_eq!(waited.status(), StatusCode::OK, "{name}");
        assert_eq!(
            waited.headers()["content-location"],
            format!("{}/result", location_of(&first)),
            "{name}"
        );
        // A synchronous request and its retry: the same answer.
        let sync = post_curvature_keyed(s, "sync-1", None, obj()).await;
        assert_eq!(sync.status(), StatusCode::OK, "{name}");
        let content_location = sync.headers()["content-location"].clone();
        let body = sync.bytes().await.unwrap();
        let retry = post_curvature_keyed(s, "sync-1", None, obj()).await;
        assert_eq!(retry.status(), StatusCode::OK, "{name}");
        assert_eq!(
            retry.headers()["content-location"],
            content_location,
            "{name}"
        );
        assert!(
            retry.bytes().await.unwrap() == body,
            "{name}: another answer"
        );
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_key_reused_for_another_request_is_422() {
    on_each_store(config(), async |name, s| {
        let r = post_curvature_keyed(s, "k", Some("respond-async"), obj()).await;
        assert_eq!(r.status(), StatusCode::ACCEPTED, "{name}");
        for (path, body) in [
            ("/v1/curvature", off()),
            ("/v1/curvature?quantities=mean_curvature", obj()),
            ("/v1/smooth", obj()),
        ] {
            let r = post_keyed(s, path, "k", Some("respond-async"), body).await;
            let p = expect_problem(r, 422, "idempotency-key-reused").await;
            assert_eq!(p["parameter"], "Idempotency-Key", "{name} {path}");
        }
        for bad in ["", &"x".repeat(256)] {
            let r = post_curvature_keyed(s, bad, None, obj()).await;
            let p = expect_problem(r, 400, "invalid-parameter").await;
            assert_eq!(p["parameter"], "Idempotency-Key", "{name}");
        }
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_duplicate_while_the_first_is_accepted_is_409() {
    on_each_store(config(), async |name, s| {
        let body = obj();
        // The first request's head and half its body, the rest held back.
        let mut first = tokio::net::TcpStream::connect(s.address()).await.unwrap();
        let head = format!(
            "POST /v1/curvature HTTP/1.1\r\nhost: x\r\ncontent-type: model/obj\r\n\
             idempotency-key: slow\r\nprefer: respond-async\r\ncontent-length: {}\r\n\
             connection: close\r\n\r\n",
            body.len()
        );
        first.write_all(head.as_bytes()).await.unwrap();
        first.write_all(&body[..body.len() / 2]).await.unwrap();
        first.flush().await.unwrap();
        // The server reads the head and claims the key at once; give it a moment.
        tokio::time::sleep(Duration::from_millis(300)).await;
        let r = post_curvature_keyed(s, "slow", Some("respond-async"), obj()).await;
        assert!(r.headers().contains_key("retry-after"), "{name}");
        expect_problem(r, 409, "idempotency-key-in-use").await;
        first.write_all(&body[body.len() / 2..]).await.unwrap();
        let mut answer = String::new();
        tokio::io::AsyncReadExt::read_to_string(&mut first, &mut answer)
            .await
            .unwrap();
        assert!(answer.starts_with("HTTP/1.1 202"), "{name}: {answer}");
        let location = answer
            .lines()
            .find_map(|l| l.strip_prefix("location: "))
            .unwrap()
            .to_string();
        let r = post_curvature_keyed(s, "slow", Some("respond-async"), obj()).await;
        assert_eq!(location_of(&r), location, "{name}");
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn keys_expire_with_their_job() {
    let retained_a_second = ServiceConfig {
        job_retention_s: 1,
        ..config()
    };
    on_each_store(retained_a_second, async |name, s| {
        let r = post_curvature_keyed(s, "k", Some("respond-async"), obj()).await;
        let first = location_of(&r);
        s.poll_until_finished(&first).await;
        tokio::time::sleep(Duration::from_millis(1600)).await;
        expect_problem(s.get(&first).await, 410, "job-expired").await;
        let r = post_curvature_keyed(s, "k", Some("respond-async"), off()).await;
        assert_eq!(r.status(), StatusCode::ACCEPTED, "{name}");
        assert_ne!(location_of(&r), first, "{name}");
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn keys_survive_a_restart_on_a_durable_store() {
    for (name, store) in Durable::each("idempotency-restart") {
        let store = Some(store);
        let s = Server::start(store_config(&store, config())).await;
        let r = post_curvature_keyed(&s, "k", Some("respond-async"), obj()).await;
        let location = location_of(&r);
        s.poll_until_finished(&location).await;
        s.shutdown().await.unwrap();
        let s = Server::start(store_config(&store, config())).await;
        let r = post_curvature_keyed(&s, "k", Some("respond-async"), obj()).await;
        assert_eq!(r.status(), StatusCode::ACCEPTED, "{name}");
        assert_eq!(location_of(&r), location, "{name}");
        let r = post_curvature_keyed(&s, "k", Some("respond-async"), off()).await;
        expect_problem(r, 422, "idempotency-key-reused").await;
        s.shutdown().await.unwrap();
    }
}

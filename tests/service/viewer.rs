//! The browser viewer's routes: `/viewer` and its files (embedded, with CSP, ETag, 304 and
//! gzip) and the root `/` (browsers to the viewer, API clients an index of the routes). The
//! page itself is tested in a real browser by `viewer/tests/` (`.ci/run` runs them).

use reqwest::StatusCode;
use reqwest::header::{CONTENT_TYPE, ETAG, LOCATION};

use super::support::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn viewer_files_are_embedded_with_csp_etag_and_gzip() {
    let s = Server::default().await;
    let (headers, html) = s
        .self_contained_page("/viewer", &["http://", "https://", "//cdn", "@import"])
        .await;
    let csp = headers["content-security-policy"].to_str().unwrap();
    assert!(csp.starts_with("default-src 'self'"), "{csp}");
    assert!(
        csp.contains("connect-src 'self'") && !csp.contains("unsafe"),
        "{csp}"
    );
    assert_eq!(headers["cache-control"], "no-cache");
    let etag = headers[ETAG].to_str().unwrap().to_owned();
    assert!(
        html.contains("src=\"/viewer/viewer.js\"") && html.contains("href=\"/viewer/viewer.css\"")
    );
    // Revalidation: the same tag is a 304 without a body.
    let again = s.get_with("/viewer", &[("if-none-match", &etag)]).await;
    assert_eq!(again.status(), StatusCode::NOT_MODIFIED);
    assert_eq!(again.headers()[ETAG], etag.as_str());
    assert!(again.bytes().await.unwrap().is_empty());
    let stale = s.get_with("/viewer", &[("if-none-match", "W/\"0\"")]).await;
    assert_eq!(stale.status(), StatusCode::OK);

    for (file, source, media_type) in [
        (
            "viewer.js",
            "dist/viewer.js",
            "text/javascript; charset=utf-8",
        ),
        ("viewer.css", "viewer.css", "text/css; charset=utf-8"),
    ] {
        let path = format!("/viewer/{file}");
        let plain = s.get(&path).await;
        assert_eq!(plain.status(), StatusCode::OK, "{file}");
        assert_eq!(plain.headers()[CONTENT_TYPE], media_type, "{file}");
        assert!(plain.headers().get(ETAG).is_some(), "{file}");
        let committed =
            std::fs::read(format!("{}/viewer/{source}", env!("CARGO_MANIFEST_DIR"))).unwrap();
        assert!(
            plain.bytes().await.unwrap() == committed,
            "{file}: the committed bundle"
        );
        let gzipped = s.get_with(&path, &[("accept-encoding", "gzip")]).await;
        assert_eq!(gzipped.headers()["content-encoding"], "gzip", "{file}");
        let compressed = gzipped.bytes().await.unwrap();
        assert!(compressed.len() < committed.len() / 2, "{file}");
    }
    expect_problem(s.get("/viewer/nope.js").await, 404, "not-found").await;
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn root_sends_browsers_to_the_viewer_and_api_clients_an_index() {
    let s = Server::default().await;
    let no_redirects = reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap();
    let browser = no_redirects
        .get(s.url("/"))
        .header(
            "accept",
            "text/html,application/xhtml+xml,application/xml;q=0.9,*/*;q=0.8",
        )
        .send()
        .await
        .unwrap();
    assert_eq!(browser.status(), StatusCode::SEE_OTHER);
    assert_eq!(browser.headers()[LOCATION], "/viewer");
    let slash = no_redirects.get(s.url("/viewer/")).send().await.unwrap();
    assert_eq!(slash.status(), StatusCode::PERMANENT_REDIRECT);
    assert_eq!(slash.headers()[LOCATION], "/viewer");

    for accept in [None, Some("*/*"), Some("application/json")] {
        let r = match accept {
            Some(a) => s.get_with("/", &[("accept", a)]).await,
            None => s.get("/").await,
        };
        let index = ok_json(r).await;
        assert_eq!(index["viewer"], "/viewer", "{accept:?}");
        assert_eq!(index["openapi"], "/openapi.json");
        let routes = index["routes"].as_array().unwrap();
        for (method, path) in [
            ("POST", "/v1/curvature"),
            ("GET", "/v1/jobs/{id}"),
            ("DELETE", "/v1/jobs/{id}"),
            ("GET", "/viewer"),
            ("GET", "/"),
        ] {
            assert!(
                routes.iter().any(|r| r["method"] == method
                    && r["path"] == path
                    && r["summary"].is_string()),
                "{method} {path} in {index}"
            );
        }
    }
    s.shutdown().await.unwrap();
}

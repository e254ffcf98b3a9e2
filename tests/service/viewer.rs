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
        html.contains("src=\"/viewer/src/main.js\"")
            && html.contains("href=\"/viewer/viewer.css\"")
    );
    // Revalidation: the same tag is a 304 without a body.
    let again = s.get_with("/viewer", &[("if-none-match", &etag)]).await;
    assert_eq!(again.status(), StatusCode::NOT_MODIFIED);
    assert_eq!(again.headers()[ETAG], etag.as_str());
    assert!(again.bytes().await.unwrap().is_empty());
    let stale = s.get_with("/viewer", &[("if-none-match", "W/\"0\"")]).await;
    assert_eq!(stale.status(), StatusCode::OK);

    // Every file is served as it is in viewer/ (the URL is its path there): each module of
    // src/, the three.js bundle and the style sheet.
    let viewer_dir = format!("{}/viewer", env!("CARGO_MANIFEST_DIR"));
    let mut modules: Vec<String> = std::fs::read_dir(format!("{viewer_dir}/src"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|name| name.ends_with(".js"))
        .collect();
    modules.sort();
    assert!(modules.len() >= 5, "{modules:?}");
    let mut files: Vec<(String, &str)> = modules
        .iter()
        .map(|m| (format!("src/{m}"), "text/javascript; charset=utf-8"))
        .collect();
    files.push(("vendor/three.js".into(), "text/javascript; charset=utf-8"));
    files.push(("viewer.css".into(), "text/css; charset=utf-8"));
    for (file, media_type) in files {
        let path = format!("/viewer/{file}");
        let plain = s.get(&path).await;
        assert_eq!(plain.status(), StatusCode::OK, "{file}");
        assert_eq!(plain.headers()[CONTENT_TYPE], media_type, "{file}");
        assert!(plain.headers().get(ETAG).is_some(), "{file}");
        let committed =
            std::fs::read(format!("{}/viewer/{file}", env!("CARGO_MANIFEST_DIR"))).unwrap();
        assert!(
            plain.bytes().await.unwrap() == committed,
            "{file}: the committed file"
        );
        let gzipped = s.get_with(&path, &[("accept-encoding", "gzip")]).await;
        assert_eq!(gzipped.headers()["content-encoding"], "gzip", "{file}");
        let compressed = gzipped.bytes().await.unwrap();
        assert!(compressed.len() < committed.len() / 2, "{file}");
    }
    // Every module the page imports is served: the relative imports of src/ resolve to files.
    for module in &modules {
        let source = std::fs::read_to_string(format!("{viewer_dir}/src/{module}")).unwrap();
        for import in source.lines().filter_map(|l| l.split("from '").nth(1)) {
            let relative = import.split('\'').next().unwrap();
            let url = match relative.strip_prefix("../") {
                Some(up) => format!("/viewer/{up}"),
                None => format!("/viewer/src/{}", relative.trim_start_matches("./")),
            };
            assert_eq!(
                s.get(&url).await.status(),
                StatusCode::OK,
                "{module} imports {url}"
            );
        }
    }
    expect_problem(s.get("/viewer/viewer.js").await, 404, "not-found").await;
    expect_problem(s.get("/viewer/nope.js").await, 404, "not-found").await;
    s.shutdown().await.unwrap();
}

/// The page's colour tables are the service's maps: each has 256 sRGB triples, and its ends and
/// middle are the colours a GLB plot bakes (checked against the documented ends of viridis and
/// cool-warm, and MeshLab's rainbow: red at the low end, blue at the high end).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_colour_tables_are_the_services_maps() {
    let s = Server::default().await;
    let r = s.get("/viewer/colormap_tables.js").await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()[CONTENT_TYPE], "text/javascript; charset=utf-8");
    let js = r.text().await.unwrap();
    assert!(js.contains("export const COLORMAP_TABLES = {"), "{js:.200}");
    let table = |name: &str| -> Vec<f64> {
        let line = js
            .lines()
            .find(|l| l.trim_start().starts_with(&format!("{name}: [")))
            .unwrap_or_else(|| panic!("no table {name}"));
        let inner = line.split('[').nth(1).unwrap().split(']').next().unwrap();
        inner.split(',').map(|v| v.parse().unwrap()).collect()
    };
    for name in ["viridis", "cividis", "cool_warm", "rainbow"] {
        assert_eq!(table(name).len(), 3 * 256, "{name}");
        assert!(
            table(name).iter().all(|c| (0.0..=1.0).contains(c)),
            "{name}"
        );
    }
    let close = |a: &[f64], b: [f64; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-3);
    let viridis = table("viridis");
    assert!(close(&viridis[..3], [0.267004, 0.004874, 0.329415]));
    assert!(close(&viridis[765..], [0.993248, 0.906157, 0.143936]));
    let rainbow = table("rainbow");
    assert!(close(&rainbow[..3], [1.0, 0.0, 0.0]) && close(&rainbow[765..], [0.0, 0.0, 1.0]));
    let cool_warm = table("cool_warm");
    assert!(
        close(&cool_warm[..3], [0.2298, 0.2987, 0.7537]),
        "{:?}",
        &cool_warm[..3]
    );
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

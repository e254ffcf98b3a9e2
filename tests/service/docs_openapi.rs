//! The served documentation: `/openapi.json` (equal to the committed document, and valid where
//! a derive once made it not) and the self-contained `/docs` page.

use std::time::Duration;

use reqwest::header::CONTENT_TYPE;
use serde_json::{Value, json};

use super::support::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_command_and_openapi_document() {
    let s = Server::default().await;
    let base = s.base.clone();
    tokio::task::spawn_blocking(move || {
        beltrami::service::health::check(&base, Duration::from_secs(5)).unwrap();
    })
    .await
    .unwrap();
    let served = s.get("/openapi.json").await;
    assert_eq!(served.headers()[CONTENT_TYPE], "application/json");
    let served = served.text().await.unwrap();
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/openapi/openapi.json");
    if std::env::var_os("BELTRAMI_UPDATE_OPENAPI").is_some() {
        std::fs::write(path, &served).unwrap();
    }
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    assert!(
        served == committed,
        "openapi/openapi.json differs from the served document; regenerate it with \
         BELTRAMI_UPDATE_OPENAPI=1 cargo test --release openapi"
    );
    let doc: Value = serde_json::from_str(&served).unwrap();
    assert!(doc["openapi"].as_str().unwrap().starts_with("3.1"));
    for path in [
        "/v1/curvature",
        "/v1/jobs/{id}",
        "/v1/jobs/{id}/result",
        "/healthz",
        "/readyz",
        "/metrics",
        "/openapi.json",
        "/docs",
        "/viewer",
        "/",
    ] {
        assert!(doc["paths"].get(path).is_some(), "{path}");
    }
    assert_parameter_defaults_fit_their_schemas(&doc);
    // Every kind a job reports (the POST routes' kinds) is listed.
    let kind = &doc["components"]["schemas"]["Job"]["properties"]["kind"];
    let kind = match kind.get("$ref").and_then(Value::as_str) {
        Some(r) => &doc["components"]["schemas"][r.rsplit('/').next().unwrap()],
        None => kind,
    };
    assert_eq!(
        kind["enum"],
        json!([
            "curvature",
            "smooth",
            "field-curvature",
            "field-smooth",
            "operators"
        ]),
        "{kind}"
    );
    // Every POST route that honours `Prefer` documents the `Preference-Applied` it sends.
    for path in [
        "/v1/curvature",
        "/v1/smooth",
        "/v1/fields/curvature",
        "/v1/fields/smooth",
        "/v1/operators",
    ] {
        let headers = &doc["paths"][path]["post"]["responses"]["202"]["headers"];
        assert!(headers.get("Preference-Applied").is_some(), "{path}");
    }
    s.shutdown().await.unwrap();
}

/// Every parameter schema is one plain schema (no `allOf`: a derived enum with a default came
/// out as `allOf: [enum, {type: object, default}]`, invalid OpenAPI), and a `default` has the
/// schema's type and is among its `enum` values.
fn assert_parameter_defaults_fit_their_schemas(doc: &Value) {
    for (path, item) in doc["paths"].as_object().unwrap() {
        for (method, operation) in item.as_object().unwrap() {
            for parameter in operation["parameters"].as_array().into_iter().flatten() {
                let name = format!("{method} {path} {}", parameter["name"]);
                let schema = &parameter["schema"];
                assert!(schema.get("allOf").is_none(), "{name}: {schema}");
                let Some(default) = schema.get("default") else {
                    continue;
                };
                let types: Vec<&str> = match &schema["type"] {
                    Value::String(t) => vec![t.as_str()],
                    Value::Array(ts) => ts.iter().filter_map(Value::as_str).collect(),
                    other => panic!("{name}: a default without a type: {other}"),
                };
                let fits = types.iter().any(|t| match *t {
                    "string" => default.is_string(),
                    "boolean" => default.is_boolean(),
                    "integer" => default.is_i64() || default.is_u64(),
                    "number" => default.is_number(),
                    _ => false,
                });
                assert!(fits, "{name}: default {default} is not a {types:?}");
                if let Some(values) = schema["enum"].as_array() {
                    assert!(
                        values.contains(default),
                        "{name}: {default} not in {values:?}"
                    );
                }
            }
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn docs_page_is_self_contained() {
    let s = Server::default().await;
    let external = [
        "http://",
        "https://",
        "//cdn",
        "<link",
        "<script src",
        "<img",
        "@import",
    ];
    let (headers, html) = s.self_contained_page("/docs", &external).await;
    let csp = headers["content-security-policy"].to_str().unwrap();
    assert!(csp.contains("default-src 'none'") && csp.contains("connect-src 'self'"));
    assert!(
        html.contains("fetch(\"/openapi.json\""),
        "renders the served document"
    );
    s.shutdown().await.unwrap();
}

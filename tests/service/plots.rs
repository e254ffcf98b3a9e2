//! The curvature plot over HTTP: its default range and map, `?colormap=`, `?color_range=`,
//! `?plot_material=`, and the legend in the GLB's `asset.extras.beltrami_plot` and the
//! `Beltrami-Plot-*` headers (also on `/v1/jobs/{id}/result`).

use beltrami::formats::gltf::Colormap;
use reqwest::StatusCode;
use reqwest::header::HeaderMap;
use serde_json::{Value, json};

use super::support::*;

const GLB: &str = "model/gltf-binary";

/// A GLB response's headers and bytes, asserting the 200.
async fn plot(s: &Server, query: &str, body: Vec<u8>, content_type: &str) -> (HeaderMap, Vec<u8>) {
    let r = s
        .post_accept(&format!("/v1/curvature?{query}"), content_type, GLB, body)
        .await;
    assert_eq!(r.status(), StatusCode::OK, "{query}");
    (r.headers().clone(), r.bytes().await.unwrap().to_vec())
}

/// The GLB's JSON chunk.
fn doc_of(glb: &[u8]) -> Value {
    let len = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
    serde_json::from_slice(&glb[20..20 + len]).unwrap()
}

/// `COLOR_0` of primitive 0 of `mesh`.
fn colors(glb: &[u8], mesh: usize) -> Vec<[f32; 4]> {
    let g = gltf::Gltf::from_slice(glb).unwrap();
    let p = g.meshes().nth(mesh).unwrap().primitives().next().unwrap();
    let a = p.get(&gltf::Semantic::Colors(0)).unwrap();
    let blob = g.blob.as_deref().unwrap();
    gltf::accessor::Iter::<[f32; 4]>::new(a, |_| Some(blob))
        .unwrap()
        .collect()
}

/// The legend's `Beltrami-Plot-Colormap`, `-Quantity` and `-Units` headers.
fn assert_legend_headers(h: &HeaderMap, colormap: &str, quantity: &str, units: &str) {
    for (name, expected) in [
        ("beltrami-plot-colormap", colormap),
        ("beltrami-plot-quantity", quantity),
        ("beltrami-plot-units", units),
    ] {
        assert_eq!(header(h, name), Some(expected), "{name}");
    }
}

fn header<'a>(h: &'a HeaderMap, name: &str) -> Option<&'a str> {
    h.get(name).map(|v| v.to_str().unwrap())
}

fn rgba(map: Colormap, t: f64) -> [f32; 4] {
    let [r, g, b] = map.linear(t);
    [r, g, b, 1.0]
}

/// Asserts every colour is `expected` to 1e-6 (the octahedron's vertices agree to rounding).
fn assert_all_close(colors: &[[f32; 4]], expected: [f32; 4]) {
    for c in colors {
        assert!(
            (0..4).all(|k| (c[k] - expected[k]).abs() < 1e-6),
            "{c:?} vs {expected:?}"
        );
    }
}

/// The `Beltrami-Plot-Range` header as numbers.
fn range_of(h: &HeaderMap) -> (f64, f64) {
    let (lo, hi) = header(h, "beltrami-plot-range")
        .unwrap()
        .split_once(',')
        .unwrap();
    (lo.parse().unwrap(), hi.parse().unwrap())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_default_plot_is_symmetric_diverging_and_unlit_with_its_legend() {
    let s = Server::default().await;
    let h =
        ok_json(s.post("/v1/curvature", Some("model/obj"), obj()).await).await["mean_curvature"][0]
            .as_f64()
            .unwrap();
    let (headers, glb) = plot(&s, "", obj(), "model/obj").await;
    let (lo, hi) = range_of(&headers);
    assert!(
        lo == -hi && (hi - h).abs() < 1e-12,
        "symmetric about 0 by H: {lo},{hi}"
    );
    assert_legend_headers(&headers, "cool_warm", "mean_curvature", "1/length");
    let doc = doc_of(&glb);
    assert_eq!(
        doc["asset"]["extras"]["beltrami_plot"],
        json!({"quantity": "mean_curvature", "units": "1/length", "colormap": "cool_warm",
               "range": [lo, hi], "attribute": "COLOR_0"})
    );
    assert!(
        doc["extensionsUsed"]
            .as_array()
            .unwrap()
            .contains(&json!("KHR_materials_unlit"))
    );
    let material = doc["meshes"][0]["primitives"][0]["material"]
        .as_u64()
        .unwrap();
    assert!(doc["materials"][material as usize]["extensions"]["KHR_materials_unlit"].is_object());
    // Every vertex of the octahedron has the same H > 0: the top of -H..H.
    assert_all_close(&colors(&glb, 0), rgba(Colormap::CoolWarm, 1.0));

    // A glTF with two meshes has one legend: the small octahedron's H tops the range, the
    // large one's (H / 2) sits at three quarters.
    let (headers, glb) = plot(&s, "", two_mesh_gltf(), "model/gltf+json").await;
    let (lo, hi) = range_of(&headers);
    assert!(lo == -hi && (hi - h).abs() < 1e-12, "{lo},{hi}");
    let doc = doc_of(&glb);
    assert_eq!(
        doc["asset"]["extras"]["beltrami_plot"]["range"],
        json!([lo, hi])
    );
    assert_all_close(&colors(&glb, 0), rgba(Colormap::CoolWarm, 1.0));
    assert_all_close(&colors(&glb, 1), rgba(Colormap::CoolWarm, 0.75));

    // An unsigned quantity: viridis over its own range (all equal: the middle colour).
    let (headers, glb) = plot(&s, "color_by=mixed_area", obj(), "model/obj").await;
    assert_eq!(header(&headers, "beltrami-plot-colormap"), Some("viridis"));
    assert_eq!(header(&headers, "beltrami-plot-units"), Some("length^2"));
    let (lo, hi) = range_of(&headers);
    assert!((hi - lo).abs() < 1e-12, "all areas equal: {lo},{hi}");
    let areas = colors(&glb, 0);
    assert!(areas.iter().all(|c| c[3] == 1.0));
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn colormap_range_and_material_override_and_a_reversed_range_reverses() {
    let s = Server::default().await;
    let q = "colormap=rainbow&color_range=0,2&plot_material=keep&color_by=gaussian_curvature";
    let (headers, forward_glb) = plot(&s, q, glb(), GLB).await;
    assert_legend_headers(&headers, "rainbow", "gaussian_curvature", "1/length^2");
    assert_eq!(header(&headers, "beltrami-plot-range"), Some("0,2"));
    let doc = doc_of(&forward_glb);
    assert!(
        doc.get("extensionsUsed").is_none(),
        "keep: no unlit material"
    );
    let forward = colors(&forward_glb, 0);
    let (headers, reversed) = plot(&s, &q.replace("0,2", "2,0"), glb(), GLB).await;
    assert_eq!(header(&headers, "beltrami-plot-range"), Some("2,0"));
    assert_eq!(
        doc_of(&reversed)["asset"]["extras"]["beltrami_plot"]["range"],
        json!([2.0, 0.0])
    );
    // K of the octahedron's vertices: (2 pi - 4 pi/3) / A; t and 1 - t.
    let k = ok_json(s.post("/v1/curvature", Some(GLB), glb()).await).await["gaussian_curvature"][0]
        .as_f64()
        .unwrap();
    assert_eq!(forward[0], rgba(Colormap::Rainbow, (k - 0.0) / (2.0 - 0.0)));
    assert_eq!(
        colors(&reversed, 0)[0],
        rgba(Colormap::Rainbow, (k - 2.0) / (0.0 - 2.0))
    );

    // variants (the default) on a glTF whose primitive has no material: nothing to map.
    let (_, glb_default) = plot(&s, "", gltf_data_uri(), "model/gltf+json").await;
    let doc = doc_of(&glb_default);
    assert!(doc.get("extensions").is_none(), "{}", doc["extensions"]);
    let (_, replaced) = plot(
        &s,
        "plot_material=replace",
        gltf_data_uri(),
        "model/gltf+json",
    )
    .await;
    assert_eq!(doc_of(&replaced)["materials"], doc["materials"]);

    // Bad values: a 400 naming the parameter and the valid names.
    for (q, parameter, names) in [
        (
            "colormap=jet",
            "colormap",
            "viridis, cividis, cool_warm or rainbow",
        ),
        (
            "plot_material=unlit",
            "plot_material",
            "variants, replace or keep",
        ),
        ("color_range=1,x", "color_range", "two finite numbers"),
    ] {
        let r = s
            .post(&format!("/v1/curvature?{q}"), Some("model/obj"), obj())
            .await;
        let body = expect_problem(r, 400, "invalid-parameter").await;
        assert_eq!(body["parameter"], parameter, "{q}");
        assert!(
            body["detail"].as_str().unwrap().contains(names),
            "{q}: {body}"
        );
    }
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_legend_headers_come_with_a_jobs_result_and_cors_exposes_them() {
    let s = Server::default().await;
    let location = s
        .submit_async("/v1/curvature?colormap=cividis", Some("model/obj"), obj())
        .await;
    s.poll_until_finished(&location).await;
    let r = s.result(&location, Some(GLB)).await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(
        header(r.headers(), "beltrami-plot-colormap"),
        Some("cividis")
    );
    assert!(r.headers().contains_key("beltrami-plot-range"));
    let r = s.result(&location, Some("application/json")).await;
    assert!(
        !r.headers().contains_key("beltrami-plot-colormap"),
        "GLB only"
    );

    let r = s
        .post_with(
            "/v1/curvature",
            &[
                ("origin", "http://example.org"),
                ("accept", GLB),
                ("content-type", "model/obj"),
            ],
            obj(),
        )
        .await;
    let exposed = header(r.headers(), "access-control-expose-headers")
        .unwrap()
        .to_string();
    for name in [
        "beltrami-plot-colormap",
        "beltrami-plot-range",
        "beltrami-plot-quantity",
        "beltrami-plot-units",
    ] {
        assert!(exposed.contains(name), "{exposed}");
    }
    s.shutdown().await.unwrap();
}

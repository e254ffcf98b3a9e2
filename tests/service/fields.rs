//! `POST /v1/fields/smooth` and `POST /v1/fields/curvature` through the real server: PNG and
//! `.npy` round trips (same size, channels, bit depth, shape, dtype), a JSON complex in R^5,
//! and the problems for unusable uploads.

use beltrami::formats::FieldLimits;
use beltrami::formats::npy::{Dtype, Layout, read_npy, write_npy};
use beltrami::formats::png::{PngLayout, read_png, write_png};
use beltrami::service::ServiceConfig;
use reqwest::StatusCode;
use reqwest::header::CONTENT_TYPE;
use serde_json::{Value, json};

use super::support::*;

// The `png` crate used directly, as the library's PNG unit tests use it.
#[path = "../../src/formats/png/oracle.rs"]
mod png_oracle;

/// A deterministic pseudo-random number in [-1, 1).
fn noise(i: usize, seed: u64) -> f64 {
    let mut x = (i as u64)
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(seed);
    x ^= x >> 33;
    x = x.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    x ^= x >> 33;
    (x >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// A smooth `h x w x c` field (range about `[0.2, 0.8] * max`) and a noisy copy.
fn clean_and_noisy(h: usize, w: usize, c: usize, max: f64, sigma: f64) -> (Vec<f64>, Vec<f64>) {
    let mut clean = Vec::with_capacity(h * w * c);
    for y in 0..h {
        for x in 0..w {
            for k in 0..c {
                let (u, v) = (x as f64 / w as f64, y as f64 / h as f64);
                let s = 0.5 + 0.3 * (3.0 * u + k as f64).sin() * (2.0 * v).cos();
                clean.push(s * max);
            }
        }
    }
    let noisy = clean
        .iter()
        .enumerate()
        .map(|(i, &v)| (v + sigma * max * noise(i, 7)).clamp(0.0, max).round())
        .collect();
    (clean, noisy)
}

fn rms(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
}

async fn smooth(s: &Server, query: &str, content_type: &str, body: Vec<u8>) -> Vec<u8> {
    let r = s
        .post(
            &format!("/v1/fields/smooth{query}"),
            Some(content_type),
            body,
        )
        .await;
    assert_eq!(r.status(), StatusCode::OK, "{:?}", r.headers());
    assert_eq!(r.headers()[CONTENT_TYPE], content_type);
    r.bytes().await.unwrap().to_vec()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn png_8_bit_rgb_and_16_bit_grey_keep_their_layout_and_lose_noise() {
    let s = Server::default().await;
    for (channels, depth, method) in [(3, 8u8, "isotropic"), (1, 16, "anisotropic")] {
        let layout = PngLayout::new(24, 32, channels, depth);
        let max = layout.max_value();
        let (clean, noisy) = clean_and_noisy(24, 32, channels, max, 0.08);
        let png = write_png(&layout, &noisy).unwrap();
        let out = smooth(&s, &format!("?method={method}"), "image/png", png).await;
        let back = read_png(&out, &FieldLimits::default()).unwrap();
        assert_eq!(back.layout, layout, "{method}");
        let (before, after) = (rms(&noisy, &clean), rms(&back.values, &clean));
        assert!(
            after < 0.7 * before,
            "{method}: rms error {before} -> {after}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn npy_images_and_volumes_keep_shape_and_dtype() {
    let s = Server::default().await;
    // (H, W, C) float32; (D, H, W) float32: a last axis of 9 > 4 is spatial under the default
    // layout rule.
    for (shape, (h, w, c), query) in [
        ([16, 20, 2], (16, 20, 2), "?steps=3"),
        ([6, 8, 9], (6 * 8, 9, 1), ""),
    ] {
        let (clean, noisy) = clean_and_noisy(h, w, c, 1.0, 0.1);
        let npy = write_npy(&shape, Dtype::F4, false, &noisy).unwrap();
        let out = smooth(&s, query, "application/x-npy", npy).await;
        let back = read_npy(&out, Layout::Auto, &FieldLimits::default()).unwrap();
        assert_eq!(
            (back.shape.as_slice(), back.dtype),
            (shape.as_slice(), Dtype::F4)
        );
        assert!(rms(&back.values, &clean) < rms(&noisy, &clean));
    }
    // `layout=dhw` reads a short last axis as spatial too; big-endian int16 comes back so.
    let values: Vec<f64> = (0..4 * 5 * 3)
        .map(|i| (100.0 * noise(i, 3)).round())
        .collect();
    let npy = write_npy(&[4, 5, 3], Dtype::I2, true, &values).unwrap();
    let out = smooth(&s, "?layout=dhw", "application/x-npy", npy).await;
    let back = read_npy(&out, Layout::Auto, &FieldLimits::default()).unwrap();
    assert_eq!(back.shape, [4, 5, 3]);
    assert_eq!((back.dtype, back.big_endian), (Dtype::I2, true));
}

/// A closed complex in R^5: the octahedron's sphere with two extra coordinates.
fn octahedron_r5() -> Vec<u8> {
    octa_complex(|p| vec![p[0], p[1], p[2], 0.5 * p[0], -0.25 * p[2]])
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn json_complex_in_r5_curvature_and_smoothing() {
    let s = Server::default().await;
    let r = s
        .post(
            "/v1/fields/curvature",
            Some("application/json"),
            octahedron_r5(),
        )
        .await;
    let body = ok_json(r).await;
    assert_eq!(body["dimension"], 5);
    assert_eq!(body["manifold_dimension"], 2);
    assert_eq!(body["vertex_count"], 6);
    assert_eq!(body["cell_count"], 8);
    let normals = body["mean_curvature_normal"].as_array().unwrap();
    assert_eq!(normals.len(), 6);
    assert_eq!(normals[0].as_array().unwrap().len(), 5);
    // Gauss-Bonnet: the angle defects of a closed sphere sum to 4 pi.
    let defects: f64 = json_f64s(&body["angle_defect"]).iter().sum();
    assert!(
        (defects - 4.0 * std::f64::consts::PI).abs() < 1e-9,
        "{defects}"
    );
    for k in body["mean_curvature_norm"].as_array().unwrap() {
        assert!(k.as_f64().unwrap() > 0.0);
    }
    assert_eq!(body["vertex_status"][0], "ok");
    // Smoothing the same complex: JSON back with 5 coordinates per vertex, cells unchanged.
    let out = smooth(&s, "?steps=1", "application/json", octahedron_r5()).await;
    let back: Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(back["faces"], json!(OCTA_F));
    let vertices = back["vertices"].as_array().unwrap();
    assert_eq!(vertices.len(), 6);
    assert_eq!(vertices[0].as_array().unwrap().len(), 5);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn grid_curvature_as_json_and_npz() {
    let s = Server::default().await;
    let (_, noisy) = clean_and_noisy(8, 10, 1, 255.0, 0.05);
    let layout = PngLayout::new(8, 10, 1, 8);
    let png = write_png(&layout, &noisy).unwrap();
    let r = s
        .post("/v1/fields/curvature", Some("image/png"), png.clone())
        .await;
    assert_eq!(r.status(), StatusCode::OK);
    let body = json_of(r).await;
    assert_eq!(body["dimension"], 3);
    assert_eq!(body["vertex_count"], 80);
    assert_eq!(body["grid"]["shape"], json!([8, 10]));
    assert_eq!(body["vertex_status"][0], "boundary");
    assert!(body["mean_curvature_norm"][0].is_null());
    assert!(body["mean_curvature_norm"][11].is_number());
    let r = s
        .post_accept(
            "/v1/fields/curvature",
            "image/png",
            "application/x-npz",
            png,
        )
        .await;
    let entries = ok_npz(r, "png").await;
    let k = npyz::NpyFile::new(&entries["mean_curvature_norm.npy"][..]).unwrap();
    assert_eq!(k.shape(), &[8, 10]);
    let normal = npyz::NpyFile::new(&entries["mean_curvature_normal.npy"][..]).unwrap();
    assert_eq!(normal.shape(), &[8, 10, 3]);
    assert!(entries.contains_key("vertex_flags.npy"));
}

/// The header of a C-order `.npy` of `descr` (`"<f8"`) and `shape`, written by `npyz` itself;
/// the caller appends the data (or not).
fn npy_header(descr: &str, shape: &[u64]) -> Vec<u8> {
    use npyz::WriterBuilder;
    let mut out = Vec::new();
    npyz::WriteOptions::new_header_only()
        .dtype(npyz::DType::new_scalar(descr.parse().unwrap()))
        .shape(shape)
        .writer(&mut out)
        .write_header_only()
        .unwrap();
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unusable_fields_are_problems_naming_the_culprit() {
    let s = Server::default().await;
    let layout = PngLayout::new(8, 8, 3, 8);
    let png = write_png(&layout, &vec![100.0; 192]).unwrap();
    for path in ["/v1/fields/smooth", "/v1/fields/curvature"] {
        // Truncated PNG.
        let r = s
            .post(path, Some("image/png"), png[..png.len() - 20].to_vec())
            .await;
        let p = expect_problem(r, 400, "invalid-field").await;
        assert_eq!(p["format"], "png");
        assert!(p["detail"].as_str().unwrap().contains("truncated"), "{p}");
        // A 45-byte PNG whose header claims 100000 x 100000 pixels: refused from the header.
        let mut bomb = png[..45].to_vec();
        bomb[16..20].copy_from_slice(&100_000u32.to_be_bytes());
        bomb[20..24].copy_from_slice(&100_000u32.to_be_bytes());
        let p = expect_problem(
            s.post(path, Some("image/png"), bomb).await,
            413,
            "limit-exceeded",
        )
        .await;
        assert_eq!(p["limit"], ServiceConfig::default().max_field_samples);
        assert_eq!(p["limit_name"], "max_field_samples");
        assert_eq!(p["count"], 10_000_000_000u64);
        assert_eq!(p["shape"], json!([100_000, 100_000]));
        // Not a PNG at all.
        let r = s.post(path, Some("image/png"), b"GIF89a".to_vec()).await;
        expect_problem(r, 400, "invalid-field").await;
        // NaN in a .npy: the element's flat index.
        let mut nan = npy_header("<f4", &[2, 3]);
        for v in [0.0f32, 1.0, 2.0, 3.0, f32::NAN, 5.0] {
            nan.extend_from_slice(&v.to_le_bytes());
        }
        let r = s.post(path, Some("application/x-npy"), nan).await;
        let p = expect_problem(r, 422, "non-finite-value").await;
        assert_eq!(p["index"], 4);
        // Bad dtype.
        let mut complex = npy_header("<c8", &[2, 2]);
        complex.extend_from_slice(&[0; 32]);
        let r = s.post(path, Some("application/x-npy"), complex).await;
        let p = expect_problem(r, 422, "unsupported-dtype").await;
        assert!(p["dtype"].as_str().unwrap().contains("c8"), "{p}");
        // Bad rank.
        let mut rank5 = npy_header("<f8", &[2, 2, 2, 2, 2]);
        rank5.extend_from_slice(&[0; 256]);
        let r = s.post(path, Some("application/x-npy"), rank5).await;
        let p = expect_problem(r, 422, "unsupported-shape").await;
        assert_eq!(p["shape"], json!([2, 2, 2, 2, 2]));
        // A huge claimed shape: refused before reading the (missing) data.
        let huge = npy_header("<f8", &[100000, 100000]);
        let r = s.post(path, Some("application/x-npy"), huge).await;
        expect_problem(r, 413, "limit-exceeded").await;
        // Wrong content type.
        let r = s.post(path, Some("model/obj"), png.clone()).await;
        let p = expect_problem(r, 415, "unsupported-media-type").await;
        assert_eq!(
            p["supported"],
            json!(["image/png", "application/x-npy", "application/json"])
        );
        // Bad parameter.
        let bad_layout = format!("{path}?layout=xyz");
        let r = s.post(&bad_layout, Some("image/png"), png.clone()).await;
        let p = expect_problem(r, 400, "invalid-parameter").await;
        assert_eq!(p["parameter"], "layout");
    }
    let bad_method = "/v1/fields/smooth?method=sideways";
    let r = s.post(bad_method, Some("image/png"), png.clone()).await;
    let p = expect_problem(r, 400, "invalid-parameter").await;
    assert_eq!(p["parameter"], "method");
    // Smoothing a PNG offers PNG only.
    let r = s
        .post_accept("/v1/fields/smooth", "image/png", "application/json", png)
        .await;
    expect_problem(r, 406, "not-acceptable").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn field_jobs_answer_202_and_serve_the_result() {
    let s = Server::default().await;
    let (_, noisy) = clean_and_noisy(12, 12, 1, 1.0, 0.1);
    let npy = write_npy(&[12, 12], Dtype::F8, false, &noisy).unwrap();
    let location = s
        .submit_async("/v1/fields/smooth", Some("application/x-npy"), npy)
        .await;
    let job = s.poll_until_finished(&location).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let r = s.result(&location, None).await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()[CONTENT_TYPE], "application/x-npy");
    let back = read_npy(
        &r.bytes().await.unwrap(),
        Layout::Auto,
        &FieldLimits::default(),
    )
    .unwrap();
    assert_eq!(back.shape, [12, 12]);
}

/// Fields have their own limits (`--max-field-samples`, `--max-field-values`), checked from the
/// header and named in the problem; the mesh limits do not apply to them.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn field_limits_count_samples_and_values_and_name_the_limit() {
    let s = Server::start(ServiceConfig {
        max_vertices: 10,
        max_faces: 10,
        max_field_samples: 100,
        max_field_values: 250,
        ..config()
    })
    .await;
    let png = |h, w, c| write_png(&PngLayout::new(h, w, c, 8), &vec![9.0; h * w * c]).unwrap();
    let npy = |shape: &[usize]| {
        let n = shape.iter().product();
        write_npy(shape, Dtype::F4, false, &vec![0.5; n]).unwrap()
    };
    // Within both: 10 x 10 grey (100 samples), 8 x 8 RGB (192 values), far over max_vertices.
    smooth(&s, "?steps=1", "image/png", png(10, 10, 1)).await;
    smooth(&s, "?steps=1", "image/png", png(8, 8, 3)).await;
    smooth(&s, "?steps=1", "application/x-npy", npy(&[4, 5, 5])).await;
    // (body, media type, limit named, count, shape, channels)
    type Case<'a> = (Vec<u8>, &'a str, &'a str, u64, Value, u64);
    let cases: [Case; 4] = [
        (
            png(11, 10, 1),
            "image/png",
            "max_field_samples",
            110,
            json!([11, 10]),
            1,
        ),
        (
            png(10, 10, 3),
            "image/png",
            "max_field_values",
            300,
            json!([10, 10]),
            3,
        ),
        (
            npy(&[10, 10, 3]),
            "application/x-npy",
            "max_field_values",
            300,
            json!([10, 10]),
            3,
        ),
        (
            npy(&[5, 5, 5]),
            "application/x-npy",
            "max_field_samples",
            125,
            json!([5, 5, 5]),
            1,
        ),
    ];
    for (body, media, name, count, shape, channels) in cases {
        for path in ["/v1/fields/smooth", "/v1/fields/curvature"] {
            let p = expect_problem(
                s.post(path, Some(media), body.clone()).await,
                413,
                "limit-exceeded",
            )
            .await;
            assert_eq!(p["limit_name"], name, "{p}");
            assert_eq!(
                p["limit"],
                if name == "max_field_samples" {
                    100
                } else {
                    250
                }
            );
            assert_eq!(p["count"], count, "{p}");
            assert_eq!(p["shape"], shape, "{p}");
            assert_eq!(p["channels"], channels, "{p}");
            let detail = p["detail"].as_str().unwrap();
            assert!(
                detail.contains(name) && detail.contains(&count.to_string()),
                "{detail}"
            );
        }
    }
}

/// A `w x h` PNG straight from the `png` crate, with noisy raw samples.
fn raw_png(
    (w, h): (u32, u32),
    color: png::ColorType,
    depth: png::BitDepth,
    palette: Option<Vec<u8>>,
    trns: Option<Vec<u8>>,
) -> Vec<u8> {
    let samples = match color {
        png::ColorType::Grayscale | png::ColorType::Indexed => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
    };
    let bits = depth as usize;
    let row_bytes = (w as usize * samples * bits).div_ceil(8);
    let entries = palette.as_ref().map_or(usize::MAX, |p| p.len() / 3);
    let data: Vec<u8> = (0..h as usize * row_bytes)
        .map(|i| {
            let byte = (noise(i, 5) * 128.0 + 128.0) as u8;
            if bits == 8 && entries != usize::MAX {
                byte % entries as u8
            } else {
                byte
            }
        })
        .collect();
    png_oracle::encode((w, h), color, depth, palette, trns, &data)
}

/// PNG in, PNG out in the same colour type and bit depth, the `tRNS` chunk as it came; a
/// palette comes back as RGB (RGBA with `tRNS`), as the README says.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn smoothed_pngs_keep_colour_type_bit_depth_and_trns() {
    use png::{BitDepth as B, ColorType as C};
    let s = Server::default().await;
    // 16 colours: any 4-bit index is in the palette.
    let palette: Vec<u8> = (0..16u8)
        .flat_map(|i| [i * 16, 255 - i * 16, i * 7])
        .collect();
    // Colour type, bit depth, palette and `tRNS` in; out in the same colour type and bit depth,
    // but for a palette image: 8-bit RGB, or RGBA with `tRNS`.
    let cases = [
        (C::Grayscale, B::One, None, None),
        (C::Grayscale, B::Two, None, None),
        (C::Grayscale, B::Four, None, None),
        (C::Grayscale, B::Eight, None, None),
        (C::Grayscale, B::Sixteen, None, None),
        (C::Grayscale, B::Four, None, Some(vec![0, 3])),
        (C::GrayscaleAlpha, B::Eight, None, None),
        (C::GrayscaleAlpha, B::Sixteen, None, None),
        (C::Rgb, B::Eight, None, None),
        (C::Rgb, B::Sixteen, None, None),
        (C::Rgba, B::Eight, None, None),
        (C::Rgb, B::Eight, None, Some(vec![0, 10, 0, 20, 0, 30])),
        (C::Rgb, B::Sixteen, None, Some(vec![1, 0, 2, 0, 3, 0])),
        (C::Indexed, B::Four, Some(palette.clone()), None),
        (
            C::Indexed,
            B::Eight,
            Some(palette.clone()),
            Some(vec![0, 128, 255]),
        ),
    ];
    for (color, depth, palette, trns) in cases {
        let expected = match (color, &trns) {
            (C::Indexed, None) => (C::Rgb, B::Eight),
            (C::Indexed, Some(_)) => (C::Rgba, B::Eight),
            _ => (color, depth),
        };
        let input = raw_png((13, 9), color, depth, palette, trns.clone());
        for method in ["isotropic", "anisotropic"] {
            let out = smooth(
                &s,
                &format!("?method={method}&steps=2"),
                "image/png",
                input.clone(),
            )
            .await;
            let (c, d, t) = png_oracle::header(&out);
            assert_eq!((c, d), expected, "{color:?} {depth:?} {method}");
            if color == C::Indexed {
                assert_eq!(t, None, "{color:?}: the palette's alphas are a channel");
            } else {
                assert_eq!(trns.is_some(), t.is_some(), "{color:?} {depth:?}");
                assert_eq!(
                    t,
                    png_oracle::header(&input).2,
                    "{color:?} {depth:?}: tRNS as it came"
                );
            }
            let back = read_png(&out, &FieldLimits::default()).unwrap();
            assert_eq!((back.layout.height, back.layout.width), (9, 13));
        }
    }
}

/// A palette PNG (colour type 3, 4 x 4) without its PLTE chunk.
const PNG_WITHOUT_PLTE: &str = "89504e470d0a1a0a0000000d49484452000000040000000408030000009e2f6e4c0000000b49444154789c6360c00400001400017dfe1eee0000000049454e44ae426082";

fn hex(text: &str) -> Vec<u8> {
    (0..text.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&text[i..i + 2], 16).unwrap())
        .collect()
}

/// A palette image without PLTE, or with indices past its palette, is a 400 naming the
/// palette on both field routes (the first was an index out of bounds, a 500).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn palette_pngs_without_their_palette_are_problems() {
    let s = Server::default().await;
    // Two palette entries; the image uses indices 0, 1, 3, 1.
    let mut beyond = Vec::new();
    let mut e = png::Encoder::new(&mut beyond, 4, 1);
    e.set_color(png::ColorType::Indexed);
    e.set_depth(png::BitDepth::Eight);
    e.set_palette(vec![1, 2, 3, 4, 5, 6]);
    let mut writer = e.write_header().unwrap();
    writer.write_image_data(&[0, 1, 3, 1]).unwrap();
    writer.finish().unwrap();
    for route in ["/v1/fields/curvature", "/v1/fields/smooth"] {
        for (body, needle) in [
            (hex(PNG_WITHOUT_PLTE), "PLTE"),
            (beyond.clone(), "palette index 3 of a 2-entry palette"),
        ] {
            let r = s.post(route, Some("image/png"), body).await;
            let body = expect_problem(r, 400, "invalid-field").await;
            assert_eq!(body["format"], "png");
            let detail = body["detail"].as_str().unwrap();
            assert!(detail.contains(needle), "{route}: {detail}");
        }
    }
    s.shutdown().await.unwrap();
}

use serde_json::json;

use super::*;
use crate::formats::ReadLimits;
use crate::formats::gltf::builder::*;
use crate::formats::gltf::colormap::*;
use crate::formats::gltf::minimal::*;
use crate::formats::gltf::test_docs::{
    DocBuilder, SQUARE, assert_scene_kept, color_by_axis, decorated_square_doc, keep, no_resources,
    square_doc,
};
use crate::formats::gltf::{GltfMesh, read_gltf};
use crate::formats::quantities::Quantity;

fn read(bytes: &[u8], resources: &dyn Fn(&str) -> Option<Vec<u8>>) -> GltfMeshes {
    read_gltf(bytes, resources, &ReadLimits::default()).unwrap()
}

fn scalar(name: &str, values: &[f32]) -> VertexAttribute {
    VertexAttribute {
        name: name.into(),
        components: 1,
        values: values.to_vec(),
    }
}

/// The JSON document of a GLB.
fn json_of(glb: &[u8]) -> Value {
    let c = split_container(glb).unwrap();
    assert_eq!(c.format, MeshFormat::Glb);
    serde_json::from_slice(c.json).unwrap()
}

/// The accessor's elements, read by the gltf crate.
fn values<T: gltf::accessor::Item>(g: &gltf::Gltf, accessor: u64) -> Vec<T> {
    let a = g.accessors().nth(accessor as usize).unwrap();
    let blob = g.blob.as_deref().unwrap();
    gltf::accessor::Iter::<T>::new(a, |_| Some(blob))
        .unwrap()
        .collect()
}

fn attribute_of(doc: &Value, mesh: usize, primitive: usize, name: &str) -> Option<u64> {
    doc["meshes"][mesh]["primitives"][primitive]["attributes"][name].as_u64()
}

/// Writes `glb` to `$BELTRAMI_GLTF_OUT_DIR/<name>.glb` when that is set (for checking the
/// outputs with the Khronos validator).
fn save(name: &str, glb: &[u8]) {
    if let Some(dir) = std::env::var_os("BELTRAMI_GLTF_OUT_DIR") {
        let dir = std::path::PathBuf::from(dir);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(format!("{name}.glb")), glb).unwrap();
    }
}

#[test]
fn viridis_ends_and_linear_conversion() {
    assert_eq!(colormap_viridis_srgb(0.0), VIRIDIS[0]);
    assert_eq!(colormap_viridis_srgb(1.0), VIRIDIS[255]);
    assert_eq!(colormap_viridis_srgb(-3.0), VIRIDIS[0]);
    assert_eq!(colormap_viridis_srgb(f64::NAN), colormap_viridis_srgb(0.5));
    let mid = colormap_viridis_srgb(0.5);
    let expected = [0, 1, 2].map(|k| (VIRIDIS[127][k] + VIRIDIS[128][k]) / 2.0);
    for k in 0..3 {
        assert!((mid[k] - expected[k]).abs() < 1e-6);
    }
    // Dark purple end: sRGB 0.267 -> linear 0.058; the yellow end stays bright.
    let lin = colormap_viridis(0.0);
    assert!((lin[0] - 0.058_1).abs() < 1e-3, "{lin:?}");
    assert!(colormap_viridis(1.0)[0] > 0.98);
    assert!((srgb_to_linear(0.5) - UNDEFINED_GREY[0]).abs() < 1e-6);
    // Perceptual ordering: luminance increases monotonically along viridis.
    let luminance = |c: [f32; 3]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
    let l: Vec<f32> = (0..=100)
        .map(|i| luminance(colormap_viridis(i as f64 / 100.0)))
        .collect();
    assert!(l.windows(2).all(|w| w[1] > w[0]));
}

#[test]
fn color_range_is_the_2nd_to_98th_percentile() {
    let v: Vec<f64> = (1..=100)
        .map(f64::from)
        .chain([f64::NAN, f64::INFINITY])
        .collect();
    let (lo, hi) = color_range(&v).unwrap();
    assert!(
        (lo - 2.98).abs() < 1e-12 && (hi - 98.02).abs() < 1e-12,
        "{lo} {hi}"
    );
    assert_eq!(color_range(&[f64::NAN]), None);
    assert_eq!(color_range(&[5.0]), Some((5.0, 5.0)));

    let c = vertex_colors(
        &ColorBy {
            values: vec![0.0, 10.0, 5.0, f64::NAN, 99.0],
            range: Some((0.0, 10.0)),
        },
        Colormap::Viridis,
    );
    let rgb = |t: f64| {
        let [r, g, b] = colormap_viridis(t);
        [r, g, b, 1.0]
    };
    let grey = [UNDEFINED_GREY[0], UNDEFINED_GREY[1], UNDEFINED_GREY[2], 1.0];
    assert_eq!(c, vec![rgb(0.0), rgb(1.0), rgb(0.5), grey, rgb(1.0)]);
    let flat = vertex_colors(
        &ColorBy {
            values: vec![3.0, 3.0, f64::NAN],
            range: None,
        },
        Colormap::Viridis,
    );
    assert_eq!(flat[0], rgb(0.5));
    assert_eq!(flat[2][..3], UNDEFINED_GREY);
    // A reversed range reverses the map.
    let reversed = vertex_colors(
        &ColorBy {
            values: vec![0.0],
            range: Some((10.0, 0.0)),
        },
        Colormap::Viridis,
    );
    assert_eq!(reversed[0], rgb(1.0));
}

#[test]
fn augmented_glb_keeps_the_document_and_adds_attributes() {
    let b = decorated_square_doc();
    let input = b.glb();
    let meshes = read(&input, &no_resources);
    let attrs = vec![vec![
        scalar("_MEAN_CURVATURE", &[0.5, f32::NAN, 1.5, 2.0]),
        VertexAttribute {
            name: "DIRECTION".into(),
            components: 3,
            values: (0..12).map(|i| i as f32).collect(),
        },
    ]];
    let color = [ColorBy {
        values: vec![0.0, 1.0, f64::NAN, 2.0],
        range: Some((0.0, 2.0)),
    }];
    let out = augment_gltf(
        &input,
        &no_resources,
        &meshes,
        &attrs,
        Some(&color),
        &keep(),
    )
    .unwrap();
    save("unit-square-augmented", &out);

    // The gltf crate reads it with full validation.
    let g = gltf::Gltf::from_slice(&out).unwrap();
    let doc = json_of(&out);
    let before = assert_scene_kept(&input, &doc);
    assert_eq!(
        doc["accessors"][0], before["accessors"][0],
        "POSITION accessor unchanged"
    );
    assert_eq!(doc["meshes"][0]["primitives"][0]["material"], json!(0));
    assert_eq!(doc["buffers"].as_array().unwrap().len(), 1);
    assert!(doc["buffers"][0].get("uri").is_none());

    let mc = attribute_of(&doc, 0, 0, "_MEAN_CURVATURE").unwrap();
    assert_eq!(
        values::<f32>(&g, mc),
        vec![0.5, 0.0, 1.5, 2.0],
        "NaN written as 0"
    );
    let valid = attribute_of(&doc, 0, 0, "_MEAN_CURVATURE_VALID").unwrap();
    assert_eq!(values::<u8>(&g, valid), vec![1, 0, 1, 1]);
    assert_eq!(
        doc["bufferViews"][doc["accessors"][valid as usize]["bufferView"]
            .as_u64()
            .unwrap() as usize]["byteStride"],
        json!(4)
    );
    let dir = attribute_of(&doc, 0, 0, "_DIRECTION").unwrap();
    assert_eq!(values::<[f32; 3]>(&g, dir)[3], [9.0, 10.0, 11.0]);
    assert!(attribute_of(&doc, 0, 0, "_DIRECTION_VALID").is_none());
    let c0 = attribute_of(&doc, 0, 0, "COLOR_0").unwrap();
    let colors = values::<[f32; 4]>(&g, c0);
    assert_eq!(colors, vertex_colors(&color[0], Colormap::Viridis));
    assert_eq!(colors[2][..3], UNDEFINED_GREY);

    // Read back: POSITION and triangles as before.
    let again = read(&out, &no_resources);
    assert_eq!(again, meshes);
    // Every new accessor is 4-byte aligned in the buffer.
    for a in doc["accessors"].as_array().unwrap() {
        let v = &doc["bufferViews"][a["bufferView"].as_u64().unwrap() as usize];
        assert_eq!(v["byteOffset"].as_u64().unwrap_or(0) % 4, 0);
    }
}

#[test]
fn external_buffers_and_images_are_embedded() {
    let mut b = square_doc();
    b.doc["images"] = json!([{"uri": "tex.png"}, {"uri": "missing.png"}, {"uri": "data:image/jpeg;base64,/9j/4AAQ"}]);
    b.doc["textures"] = json!([{"source": 0}, {"source": 1}, {"source": 2}]);
    b.doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = json!({"index": 0});
    let gltf_bytes = b.gltf_external("square.bin");
    let bin = b.bin.clone();
    let png = WHITE_PNG.to_vec();
    let png2 = png.clone();
    let resources = move |uri: &str| match uri {
        "square.bin" => Some(bin.clone()),
        "tex.png" => Some(png2.clone()),
        _ => None,
    };
    let meshes = read(&gltf_bytes, &resources);
    let attrs = vec![vec![scalar("_K", &[1.0; 4])]];
    let out = augment_gltf(&gltf_bytes, &resources, &meshes, &attrs, None, &keep()).unwrap();
    save("unit-external-images", &out);
    let doc = json_of(&out);
    let g = gltf::Gltf::from_slice(&out).unwrap();
    let image = &doc["images"][0];
    assert!(image.get("uri").is_none());
    assert_eq!(image["mimeType"], json!("image/png"));
    let view = g
        .views()
        .nth(image["bufferView"].as_u64().unwrap() as usize)
        .unwrap();
    let blob = g.blob.as_deref().unwrap();
    assert_eq!(
        &blob[view.offset()..view.offset() + view.length()],
        &png[..]
    );
    let missing = &doc["images"][1];
    assert!(missing.get("uri").is_none());
    assert_eq!(
        missing["extras"]["beltrami_missing_uri"],
        json!("missing.png"),
        "not uploaded"
    );
    assert_eq!(missing["mimeType"], json!("image/png"));
    assert_eq!(doc["images"][2]["mimeType"], json!("image/jpeg"));
    assert_eq!(read(&out, &no_resources), meshes);

    // A buffer that was not uploaded is an error naming it.
    let e = augment_gltf(&gltf_bytes, &no_resources, &meshes, &attrs, None, &keep()).unwrap_err();
    assert_eq!(
        e.message,
        "buffer 0 refers to 'square.bin', which was not uploaded"
    );
}

#[test]
fn primitives_sharing_positions_share_attribute_accessors() {
    let mut b = DocBuilder::new();
    let (p, [i0, i1]) = b.square_halves();
    let q = b.positions(&[[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]]);
    let l = b.indices_u16(&[0, 1]);
    b.mesh(
        "shared",
        vec![
            json!({"attributes": {"POSITION": p}, "indices": i0}),
            json!({"attributes": {"POSITION": p}, "indices": i1, "material": 0}),
            json!({"attributes": {"POSITION": q}}),
            json!({"attributes": {"POSITION": q}, "indices": l, "mode": 1}),
        ],
    );
    let input = b.gltf_data_uri();
    let meshes = read(&input, &no_resources);
    let m: &GltfMesh = &meshes.meshes[0];
    assert_eq!(m.mesh.positions.len(), 7);
    let v: Vec<f32> = (0..7).map(|v| v as f32).collect();
    let color = [ColorBy {
        values: (0..7).map(f64::from).collect(),
        range: None,
    }];
    let out = augment_gltf(
        &input,
        &no_resources,
        &meshes,
        &[vec![scalar("_V", &v)]],
        Some(&color),
        &keep(),
    )
    .unwrap();
    save("unit-shared-positions-lines", &out);
    let doc = json_of(&out);
    let g = gltf::Gltf::from_slice(&out).unwrap();
    let a0 = attribute_of(&doc, 0, 0, "_V").unwrap();
    assert_eq!(attribute_of(&doc, 0, 1, "_V"), Some(a0));
    assert_eq!(values::<f32>(&g, a0), vec![0.0, 1.0, 2.0, 3.0]);
    let a2 = attribute_of(&doc, 0, 2, "_V").unwrap();
    assert_eq!(values::<f32>(&g, a2), vec![4.0, 5.0, 6.0]);
    assert!(
        attribute_of(&doc, 0, 3, "_V").is_none(),
        "the LINES primitive is left alone"
    );
    assert!(attribute_of(&doc, 0, 3, "COLOR_0").is_none());
    // Primitives without a material get the plot material; the one with "red" keeps it.
    let plot = doc["meshes"][0]["primitives"][0]["material"]
        .as_u64()
        .unwrap();
    assert_eq!(
        doc["materials"][plot as usize]["pbrMetallicRoughness"]["metallicFactor"],
        json!(0.0)
    );
    assert_eq!(doc["meshes"][0]["primitives"][1]["material"], json!(0));
    assert!(doc["meshes"][0]["primitives"][3].get("material").is_none());
}

#[test]
fn an_existing_color_0_is_replaced_and_quantization_stays_required() {
    let mut b = DocBuilder::new();
    b.require_mesh_quantization();
    let v = b.short_vec3_view(&[[0, 0, 0, 0], [100, 0, 0, 0], [0, 100, 0, 0]]);
    let p = b.accessor(json!({"bufferView": v, "componentType": 5122, "count": 3, "type": "VEC3", "min": [0,0,0], "max": [100,100,0]}));
    let cv = b.view(&[255u8; 12], None);
    let c = b.accessor(json!({"bufferView": cv, "componentType": 5121, "normalized": true, "count": 3, "type": "VEC4"}));
    b.mesh(
        "quantized",
        vec![json!({"attributes": {"POSITION": p, "COLOR_0": c}, "material": 0})],
    );
    let input = b.glb();
    let meshes = read(&input, &no_resources);
    assert_eq!(meshes.meshes[0].mesh.positions[1], [100.0, 0.0, 0.0]);
    let color = [ColorBy {
        values: vec![1.0, 2.0, 3.0],
        range: None,
    }];
    let out = augment_gltf(
        &input,
        &no_resources,
        &meshes,
        &[vec![]],
        Some(&color),
        &keep(),
    )
    .unwrap();
    save("unit-quantized-color-replaced", &out);
    let doc = json_of(&out);
    assert_eq!(doc["extensionsRequired"], json!(["KHR_mesh_quantization"]));
    let c0 = attribute_of(&doc, 0, 0, "COLOR_0").unwrap();
    assert_ne!(c0, c as u64);
    assert_eq!(doc["accessors"][c0 as usize]["type"], json!("VEC4"));
    assert_eq!(doc["accessors"][c0 as usize]["componentType"], json!(FLOAT));
    let g = gltf::Gltf::from_slice_without_validation(&out).unwrap();
    assert_eq!(
        values::<[f32; 4]>(&g, c0),
        vertex_colors(&color[0], Colormap::Viridis)
    );
    assert_eq!(read(&out, &no_resources), meshes);
}

#[test]
fn buffers_are_merged_and_views_repointed() {
    // Two buffers (data URIs), a meshopt-style view extension pointing into buffer 1, and a
    // data-less fallback buffer, which is kept.
    let mut b = square_doc();
    let mut doc = b.gltf_data_uri();
    let mut v: Value = serde_json::from_slice(&doc).unwrap();
    let uri0 = v["buffers"][0]["uri"].clone();
    v["buffers"] = json!([
        {"byteLength": 3, "uri": "data:;base64,AAEC"},
        {"byteLength": b.bin.len(), "uri": uri0},
        {"byteLength": 100, "extensions": {"EXT_meshopt_compression": {"fallback": true}}},
    ]);
    for view in v["bufferViews"].as_array_mut().unwrap() {
        view["buffer"] = json!(1);
    }
    v["bufferViews"].as_array_mut().unwrap().push(json!({
        "buffer": 2, "byteLength": 100,
        "extensions": {"EXT_meshopt_compression": {"buffer": 1, "byteOffset": 4, "byteLength": 8, "byteStride": 4, "count": 2, "mode": "ATTRIBUTES"}}
    }));
    v["extensionsUsed"] = json!(["EXT_meshopt_compression"]);
    doc = serde_json::to_vec(&v).unwrap();
    b.bin.clear();
    let meshes = read(&doc, &no_resources);
    let out = augment_gltf(
        &doc,
        &no_resources,
        &meshes,
        &[vec![scalar("_A", &[1.0; 4])]],
        None,
        &keep(),
    )
    .unwrap();
    save("unit-merged-buffers", &out);
    let o = json_of(&out);
    assert_eq!(o["buffers"].as_array().unwrap().len(), 2);
    assert_eq!(
        o["buffers"][1], v["buffers"][2],
        "the data-less buffer is kept"
    );
    assert_eq!(o["bufferViews"][0]["buffer"], json!(0));
    assert_eq!(
        o["bufferViews"][0]["byteOffset"],
        json!(4),
        "buffer 1 starts after buffer 0's 3 bytes, aligned"
    );
    assert_eq!(o["bufferViews"][2]["buffer"], json!(1));
    assert_eq!(
        o["bufferViews"][2]["extensions"]["EXT_meshopt_compression"]["buffer"],
        json!(0)
    );
    assert_eq!(
        o["bufferViews"][2]["extensions"]["EXT_meshopt_compression"]["byteOffset"],
        json!(8)
    );
    assert_eq!(read(&out, &no_resources), meshes);
}

#[test]
fn strips_fans_sparse_interleaved_and_non_indexed_documents_augment() {
    let mut b = DocBuilder::new();
    b.strip_square();
    b.fan_square(|b| b.indices_u8(&[0, 1, 2, 3]));
    let (_, ip, inn) = b.interleaved_square();
    let ii = b.indices_u16(&[0, 1, 2, 0, 2, 3]);
    b.mesh(
        "interleaved",
        vec![json!({"attributes": {"POSITION": ip, "NORMAL": inn}, "indices": ii})],
    );
    b.sparse_mesh([0.0, 0.0, 1.0], json!([0, 0, 0]), json!([0, 0, 1]));
    for (name, input) in [("glb", b.glb()), ("data-uri", b.gltf_data_uri())] {
        let meshes = read(&input, &no_resources);
        assert_eq!(meshes.meshes.len(), 4);
        let attrs: Vec<Vec<VertexAttribute>> = meshes
            .meshes
            .iter()
            .map(|m| {
                vec![scalar(
                    "_I",
                    &(0..m.mesh.positions.len())
                        .map(|v| v as f32)
                        .collect::<Vec<_>>(),
                )]
            })
            .collect();
        let colors = color_by_axis(&meshes, 0);
        let out = augment_gltf(
            &input,
            &no_resources,
            &meshes,
            &attrs,
            Some(&colors),
            &keep(),
        )
        .unwrap();
        save(&format!("unit-modes-{name}"), &out);
        let g = gltf::Gltf::from_slice(&out).unwrap();
        let doc = json_of(&out);
        for m in 0..4 {
            let a = attribute_of(&doc, m, 0, "_I").unwrap();
            let n = meshes.meshes[m].mesh.positions.len();
            assert_eq!(
                values::<f32>(&g, a),
                (0..n).map(|v| v as f32).collect::<Vec<_>>()
            );
        }
        assert_eq!(read(&out, &no_resources), meshes, "{name}");
    }
}

#[test]
fn mesh_to_glb_is_valid_and_reads_back() {
    let positions: Vec<[f64; 3]> = SQUARE.iter().map(|p| p.map(f64::from)).collect();
    let triangles = [[0, 1, 2], [0, 2, 3]];
    let normals = [[0.0, 0.0, 2.0], [f32::NAN; 3], [0.0; 3], [0.0, 0.0, 1.0]];
    let attrs = [scalar("_H", &[1.0, 2.0, f32::NAN, 4.0])];
    let color = ColorBy {
        values: vec![1.0, 2.0, 3.0, 4.0],
        range: None,
    };
    let out = mesh_to_glb(
        &positions,
        &triangles,
        &attrs,
        Some(&color),
        &keep(),
        Some(&normals),
    );
    save("unit-mesh-to-glb", &out);
    let g = gltf::Gltf::from_slice(&out).unwrap();
    let doc = json_of(&out);
    assert_eq!(doc["accessors"][0]["min"], json!([0.0, 0.0, 0.0]));
    assert_eq!(doc["accessors"][0]["max"], json!([1.0, 1.0, 0.0]));
    let n = attribute_of(&doc, 0, 0, "NORMAL").unwrap();
    for v in values::<[f32; 3]>(&g, n) {
        assert_eq!(v, [0.0, 0.0, 1.0]);
    }
    assert!(attribute_of(&doc, 0, 0, "_H_VALID").is_some());
    assert!(attribute_of(&doc, 0, 0, "COLOR_0").is_some());
    let r = read(&out, &no_resources);
    assert_eq!(r.meshes[0].mesh.positions, positions);
    assert_eq!(r.meshes[0].mesh.triangles, triangles.to_vec());

    let points = mesh_to_glb(&positions, &[], &[], None, &keep(), None);
    save("unit-mesh-to-glb-points", &points);
    assert_eq!(
        json_of(&points)["meshes"][0]["primitives"][0]["mode"],
        json!(0)
    );
    gltf::Gltf::from_slice(&points).unwrap();
    let empty = mesh_to_glb(&[], &[], &[], None, &keep(), None);
    save("unit-mesh-to-glb-empty", &empty);
    gltf::Gltf::from_slice(&empty).unwrap();
}

#[test]
fn quantities_become_attributes() {
    use crate::engine::{AnalysisParams, TriMesh, analyze_curvature};
    let b = square_doc();
    let meshes = read(&b.glb(), &no_resources);
    let m = &meshes.meshes[0].mesh;
    let analysis = analyze_curvature(
        TriMesh::new(m.positions.clone(), m.triangles.clone()).unwrap(),
        &AnalysisParams::default(),
    )
    .unwrap();
    let h = quantity_attribute(&analysis, Quantity::MeanCurvature).unwrap();
    assert_eq!(h.name, "_MEAN_CURVATURE");
    assert_eq!(h.values.len(), 4);
    let n = quantity_attribute(&analysis, Quantity::Normals).unwrap();
    assert_eq!((n.components, n.values.len()), (3, 12));
    assert!(quantity_attribute(&analysis, Quantity::VertexStatus).is_none());
    assert!(quantity_color(&analysis, Quantity::Normals, None).is_none());
    let c = quantity_color(&analysis, Quantity::GaussianCurvature, None).unwrap();
    let out = augment_gltf(
        &b.glb(),
        &no_resources,
        &meshes,
        &[vec![h, n]],
        Some(&[c]),
        &keep(),
    )
    .unwrap();
    gltf::Gltf::from_slice(&out).unwrap();
}

#[test]
fn shared_samples_augment_and_read_back() {
    use crate::formats::gltf::read::tests::{sample_dir, sample_files};
    let Some(dir) = sample_dir() else {
        eprintln!("no shared glTF samples; skipped");
        return;
    };
    let save = std::env::var_os("BELTRAMI_GLTF_OUT_DIR").map(std::path::PathBuf::from);
    let mut augmented = 0;
    for (_, name, bytes, resources) in sample_files(&dir) {
        let Ok(meshes) = read_gltf(&bytes, &resources, &ReadLimits::default()) else {
            continue;
        };
        let attrs: Vec<Vec<VertexAttribute>> = meshes
            .meshes
            .iter()
            .map(|m| {
                let x: Vec<f32> = m.mesh.positions.iter().map(|p| p[0] as f32).collect();
                let mut p: Vec<f32> = m
                    .mesh
                    .positions
                    .iter()
                    .flatten()
                    .map(|&c| c as f32)
                    .collect();
                p[0] = f32::NAN;
                vec![
                    scalar("_X", &x),
                    VertexAttribute {
                        name: "_P".into(),
                        components: 3,
                        values: p,
                    },
                ]
            })
            .collect();
        let colors: Vec<ColorBy> = meshes
            .meshes
            .iter()
            .map(|m| ColorBy {
                values: m.mesh.positions.iter().map(|p| p[1]).collect(),
                range: None,
            })
            .collect();
        let out = std::panic::catch_unwind(|| {
            augment_gltf(&bytes, &resources, &meshes, &attrs, Some(&colors), &keep())
        })
        .unwrap_or_else(|_| panic!("{name}: augment_gltf panicked"));
        let out = match out {
            Ok(out) => out,
            // Documents whose other files (textures, animation buffers) are missing.
            Err(e) if name.starts_with("invalid") => {
                eprintln!("{name}: {e}");
                continue;
            }
            Err(e) => panic!("{name}: {e}"),
        };
        augmented += 1;
        let again = read_gltf(&out, &no_resources, &ReadLimits::default())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(again, meshes, "{name}: geometry changed");
        let g = gltf::Gltf::from_slice_without_validation(&out)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let doc = json_of(&out);
        for m in &meshes.meshes {
            for r in &m.primitives {
                let x = attribute_of(&doc, m.mesh_index, r.primitive_index, "_X");
                let x = x.unwrap_or_else(|| panic!("{name}: no _X"));
                assert_eq!(values::<f32>(&g, x).len(), r.vertex_count, "{name}");
                assert!(attribute_of(&doc, m.mesh_index, r.primitive_index, "_P_VALID").is_some());
                assert!(attribute_of(&doc, m.mesh_index, r.primitive_index, "COLOR_0").is_some());
            }
        }
        if let Some(dir) = &save {
            std::fs::create_dir_all(dir).unwrap();
            let file = name.replace(['/', '\\'], "__") + ".augmented.glb";
            std::fs::write(dir.join(file), &out).unwrap();
        }
    }
    assert!(augmented > 20, "{augmented} samples augmented");
}

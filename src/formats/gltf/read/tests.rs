use serde_json::json;

use super::*;
use crate::formats::gltf::test_docs::{DocBuilder, SQUARE, no_resources, square_doc};

fn read(bytes: &[u8]) -> Result<GltfMeshes, ReadError> {
    read_gltf(bytes, &no_resources, &ReadLimits::default())
}

fn square_positions() -> Vec<[f64; 3]> {
    SQUARE.iter().map(|p| p.map(f64::from)).collect()
}

fn only_mesh(meshes: &GltfMeshes) -> &GltfMesh {
    assert_eq!(meshes.meshes.len(), 1, "{meshes:?}");
    &meshes.meshes[0]
}

#[test]
fn glb_data_uri_and_external_buffer_read_the_same() {
    let b = square_doc();
    let (external, resources) = b.gltf_with_resources("square data.bin");
    let results = [
        read(&b.glb()).unwrap(),
        read(&b.gltf_data_uri()).unwrap(),
        read_gltf(&external, &resources, &ReadLimits::default()).unwrap(),
    ];
    for r in &results {
        let m = only_mesh(r);
        assert_eq!(m.mesh_index, 0);
        assert_eq!(m.name.as_deref(), Some("square"));
        assert_eq!(m.mesh.positions, square_positions());
        assert_eq!(m.mesh.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(
            m.primitives,
            vec![PrimitiveRange {
                primitive_index: 0,
                first_vertex: 0,
                vertex_count: 4,
                position_accessor: 0
            }]
        );
        assert!(r.skipped.is_empty());
    }
    // Percent-encoded URIs are looked up decoded too.
    let encoded = b.gltf_external("square%20data.bin");
    assert_eq!(
        read_gltf(&encoded, &resources, &ReadLimits::default()).unwrap(),
        results[0]
    );
}

#[test]
fn a_missing_external_buffer_is_named() {
    let mut b = square_doc();
    let mut doc = b.doc.clone();
    doc["buffers"] = json!([{"byteLength": 1, "uri": "unused.bin"}, {"byteLength": b.bin.len(), "uri": "scene.bin"}]);
    for v in doc["bufferViews"].as_array_mut().unwrap() {
        v["buffer"] = json!(1);
    }
    b.doc = doc;
    let bytes = serde_json::to_vec(&b.doc).unwrap();
    let e = read(&bytes).unwrap_err();
    assert_eq!(e.kind, ReadErrorKind::Syntax);
    assert_eq!(e.format, MeshFormat::Gltf);
    assert_eq!(
        e.message,
        "buffer 1 refers to 'scene.bin', which was not uploaded"
    );
}

#[test]
fn non_indexed_and_u8_u32_indices() {
    let mut b = DocBuilder::new();
    let soup: Vec<[f32; 3]> = vec![
        SQUARE[0], SQUARE[1], SQUARE[2], SQUARE[0], SQUARE[2], SQUARE[3],
    ];
    let p = b.positions(&soup);
    b.mesh("soup", vec![json!({"attributes": {"POSITION": p}})]);
    let q = b.positions(&SQUARE);
    let i8 = b.indices_u8(&[0, 1, 2]);
    let i32 = b.indices_u32(&[0, 2, 3]);
    b.mesh(
        "two index types",
        vec![
            json!({"attributes": {"POSITION": q}, "indices": i8}),
            json!({"attributes": {"POSITION": q}, "indices": i32, "mode": 4}),
        ],
    );
    let r = read(&b.glb()).unwrap();
    assert_eq!(r.meshes.len(), 2);
    assert_eq!(r.meshes[0].mesh.triangles, vec![[0, 1, 2], [3, 4, 5]]);
    assert_eq!(r.meshes[0].mesh.positions.len(), 6);
    // Both primitives share POSITION accessor 1: its vertices are included once.
    let m = &r.meshes[1];
    assert_eq!(m.mesh.positions, square_positions());
    assert_eq!(m.mesh.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(m.primitives.len(), 2);
    assert_eq!(m.primitives[0].first_vertex, m.primitives[1].first_vertex);
    assert_eq!(m.primitives[1].primitive_index, 1);
    assert_eq!(m.primitives[1].position_accessor, q);
}

#[test]
fn primitives_are_concatenated_and_reindexed() {
    let mut b = DocBuilder::new();
    let p0 = b.positions(&SQUARE[..3]);
    let p1 = b.positions(&[SQUARE[0], SQUARE[2], SQUARE[3]]);
    b.mesh(
        "split square",
        vec![
            json!({"attributes": {"POSITION": p0}}),
            json!({"attributes": {"POSITION": p1}, "material": 0}),
        ],
    );
    let r = read(&b.glb()).unwrap();
    let m = only_mesh(&r);
    assert_eq!(m.mesh.positions.len(), 6);
    assert_eq!(m.mesh.positions[3], [0.0, 0.0, 0.0]);
    assert_eq!(m.mesh.triangles, vec![[0, 1, 2], [3, 4, 5]]);
    assert_eq!(m.primitives[1].first_vertex, 3);
    assert_eq!(m.primitives[1].vertex_count, 3);
}

#[test]
fn strips_alternate_and_fans_turn_around_vertex_0() {
    // A strip over 5 vertices: 3 triangles, every one wound like the first.
    let strip: Vec<[f32; 3]> = vec![
        [0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [2.0, 0.0, 0.0],
    ];
    let mut b = DocBuilder::new();
    let p = b.positions(&strip);
    b.mesh(
        "strip",
        vec![json!({"attributes": {"POSITION": p}, "mode": 5})],
    );
    let q = b.positions(&SQUARE);
    let i = b.indices_u16(&[0, 1, 2, 3]);
    b.mesh(
        "fan",
        vec![json!({"attributes": {"POSITION": q}, "indices": i, "mode": 6})],
    );
    let r = read(&b.glb()).unwrap();
    let tris = &r.meshes[0].mesh.triangles;
    assert_eq!(tris, &vec![[0, 1, 2], [1, 3, 2], [2, 3, 4]]);
    let normal_z = |t: &[u32; 3]| {
        let [a, b, c] = t.map(|v| strip[v as usize]);
        (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    };
    assert!(tris.iter().all(|t| normal_z(t) < 0.0), "consistent winding");
    assert_eq!(r.meshes[1].mesh.triangles, vec![[1, 2, 0], [2, 3, 0]]);
}

#[test]
fn degenerate_strip_triangles_are_dropped_and_reported() {
    let mut b = DocBuilder::new();
    let p = b.positions(&SQUARE);
    // Two strips joined by repeated indices: 0 1 3 2 | 2 2 ... only non-degenerate ones kept.
    let i = b.indices_u16(&[0, 1, 3, 2, 2]);
    b.mesh(
        "strip",
        vec![json!({"attributes": {"POSITION": p}, "indices": i, "mode": 5})],
    );
    let r = read(&b.glb()).unwrap();
    assert_eq!(only_mesh(&r).mesh.triangles, vec![[0, 1, 3], [1, 2, 3]]);
    assert_eq!(
        r.skipped,
        vec!["mesh 0 primitive 0: 1 degenerate triangles (a repeated index) dropped"]
    );
}

#[test]
fn interleaved_positions_and_normals() {
    let mut b = DocBuilder::new();
    let mut bytes = Vec::new();
    for p in SQUARE {
        for c in p.into_iter().chain([0.0, 0.0, 1.0]) {
            bytes.extend_from_slice(&f32::to_le_bytes(c));
        }
    }
    let v = b.view(&bytes, Some(24));
    let p = b.accessor(json!({"bufferView": v, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0,0,0], "max": [1,1,0]}));
    let n = b.accessor(json!({"bufferView": v, "byteOffset": 12, "componentType": 5126, "count": 4, "type": "VEC3"}));
    let i = b.indices_u16(&[0, 1, 2, 0, 2, 3]);
    b.mesh(
        "interleaved",
        vec![json!({"attributes": {"POSITION": p, "NORMAL": n}, "indices": i})],
    );
    let r = read(&b.glb()).unwrap();
    assert_eq!(only_mesh(&r).mesh.positions, square_positions());
}

#[test]
fn sparse_positions_over_a_view_and_over_zeros() {
    let mut b = DocBuilder::new();
    let base = b.positions(&[[9.0; 3]; 4]);
    let idx = b.view(
        &[1u16, 3]
            .iter()
            .flat_map(|i| i.to_le_bytes())
            .collect::<Vec<_>>(),
        None,
    );
    let values: Vec<u8> = [[1.0f32, 0.0, 0.0], [0.0, 1.0, 0.0]]
        .iter()
        .flatten()
        .flat_map(|c| c.to_le_bytes())
        .collect();
    let val = b.view(&values, None);
    let sparse = json!({"count": 2, "indices": {"bufferView": idx, "componentType": 5123}, "values": {"bufferView": val}});
    let base_view = b.doc["accessors"][base]["bufferView"].clone();
    let over_view = b.accessor(json!({"bufferView": base_view, "componentType": 5126, "count": 4, "type": "VEC3", "sparse": sparse}));
    let over_zeros =
        b.accessor(json!({"componentType": 5126, "count": 4, "type": "VEC3", "sparse": sparse}));
    let i = b.indices_u16(&[0, 1, 3]);
    b.indexed_mesh("over view", over_view, i);
    b.indexed_mesh("over zeros", over_zeros, i);
    let r = read(&b.glb()).unwrap();
    let nine = [9.0; 3];
    assert_eq!(
        r.meshes[0].mesh.positions,
        vec![nine, [1.0, 0.0, 0.0], nine, [0.0, 1.0, 0.0]]
    );
    assert_eq!(
        r.meshes[1].mesh.positions,
        vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0; 3], [0.0, 1.0, 0.0]]
    );

    // A sparse index past the count is a syntax error naming the accessor.
    b.doc["accessors"][over_zeros]["count"] = json!(3);
    b.doc["accessors"][over_zeros]["sparse"]["count"] = json!(2);
    let e = read(&b.glb()).unwrap_err();
    assert_eq!(e.kind, ReadErrorKind::Syntax);
    assert!(
        e.message.contains(&format!("accessor {over_zeros}")),
        "{}",
        e.message
    );
}

#[test]
fn quantized_positions_are_dequantized() {
    let mut b = DocBuilder::new();
    b.require_mesh_quantization();
    let mut prims = Vec::new();
    // (componentType, normalized, raw bytes of 3 vertices (4-byte aligned elements), expected)
    let i16n: Vec<u8> = [
        [32767i16, 0, -32768, 0],
        [0, 16384, 0, 0],
        [-32767, 0, 0, 0],
    ]
    .iter()
    .flatten()
    .flat_map(|c| c.to_le_bytes())
    .collect();
    let u8raw: Vec<u8> = vec![1, 2, 3, 0, 255, 0, 0, 0, 0, 0, 7, 0];
    let i8n: Vec<u8> = [[127i8, -128, 0, 0], [0, 64, 0, 0], [-127, 0, 1, 0]]
        .iter()
        .flatten()
        .map(|&c| c as u8)
        .collect();
    let u16n: Vec<u8> = [[65535u16, 0, 0, 0], [0, 65535, 0, 0], [0, 0, 65535, 0]]
        .iter()
        .flatten()
        .flat_map(|c| c.to_le_bytes())
        .collect();
    for (ct, normalized, bytes, stride) in [
        (5122, true, &i16n, 8),
        (5121, false, &u8raw, 4),
        (5120, true, &i8n, 4),
        (5123, true, &u16n, 8),
    ] {
        let v = b.view(bytes, Some(stride));
        let a = b.accessor(json!({"bufferView": v, "componentType": ct, "normalized": normalized, "count": 3, "type": "VEC3"}));
        prims.push(json!({"attributes": {"POSITION": a}}));
    }
    for (k, p) in prims.into_iter().enumerate() {
        b.mesh(&format!("quantized {k}"), vec![p]);
    }
    let r = read(&b.glb()).unwrap();
    let p: Vec<_> = r.meshes.iter().map(|m| m.mesh.positions.clone()).collect();
    assert_eq!(
        p[0],
        vec![
            [1.0, 0.0, -1.0],
            [0.0, 16384.0 / 32767.0, 0.0],
            [-1.0, 0.0, 0.0]
        ]
    );
    assert_eq!(
        p[1],
        vec![[1.0, 2.0, 3.0], [255.0, 0.0, 0.0], [0.0, 0.0, 7.0]]
    );
    assert_eq!(
        p[2],
        vec![
            [1.0, -1.0, 0.0],
            [0.0, 64.0 / 127.0, 0.0],
            [-1.0, 0.0, 1.0 / 127.0]
        ]
    );
    assert_eq!(
        p[3],
        vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    );
}

#[test]
fn lines_are_skipped_beside_triangles_and_an_error_alone() {
    let mut b = square_doc();
    let l = b.indices_u16(&[0, 1, 1, 2]);
    b.doc["meshes"][0]["primitives"]
        .as_array_mut()
        .unwrap()
        .push(json!({"attributes": {"POSITION": 0}, "indices": l, "mode": 1}));
    let r = read(&b.glb()).unwrap();
    assert_eq!(only_mesh(&r).mesh.triangles.len(), 2);
    assert_eq!(only_mesh(&r).primitives.len(), 1);
    assert_eq!(
        r.skipped,
        vec!["mesh 0 primitive 1: mode LINES is not a surface; skipped"]
    );

    b.doc["meshes"][0]["primitives"]
        .as_array_mut()
        .unwrap()
        .remove(0);
    let e = read(&b.glb()).unwrap_err();
    assert_eq!(e.kind, ReadErrorKind::Unsupported);
    assert!(e.message.contains("mesh 0 primitive 0"), "{}", e.message);
    assert!(e.message.contains("LINES"), "{}", e.message);
}

#[test]
fn indices_out_of_range_are_named() {
    let mut b = DocBuilder::new();
    let p = b.positions(&SQUARE);
    let i = b.indices_u16(&[0, 1, 2, 0, 2, 4]);
    b.indexed_mesh("bad", p, i);
    let e = read(&b.glb()).unwrap_err();
    assert_eq!(e.kind, ReadErrorKind::IndexOutOfRange);
    assert_eq!(
        e.message,
        "mesh 0 primitive 0: index 4 (element 5 of indices accessor 1) is out of range: the POSITION accessor has 4 vertices"
    );
}

#[test]
fn accessor_ranges_are_checked() {
    // The accessor claims 5 vertices in a view of 4.
    let mut b = square_doc();
    b.doc["accessors"][0]["count"] = json!(5);
    let e = read(&b.glb()).unwrap_err();
    assert_eq!(e.kind, ReadErrorKind::Syntax);
    assert!(
        e.message
            .starts_with("accessor 0 (POSITION of mesh 0 primitive 0)"),
        "{}",
        e.message
    );

    // The view runs past the buffer.
    let mut b = square_doc();
    b.doc["bufferViews"][1]["byteLength"] = json!(400);
    b.doc["accessors"][1]["count"] = json!(6);
    let e = read(&b.glb()).unwrap_err();
    assert_eq!(e.kind, ReadErrorKind::Syntax);
    assert!(e.message.contains("bufferView 1"), "{}", e.message);

    // A missing accessor and a missing buffer view.
    let mut b = square_doc();
    b.doc["meshes"][0]["primitives"][0]["indices"] = json!(9);
    assert!(read(&b.glb()).unwrap_err().message.contains("accessor 9"));
    let mut b = square_doc();
    b.doc["accessors"][0]["bufferView"] = json!(7);
    assert!(read(&b.glb()).unwrap_err().message.contains("bufferView 7"));

    // A wrong type and a stride shorter than an element.
    let mut b = square_doc();
    b.doc["accessors"][0]["type"] = json!("VEC2");
    assert_eq!(read(&b.glb()).unwrap_err().kind, ReadErrorKind::Syntax);
    let mut b = square_doc();
    b.doc["bufferViews"][0]["byteStride"] = json!(8);
    assert!(read(&b.glb()).unwrap_err().message.contains("byteStride"));

    // A buffer shorter than its byteLength.
    let mut b = square_doc();
    let glb_ok = b.glb();
    b.doc["buffers"] = json!([{"byteLength": 1000}]);
    let json_bytes = serde_json::to_vec(&b.doc).unwrap();
    let e = read(&crate::formats::gltf::test_docs::glb_bytes(
        &json_bytes,
        &b.bin,
    ))
    .unwrap_err();
    assert!(e.message.contains("byteLength 1000"), "{}", e.message);
    assert!(read(&glb_ok).is_ok());
}

#[test]
fn non_finite_positions_and_limits() {
    let mut b = DocBuilder::new();
    let p = b.positions(&[[0.0; 3], [1.0, f32::NAN, 0.0], [0.0, 1.0, 0.0]]);
    b.mesh("nan", vec![json!({"attributes": {"POSITION": p}})]);
    let e = read(&b.glb()).unwrap_err();
    assert_eq!(e.kind, ReadErrorKind::NonFinite);
    assert!(
        e.message.contains("element 1 of POSITION accessor 0"),
        "{}",
        e.message
    );

    let glb = square_doc().glb();
    let limits = |v, t| ReadLimits {
        max_vertices: v,
        max_triangles: t,
    };
    let e = read_gltf(&glb, &no_resources, &limits(3, 10)).unwrap_err();
    assert_eq!(e.kind, ReadErrorKind::TooLarge { limit: 3 });
    let e = read_gltf(&glb, &no_resources, &limits(10, 1)).unwrap_err();
    assert_eq!(e.kind, ReadErrorKind::TooLarge { limit: 1 });
    assert!(read_gltf(&glb, &no_resources, &limits(4, 2)).is_ok());
    // A huge count without a buffer view is stopped by the limit, not by an allocation.
    let mut b = DocBuilder::new();
    let a = b.accessor(json!({"componentType": 5126, "count": 1u64 << 40, "type": "VEC3"}));
    b.mesh("huge", vec![json!({"attributes": {"POSITION": a}})]);
    let e = read(&b.glb()).unwrap_err();
    assert!(matches!(e.kind, ReadErrorKind::TooLarge { .. }), "{e:?}");
}

#[test]
fn draco_and_meshopt_without_fallback_are_unsupported() {
    // Each extension on the square, with its uncompressed data left in place.
    let draco = |b: &mut DocBuilder| {
        b.doc["meshes"][0]["primitives"][0]["extensions"] =
            json!({"KHR_draco_mesh_compression": {"bufferView": 0, "attributes": {"POSITION": 0}}});
    };
    let meshopt = |b: &mut DocBuilder| {
        b.doc["bufferViews"][0]["extensions"] = json!({"EXT_meshopt_compression": {"buffer": 0, "byteLength": 4, "byteStride": 12, "count": 4, "mode": "ATTRIBUTES"}});
    };
    for (extension, compress) in [
        ("KHR_draco_mesh_compression", draco as fn(&mut DocBuilder)),
        ("EXT_meshopt_compression", meshopt),
    ] {
        let mut b = square_doc();
        b.doc["extensionsUsed"] = json!([extension]);
        compress(&mut b);
        // Used, not required, with uncompressed data: the fallback is read.
        assert!(read(&b.glb()).is_ok(), "{extension}: fallback data present");
        b.doc["extensionsRequired"] = json!([extension]);
        let e = read(&b.glb()).unwrap_err();
        assert_eq!(e.kind, ReadErrorKind::Unsupported, "{extension}");
        assert!(e.message.contains("mesh 0 primitive 0"), "{}", e.message);
        assert!(e.message.contains(extension), "{}", e.message);
    }
}

#[test]
fn empty_and_malformed_documents() {
    let e = read(br#"{"asset": {"version": "2.0"}}"#).unwrap_err();
    assert_eq!(e.kind, ReadErrorKind::Empty);
    let e =
        read(br#"{"asset": {"version": "2.0"}, "meshes": [{"primitives": [{"attributes": {}}]}]}"#)
            .unwrap_err();
    assert_eq!(e.kind, ReadErrorKind::Empty);
    assert!(e.message.contains("no POSITION"), "{}", e.message);
    let e = read(br#"{"asset": {"version": "1.0"}, "meshes": {"a": {}}}"#).unwrap_err();
    assert_eq!(e.kind, ReadErrorKind::Unsupported);
    let e = read(br#"{"asset": {"version": "2.0"}, "meshes": 3}"#).unwrap_err();
    assert_eq!(e.kind, ReadErrorKind::Syntax);
    let e = read(br#"{"asset": {"version": "2.0"}, "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "mode": 9}]}]}"#)
        .unwrap_err();
    assert!(e.message.contains("invalid mode"), "{}", e.message);
    let glb = square_doc().glb();
    let e = read(&glb[..glb.len() - 8]).unwrap_err();
    assert_eq!(e.format, MeshFormat::Glb);
    assert_eq!(e.kind, ReadErrorKind::Syntax);
}

#[test]
fn trailing_indices_are_ignored_and_reported() {
    let mut b = DocBuilder::new();
    let p = b.positions(&SQUARE);
    let i = b.indices_u16(&[0, 1, 2, 3]);
    b.indexed_mesh("4 indices", p, i);
    let r = read(&b.glb()).unwrap();
    assert_eq!(only_mesh(&r).mesh.triangles, vec![[0, 1, 2]]);
    assert_eq!(
        r.skipped,
        vec!["mesh 0 primitive 0: 1 indices after the last whole triangle ignored"]
    );
}

/// The sample folder, if this checkout has one beside it (`../shared/data/gltf`).
pub(crate) fn sample_dir() -> Option<std::path::PathBuf> {
    let manifest = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    [
        manifest.join("../shared/data/gltf"),
        manifest.join("shared/data/gltf"),
    ]
    .into_iter()
    .find(|p| p.is_dir())
}

/// Every `.gltf`/`.glb` under `dir`, with a resource function reading the files beside it
/// (tests only: the reader itself never opens files).
pub(crate) fn samples(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("gltf") || e.eq_ignore_ascii_case("glb"))
            {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

/// Reads the file named `uri` next to `path` (no `..`, no absolute paths).
pub(crate) fn sibling_resources(
    path: &std::path::Path,
) -> impl Fn(&str) -> Option<Vec<u8>> + use<> {
    let dir = path.parent().unwrap().to_path_buf();
    move |uri: &str| {
        if uri.contains("..") || uri.starts_with('/') || uri.contains(':') {
            return None;
        }
        std::fs::read(dir.join(uri)).ok()
    }
}

/// Every sample file under `dir` (see [`samples`]): its path, its name relative to `dir`, its
/// bytes and its [`sibling_resources`].
pub(crate) fn sample_files(
    dir: &std::path::Path,
) -> impl Iterator<
    Item = (
        std::path::PathBuf,
        String,
        Vec<u8>,
        impl Fn(&str) -> Option<Vec<u8>> + use<>,
    ),
> + use<'_> {
    samples(dir).into_iter().map(move |path| {
        let bytes = std::fs::read(&path).unwrap();
        let name = path.strip_prefix(dir).unwrap().display().to_string();
        let resources = sibling_resources(&path);
        (path, name, bytes, resources)
    })
}

#[test]
fn shared_samples_read_or_fail_cleanly() {
    let Some(dir) = sample_dir() else {
        eprintln!("no shared glTF samples; skipped");
        return;
    };
    let mut report = Vec::new();
    for (_, name, bytes, resources) in sample_files(&dir) {
        let result =
            std::panic::catch_unwind(|| read_gltf(&bytes, &resources, &ReadLimits::default()));
        let result = result.unwrap_or_else(|_| panic!("{name}: the reader panicked"));
        match &result {
            Ok(r) => {
                for m in &r.meshes {
                    assert!(!m.mesh.triangles.is_empty(), "{name}");
                    let n = m.mesh.positions.len() as u32;
                    assert!(m.mesh.triangles.iter().flatten().all(|&v| v < n), "{name}");
                    assert!(
                        crate::engine::TriMesh::new(
                            m.mesh.positions.clone(),
                            m.mesh.triangles.clone()
                        )
                        .is_ok()
                    );
                }
                let tris: usize = r.meshes.iter().map(|m| m.mesh.triangles.len()).sum();
                report.push(format!(
                    "{name}: {} meshes, {tris} triangles, {} skipped",
                    r.meshes.len(),
                    r.skipped.len()
                ));
            }
            Err(e) => {
                assert!(!e.message.is_empty());
                report.push(format!("{name}: {:?}: {e}", e.kind));
                if !name.starts_with("invalid") {
                    let expected =
                        matches!(e.kind, ReadErrorKind::Unsupported | ReadErrorKind::Empty);
                    assert!(expected, "{name}: {e}");
                }
            }
        }
    }
    eprintln!("{}", report.join("\n"));
    let expect = |file: &str, check: &dyn Fn(&Result<GltfMeshes, ReadError>) -> bool| {
        let path = dir.join(file);
        if path.exists() {
            let bytes = std::fs::read(&path).unwrap();
            let r = read_gltf(&bytes, &sibling_resources(&path), &ReadLimits::default());
            assert!(check(&r), "{file}: {r:?}");
        }
    };
    let tris = |r: &Result<GltfMeshes, ReadError>| -> usize {
        r.as_ref()
            .map_or(0, |r| r.meshes.iter().map(|m| m.mesh.triangles.len()).sum())
    };
    expect("Box/Box.gltf", &|r| tris(r) == 12);
    expect("Box-glb/Box.glb", &|r| tris(r) == 12);
    expect("BoxInterleaved-glb/BoxInterleaved.glb", &|r| tris(r) == 12);
    expect("SimpleSparseAccessor/SimpleSparseAccessor.gltf", &|r| {
        tris(r) == 12
    });
    expect("meshopt-fallback-quantized/meshopt-fallback.gltf", &|r| {
        tris(r) == 60
    });
    expect("no-indices-glb/no_indices_3storybuilding.glb", &|r| {
        tris(r) == 72
    });
    expect("CesiumMilkTruck/CesiumMilkTruck.gltf", &|r| {
        r.as_ref().is_ok_and(|r| r.meshes.len() == 2)
    });
    let unsupported = |r: &Result<GltfMeshes, ReadError>| {
        r.as_ref()
            .is_err_and(|e| e.kind == ReadErrorKind::Unsupported)
    };
    expect("Box-Draco-glb/Box_Draco.glb", &unsupported);
    expect("BoxMeshopt-glb/BoxMeshopt.glb", &unsupported);
    expect("pirate-meshopt-glb/pirate.glb", &unsupported);
    expect(
        "invalid/assimp-IndexOutOfRange/IndexOutOfRange.gltf",
        &|r| {
            r.as_ref()
                .is_err_and(|e| e.kind == ReadErrorKind::IndexOutOfRange)
        },
    );
    expect("invalid/assimp-MissingBin/BoxTextured.gltf", &|r| {
        r.as_ref()
            .is_err_and(|e| e.message.contains("which was not uploaded"))
    });
}

#[test]
fn vertex_attributes_decode_float_normalized_and_sparse() {
    let mut b = square_doc();
    let normals = b.view(&[0, 0, 127, 0, 0, 129, 127, 0], Some(4));
    let n = b.accessor(json!({"bufferView": normals, "componentType": 5120, "normalized": true, "count": 2, "type": "VEC3"}));
    let t: Vec<u8> = [1.0f32, 0.0, 0.0, -1.0]
        .iter()
        .flat_map(|c| c.to_le_bytes())
        .collect();
    let tv = b.view(&t, None);
    let tangent =
        b.accessor(json!({"bufferView": tv, "componentType": 5126, "count": 1, "type": "VEC4"}));
    let si = b.view(&[1u8, 0, 0, 0], None);
    let sv = b.view(&[0, 0, 255, 255], None);
    let sparse = b.accessor(json!({
        "componentType": 5123, "normalized": true, "count": 2, "type": "VEC2",
        "sparse": {"count": 1, "indices": {"bufferView": si, "componentType": 5121}, "values": {"bufferView": sv}}
    }));
    for input in [b.glb(), b.gltf_data_uri()] {
        let values = read_vertex_attributes(
            &input,
            &no_resources,
            &[(n, 3), (tangent, 4), (sparse, 2), (0, 3)],
        )
        .unwrap();
        assert_eq!(values[0], vec![0.0, 0.0, 1.0, 0.0, -1.0, 1.0]);
        assert_eq!(values[1], vec![1.0, 0.0, 0.0, -1.0]);
        assert_eq!(values[2], vec![0.0, 0.0, 0.0, 1.0]);
        assert_eq!(values[3].len(), 12, "the POSITION accessor");
        let e = read_vertex_attributes(&input, &no_resources, &[(tangent, 3)]).unwrap_err();
        assert_eq!(
            e.message,
            format!(
                "accessor {tangent} (vertex attribute accessor {tangent}) has type Vec4, expected VEC3"
            )
        );
        let e = read_vertex_attributes(&input, &no_resources, &[(99, 3)]).unwrap_err();
        assert!(e.message.contains("accessor 99"), "{}", e.message);
    }
}

#[test]
fn a_required_extension_the_reader_does_not_know_is_refused() {
    let mut b = square_doc();
    b.doc["extensionsUsed"] = json!(["VENDOR_displacement", "KHR_texture_transform"]);
    b.doc["extensionsRequired"] = json!(["KHR_texture_transform"]);
    assert!(
        read(&b.glb()).is_ok(),
        "texture extensions do not touch positions"
    );
    b.doc["extensionsRequired"] = json!(["KHR_texture_transform", "VENDOR_displacement"]);
    let e = read(&b.glb()).unwrap_err();
    assert_eq!(e.kind, ReadErrorKind::Unsupported);
    assert!(e.message.contains("VENDOR_displacement"), "{}", e.message);
    // Used but not required: a loader may ignore it.
    b.doc["extensionsRequired"] = json!([]);
    assert!(read(&b.glb()).is_ok());
}

use serde_json::json;

use super::*;
use crate::engine::operators::normal_transport::{
    cross, dot, norm, reorthogonalised, sub, unit, welded_vertex_normals,
};
use crate::formats::ReadLimits;
use crate::formats::gltf::builder::FLOAT;
use crate::formats::gltf::container::split_container;
use crate::formats::gltf::read_gltf;
use crate::formats::gltf::test_docs::{
    DocBuilder, SQUARE, assert_scene_kept, decorated_square_doc, no_resources, square_doc,
};

pub(crate) fn read(bytes: &[u8]) -> GltfMeshes {
    read_gltf(bytes, &no_resources, &ReadLimits::default()).unwrap()
}

pub(crate) fn json_of(glb: &[u8]) -> Value {
    let c = split_container(glb).unwrap();
    serde_json::from_slice(c.json).unwrap()
}

/// The accessor's elements, read by the gltf crate (float accessors).
pub(crate) fn floats<const N: usize>(glb: &[u8], accessor: u64) -> Vec<[f32; N]>
where
    [f32; N]: gltf::accessor::Item,
{
    let g = gltf::Gltf::from_slice_without_validation(glb).unwrap();
    let a = g.accessors().nth(accessor as usize).unwrap();
    let blob = g.blob.as_deref().unwrap();
    gltf::accessor::Iter::<[f32; N]>::new(a, |_| Some(blob))
        .unwrap()
        .collect()
}

pub(crate) fn attribute(doc: &Value, mesh: usize, primitive: usize, name: &str) -> Option<u64> {
    doc["meshes"][mesh]["primitives"][primitive]["attributes"][name].as_u64()
}

/// A FLOAT accessor of `type_` over new bytes.
pub(crate) fn float_accessor(b: &mut DocBuilder, values: &[f32], type_: &str) -> usize {
    let components = match type_ {
        "VEC2" => 2,
        "VEC3" => 3,
        _ => 4,
    };
    let bytes: Vec<u8> = values.iter().flat_map(|c| c.to_le_bytes()).collect();
    let view = b.view(&bytes, None);
    b.accessor(json!({
        "bufferView": view, "componentType": 5126, "count": values.len() / components, "type": type_,
    }))
}

/// `f(p)` for every vertex of every mesh read: a deterministic function of the position, so
/// that seam copies get bit-identical new positions.
pub(crate) fn moved(meshes: &GltfMeshes, f: impl Fn([f64; 3]) -> [f64; 3]) -> Vec<Vec<[f64; 3]>> {
    meshes
        .meshes
        .iter()
        .map(|m| m.mesh.positions.iter().map(|&p| f(p)).collect())
        .collect()
}

/// The positions as written (rounded to f32).
pub(crate) fn as_f32(p: &[Vec<[f64; 3]>]) -> Vec<Vec<[f64; 3]>> {
    p.iter()
        .map(|m| m.iter().map(|q| q.map(|c| c as f32 as f64)).collect())
        .collect()
}

/// Reads the output back: same triangles, positions the new ones rounded to f32.
pub(crate) fn assert_reads_back(out: &[u8], meshes: &GltfMeshes, new: &[Vec<[f64; 3]>]) {
    let again = read(out);
    assert_eq!(again.meshes.len(), meshes.meshes.len());
    for ((a, b), p) in again.meshes.iter().zip(&meshes.meshes).zip(as_f32(new)) {
        assert_eq!(a.mesh.triangles, b.mesh.triangles);
        assert_eq!(a.mesh.positions, p);
        assert_eq!(a.primitives.len(), b.primitives.len());
    }
}

fn rewrite(input: &[u8], meshes: &GltfMeshes, new: &[Vec<[f64; 3]>]) -> Vec<u8> {
    rewrite_gltf_positions(
        input,
        &no_resources,
        meshes,
        new,
        &GltfPositionsParams::default(),
    )
    .unwrap()
}

/// A rewrite of a test document: the input GLB, the meshes read from it, their new
/// positions and the output GLB.
struct Moved {
    input: Vec<u8>,
    meshes: GltfMeshes,
    new: Vec<Vec<[f64; 3]>>,
    out: Vec<u8>,
}

/// Rewrites `b`'s GLB with every vertex moved by `f` (see [`moved`]).
fn rewrite_moved(b: &DocBuilder, f: impl Fn([f64; 3]) -> [f64; 3]) -> Moved {
    let input = b.glb();
    let meshes = read(&input);
    let new = moved(&meshes, f);
    let out = rewrite(&input, &meshes, &new);
    Moved {
        input,
        meshes,
        new,
        out,
    }
}

fn assert_unit(v: [f32; 3]) {
    let len = v.iter().map(|c| c * c).sum::<f32>().sqrt();
    assert!((len - 1.0).abs() < 1e-6, "{v:?} has length {len}");
}

#[test]
fn the_square_moves_and_the_document_stays() {
    let mut b = decorated_square_doc();
    b.doc["accessors"][0]["name"] = json!("square positions");
    let Moved {
        input,
        meshes,
        new,
        out,
    } = rewrite_moved(&b, |p| [p[0] * 2.0 - 0.1, p[1], p[0] * p[1] * 0.5]);
    gltf::Gltf::from_slice(&out).unwrap();
    assert_reads_back(&out, &meshes, &new);
    let doc = json_of(&out);
    let before = assert_scene_kept(&input, &doc);
    // The new accessor takes the old one's place (issue 25: nothing left unused).
    let p = attribute(&doc, 0, 0, "POSITION").unwrap();
    assert_eq!(p, 0, "the old accessor's index");
    assert_ne!(doc["accessors"][0], before["accessors"][0], "new contents");
    assert_eq!(doc["accessors"].as_array().unwrap().len(), 2);
    let a = &doc["accessors"][p as usize];
    assert_eq!(a["min"], json!([-0.1f32 as f64, 0.0, 0.0]));
    assert_eq!(a["max"], json!([1.9f32 as f64, 1.0, 0.5]));
    assert_eq!(a["name"], json!("square positions"));
    assert_eq!(
        doc["meshes"][0]["primitives"][0]["indices"],
        before["meshes"][0]["primitives"][0]["indices"]
    );
    assert!(
        attribute(&doc, 0, 0, "NORMAL").is_none(),
        "no NORMAL is added"
    );
    // The same from a .gltf with a data URI.
    let data_uri = b.gltf_data_uri();
    let from_uri = rewrite(&data_uri, &read(&data_uri), &new);
    assert_reads_back(&from_uri, &meshes, &new);
    assert_eq!(json_of(&from_uri)["accessors"], doc["accessors"]);
}

/// Two triangles sharing a POSITION accessor (with NORMAL, TANGENT, TEXCOORD_0), a second
/// POSITION accessor continuing the surface across a seam at x = 1 (tangent w = -1), and a
/// LINES primitive over the first accessor.
pub(crate) fn seam_doc() -> DocBuilder {
    let mut b = DocBuilder::new();
    let p0 = b.positions(&SQUARE);
    let n0 = float_accessor(&mut b, &[0.0, 0.0, 1.0].repeat(4), "VEC3");
    let t0 = float_accessor(&mut b, &[1.0, 0.0, 0.0, 1.0].repeat(4), "VEC4");
    let uv0 = float_accessor(&mut b, &[0.0, 0.0, 0.5, 0.0, 0.5, 1.0, 0.0, 1.0], "VEC2");
    let i0 = b.indices_u16(&[0, 1, 2]);
    let i1 = b.indices_u16(&[0, 2, 3]);
    let p1 = b.positions(&[
        [1.0, 0.0, 0.0],
        [2.0, 0.0, 0.0],
        [2.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
    ]);
    let n1 = float_accessor(&mut b, &[0.0, 0.0, 1.0].repeat(4), "VEC3");
    let t1 = float_accessor(&mut b, &[1.0, 0.0, 0.0, -1.0].repeat(4), "VEC4");
    let uv1 = float_accessor(&mut b, &[0.5, 0.0, 1.0, 0.0, 1.0, 1.0, 0.5, 1.0], "VEC2");
    let i2 = b.indices_u16(&[0, 1, 2, 0, 2, 3]);
    let l = b.indices_u16(&[0, 1, 1, 2, 2, 3, 3, 0]);
    let attrs0 = json!({"POSITION": p0, "NORMAL": n0, "TANGENT": t0, "TEXCOORD_0": uv0});
    b.mesh(
        "sheet",
        vec![
            json!({"attributes": attrs0, "indices": i0, "material": 0}),
            json!({"attributes": attrs0, "indices": i1}),
            json!({"attributes": {"POSITION": p1, "NORMAL": n1, "TANGENT": t1, "TEXCOORD_0": uv1}, "indices": i2}),
            json!({"attributes": {"POSITION": p0, "NORMAL": n0}, "indices": l, "mode": 1}),
        ],
    );
    b
}

/// A bend: z = 0.3 x^2.
pub(crate) fn bend(p: [f64; 3]) -> [f64; 3] {
    [p[0], p[1], 0.3 * p[0] * p[0]]
}

#[test]
fn seams_share_normals_and_attributes_are_rewritten_once() {
    let b = seam_doc();
    let Moved {
        input,
        meshes,
        new,
        out,
    } = rewrite_moved(&b, bend);
    assert_eq!(meshes.meshes[0].mesh.positions.len(), 8);
    gltf::Gltf::from_slice(&out).unwrap();
    assert_reads_back(&out, &meshes, &new);
    let doc = json_of(&out);
    let before: Value = serde_json::from_slice(split_container(&input).unwrap().json).unwrap();

    let p0 = attribute(&doc, 0, 0, "POSITION").unwrap();
    assert_eq!(attribute(&doc, 0, 1, "POSITION"), Some(p0), "written once");
    assert_eq!(attribute(&doc, 0, 3, "POSITION"), Some(p0), "LINES follow");
    let n0 = attribute(&doc, 0, 0, "NORMAL").unwrap();
    assert_eq!(attribute(&doc, 0, 1, "NORMAL"), Some(n0));
    assert_eq!(attribute(&doc, 0, 3, "NORMAL"), Some(n0), "LINES follow");
    for p in 0..3 {
        assert_eq!(
            doc["meshes"][0]["primitives"][p]["attributes"]["TEXCOORD_0"],
            before["meshes"][0]["primitives"][p]["attributes"]["TEXCOORD_0"]
        );
    }
    let normals0 = floats::<3>(&out, n0);
    let normals1 = floats::<3>(&out, attribute(&doc, 0, 2, "NORMAL").unwrap());
    // Seam copies: square vertices 1 and 2 are the second accessor's 0 and 3.
    assert_eq!(normals0[1], normals1[0]);
    assert_eq!(normals0[2], normals1[3]);
    for n in normals0.iter().chain(&normals1) {
        assert_unit(*n);
    }
    // The surface z = 0.3 x^2 tilts its normal towards -x as x grows.
    assert!(normals0[0][0] < -0.2 && normals0[0][2] > 0.9);
    assert!(normals0[1][0] < -0.1 && normals1[1][0] < normals0[1][0]);
    // Tangents: orthogonal to the normal, unit, w kept.
    for (p, w) in [(0, 1.0), (2, -1.0)] {
        let t = floats::<4>(&out, attribute(&doc, 0, p, "TANGENT").unwrap());
        let n = floats::<3>(&out, attribute(&doc, 0, p, "NORMAL").unwrap());
        for (t, n) in t.iter().zip(&n) {
            assert_eq!(t[3], w);
            assert_unit([t[0], t[1], t[2]]);
            let d: f32 = (0..3).map(|k| t[k] * n[k]).sum();
            assert!(d.abs() < 1e-6, "{t:?} . {n:?} = {d}");
            assert!(t[0] > 0.7 && t[1].abs() < 1e-6, "still along +x: {t:?}");
        }
    }
}

/// A box of 24 vertices (4 per face, flat normals), as exporters write a flat-shaded cube.
pub(crate) fn box_doc() -> DocBuilder {
    let mut b = DocBuilder::new();
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    let mut indices = Vec::new();
    for axis in 0..3 {
        for side in [-1.0f32, 1.0] {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let base = positions.len() as u16;
            for (a, c) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                let mut p = [0.0f32; 3];
                p[axis] = side;
                p[u] = a;
                p[v] = c * side;
                positions.push(p);
                let mut n = [0.0f32; 3];
                n[axis] = side;
                normals.extend(n);
            }
            indices.extend([base, base + 1, base + 2, base, base + 2, base + 3]);
        }
    }
    let p = b.positions(&positions);
    let n = float_accessor(&mut b, &normals, "VEC3");
    let i = b.indices_u16(&indices);
    b.mesh(
        "box",
        vec![json!({"attributes": {"POSITION": p, "NORMAL": n}, "indices": i, "material": 0})],
    );
    b
}

#[test]
fn hard_edges_of_the_input_stay_hard() {
    let b = box_doc();
    let input = b.glb();
    let meshes = read(&input);
    // The winding is outward: check the input.
    let m = &meshes.meshes[0].mesh;
    for t in &m.triangles {
        let p = t.map(|v| m.positions[v as usize]);
        let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
        assert!(dot(n, p[0]) > 0.0, "outward");
    }
    let new = moved(&meshes, |p| [2.0 * p[0], p[1], 0.5 * p[2]]);
    let out = rewrite(&input, &meshes, &new);
    let doc = json_of(&out);
    let normals = floats::<3>(&out, attribute(&doc, 0, 0, "NORMAL").unwrap());
    let expected = floats::<3>(&input, 1);
    assert_eq!(normals, expected, "flat faces keep their face normals");

    let smooth = rewrite_gltf_positions(
        &input,
        &no_resources,
        &meshes,
        &new,
        &GltfPositionsParams {
            hard_edge_angle: std::f64::consts::PI,
        },
    )
    .unwrap();
    let doc = json_of(&smooth);
    let normals = floats::<3>(&smooth, attribute(&doc, 0, 0, "NORMAL").unwrap());
    let positions = &new[0];
    for (i, a) in positions.iter().enumerate() {
        for (j, b) in positions.iter().enumerate() {
            if a == b {
                assert_eq!(normals[i], normals[j], "copies {i} and {j}");
            }
        }
        // Each corner's normal points into its octant.
        for k in 0..3 {
            assert!(
                normals[i][k] * a[k] as f32 > 0.1,
                "{:?} at {a:?}",
                normals[i]
            );
        }
    }
}

/// A normalized-SHORT POSITION with BYTE normals under `KHR_mesh_quantization` (node scale
/// 10), and a second mesh with a sparse POSITION accessor without a buffer view.
pub(crate) fn quantized_doc() -> DocBuilder {
    let mut b = DocBuilder::new();
    b.require_mesh_quantization();
    // Normalized SHORT positions (two bytes of padding per element) and BYTE normals.
    let v = b.short_vec3_view(&[[0, 0, 0, 0], [32767, 0, 0, 0], [0, 32767, 0, 0]]);
    let p = b.accessor(json!({"bufferView": v, "componentType": 5122, "normalized": true, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [32767, 32767, 0]}));
    let nv = b.view(&[0, 0, 127, 0, 0, 0, 127, 0, 0, 0, 127, 0], Some(4));
    let n = b.accessor(json!({"bufferView": nv, "componentType": 5120, "normalized": true, "count": 3, "type": "VEC3"}));
    b.mesh(
        "quantized",
        vec![json!({"attributes": {"POSITION": p, "NORMAL": n}})],
    );
    b.doc["nodes"][0]["scale"] = json!([10.0, 10.0, 10.0]);
    // A sparse POSITION accessor without a buffer view.
    b.sparse_mesh([0.0, 1.0, 0.0], json!([0, 0, 0]), json!([0, 1, 0]));
    b
}

#[test]
fn quantized_and_sparse_positions_get_float_accessors() {
    let input = quantized_doc().glb();
    let meshes = read(&input);
    assert_eq!(meshes.meshes[0].mesh.positions[1], [1.0, 0.0, 0.0]);
    let new = vec![
        vec![[0.0, 0.0, 0.1], [0.9, 0.0, 0.0], [0.0, 0.9, 0.0]],
        vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
    ];
    let out = rewrite(&input, &meshes, &new);
    gltf::Gltf::from_slice_without_validation(&out).unwrap();
    assert_reads_back(&out, &meshes, &new);
    let doc = json_of(&out);
    assert_eq!(doc["extensionsRequired"], json!(["KHR_mesh_quantization"]));
    assert_eq!(doc["nodes"][0]["scale"], json!([10.0, 10.0, 10.0]));
    for m in 0..2 {
        let a = &doc["accessors"][attribute(&doc, m, 0, "POSITION").unwrap() as usize];
        assert_eq!(a["componentType"], json!(FLOAT));
        assert!(a.get("normalized").is_none() && a.get("sparse").is_none());
    }
    let n = attribute(&doc, 0, 0, "NORMAL").unwrap();
    assert_eq!(doc["accessors"][n as usize]["componentType"], json!(FLOAT));
    let normal = floats::<3>(&out, n)[0];
    let expected = unit(cross([0.9, 0.0, -0.1], [0.0, 0.9, -0.1])).unwrap();
    for k in 0..3 {
        assert!((normal[k] as f64 - expected[k]).abs() < 1e-6, "{normal:?}");
    }
    assert!(attribute(&doc, 1, 0, "NORMAL").is_none());
}

#[test]
fn an_accessor_shared_by_meshes_is_split_only_where_they_differ() {
    let mut b = DocBuilder::new();
    let (p, [i0, i1]) = b.square_halves();
    b.indexed_mesh("a", p, i0);
    b.indexed_mesh("b", p, i1);
    let Moved {
        input,
        meshes,
        new: same,
        out,
    } = rewrite_moved(&b, bend);
    let doc = json_of(&out);
    assert_eq!(
        attribute(&doc, 0, 0, "POSITION"),
        attribute(&doc, 1, 0, "POSITION")
    );
    let mut different = same.clone();
    different[1][3][2] = 0.25;
    let out = rewrite(&input, &meshes, &different);
    assert_reads_back(&out, &meshes, &different);
    let doc = json_of(&out);
    assert_ne!(
        attribute(&doc, 0, 0, "POSITION"),
        attribute(&doc, 1, 0, "POSITION")
    );
}

#[test]
fn skins_morph_targets_and_animations_are_kept() {
    let b = skinned_doc();
    let input = b.gltf_data_uri();
    let meshes = read(&input);
    let new = moved(&meshes, bend);
    let out = rewrite(&input, &meshes, &new);
    gltf::Gltf::from_slice(&out).unwrap();
    assert_reads_back(&out, &meshes, &new);
    let doc = json_of(&out);
    let before: Value = serde_json::from_slice(&input).unwrap();
    for key in ["skins", "animations", "nodes"] {
        assert_eq!(doc[key], before[key], "{key}");
    }
    let (p, q) = (
        &doc["meshes"][0]["primitives"][0],
        &before["meshes"][0]["primitives"][0],
    );
    assert_eq!(p["targets"], q["targets"]);
    for a in ["JOINTS_0", "WEIGHTS_0", "TEXCOORD_0"] {
        assert_eq!(p["attributes"][a], q["attributes"][a], "{a}");
    }
    assert_eq!(doc["meshes"][0]["weights"], before["meshes"][0]["weights"]);
}

/// The seam document's first two primitives with a skin (two joints), a morph target with
/// POSITION and NORMAL displacements, and an animation of the morph weight.
pub(crate) fn skinned_doc() -> DocBuilder {
    let mut b = DocBuilder::new();
    let p = b.positions(&SQUARE);
    let n = float_accessor(&mut b, &[0.0, 0.0, 1.0].repeat(4), "VEC3");
    let uv = float_accessor(&mut b, &[0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0], "VEC2");
    let jv = b.view(&[0, 1, 0, 0].repeat(4), None);
    let joints =
        b.accessor(json!({"bufferView": jv, "componentType": 5121, "count": 4, "type": "VEC4"}));
    let weights = float_accessor(
        &mut b,
        &[
            0.75, 0.25, 0.0, 0.0, 0.5, 0.5, 0.0, 0.0, 0.25, 0.75, 0.0, 0.0, 0.5, 0.5, 0.0, 0.0,
        ],
        "VEC4",
    );
    let dp = b.positions(&[
        [0.0, 0.0, 0.5],
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.5],
    ]);
    let dn = float_accessor(&mut b, &[0.0; 12], "VEC3");
    let i = b.indices_u16(&[0, 1, 2, 0, 2, 3]);
    let identity: Vec<f32> = (0..16)
        .map(|k| if k % 5 == 0 { 1.0 } else { 0.0 })
        .collect();
    let ibm_bytes: Vec<u8> = identity
        .repeat(2)
        .iter()
        .flat_map(|c| c.to_le_bytes())
        .collect();
    let ibm_view = b.view(&ibm_bytes, None);
    let ibm = b.accessor(
        json!({"bufferView": ibm_view, "componentType": 5126, "count": 2, "type": "MAT4"}),
    );
    let times = b.float_view(&[0.0, 1.0]);
    let input = b.accessor(json!({"bufferView": times, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0.0], "max": [1.0]}));
    let values = b.float_view(&[0.0, 1.0]);
    let output = b.accessor(
        json!({"bufferView": values, "componentType": 5126, "count": 2, "type": "SCALAR"}),
    );
    let m = b.mesh(
        "skinned",
        vec![json!({
            "attributes": {"POSITION": p, "NORMAL": n, "TEXCOORD_0": uv, "JOINTS_0": joints, "WEIGHTS_0": weights},
            "targets": [{"POSITION": dp, "NORMAL": dn}],
            "indices": i, "material": 0,
        })],
    );
    b.doc["meshes"][m]["weights"] = json!([0.0]);
    // Node 0 holds the mesh; nodes 1 and 2 are the joints, children of node 0's scene root.
    b.doc["nodes"][0]["skin"] = json!(0);
    b.doc["nodes"].as_array_mut().unwrap().extend([
        json!({"name": "joint 0", "children": [2]}),
        json!({"name": "joint 1", "translation": [1.0, 0.0, 0.0]}),
    ]);
    b.doc["scenes"][0]["nodes"]
        .as_array_mut()
        .unwrap()
        .push(json!(1));
    b.doc["skins"] = json!([{"joints": [1, 2], "inverseBindMatrices": ibm, "skeleton": 1}]);
    b.doc["animations"] = json!([{
        "name": "morph",
        "samplers": [{"input": input, "output": output, "interpolation": "LINEAR"}],
        "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}],
    }]);
    b
}

#[test]
fn draco_is_dropped_from_rewritten_primitives() {
    let mut b = square_doc();
    let view = b.view(&[0u8; 8], None);
    b.doc["meshes"][0]["primitives"][0]["extensions"] =
        json!({DRACO_EXTENSION: {"bufferView": view, "attributes": {"POSITION": 0}}});
    b.doc["extensionsUsed"] = json!([DRACO_EXTENSION, "KHR_materials_unlit"]);
    let Moved { out, .. } = rewrite_moved(&b, bend);
    let doc = json_of(&out);
    assert!(
        doc["meshes"][0]["primitives"][0]
            .get("extensions")
            .is_none()
    );
    assert_eq!(doc["extensionsUsed"], json!(["KHR_materials_unlit"]));
}

#[test]
fn a_bad_position_is_an_error_naming_it() {
    let b = square_doc();
    let input = b.glb();
    let meshes = read(&input);
    let mut new = moved(&meshes, bend);
    let refused = |new: &[Vec<[f64; 3]>]| {
        rewrite_gltf_positions(
            &input,
            &no_resources,
            &meshes,
            new,
            &GltfPositionsParams::default(),
        )
        .unwrap_err()
    };
    new[0][2][1] = f64::INFINITY;
    assert_eq!(
        refused(&new).to_string(),
        "mesh 0 vertex 2: coordinate inf cannot be written (not finite)"
    );
    new[0][2][1] = 1e40;
    let e = refused(&new);
    assert!(matches!(e, MeshWriteError::BadCoordinate { vertex: 2, .. }));
}

#[test]
fn external_buffers_must_be_uploaded() {
    let b = square_doc();
    let (doc, resources) = b.gltf_with_resources("square.bin");
    let meshes = read_gltf(&doc, &resources, &ReadLimits::default()).unwrap();
    let new = moved(&meshes, bend);
    let params = GltfPositionsParams::default();
    let out = rewrite_gltf_positions(&doc, &resources, &meshes, &new, &params).unwrap();
    assert_reads_back(&out, &meshes, &new);
    let e = rewrite_gltf_positions(&doc, &no_resources, &meshes, &new, &params).unwrap_err();
    assert_eq!(
        e.to_string(),
        "gltf: buffer 0 refers to 'square.bin', which was not uploaded"
    );
}

#[test]
fn welded_normals_of_a_soup() {
    // An octahedron as a triangle soup: every corner's normal is its vertex direction.
    let axes = [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
    ];
    let mut positions = Vec::new();
    for k in 0..4 {
        for pole in [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]] {
            let (a, b) = (axes[k], axes[(k + 1) % 4]);
            let tri = if pole[2] > 0.0 {
                [a, b, pole]
            } else {
                [b, a, pole]
            };
            positions.extend(tri);
        }
    }
    let triangles: Vec<[u32; 3]> = (0..8).map(|f| [3 * f, 3 * f + 1, 3 * f + 2]).collect();
    let normals = welded_vertex_normals(&positions, &triangles);
    for (p, n) in positions.iter().zip(&normals) {
        for k in 0..3 {
            assert!((p[k] - n[k]).abs() < 1e-12, "{p:?} {n:?}");
        }
    }
    // No faces: +Z.
    assert_eq!(
        welded_vertex_normals(&[[1.0, 2.0, 3.0]], &[]),
        vec![[0.0, 0.0, 1.0]]
    );
}

/// Authored normals that are not the geometry's (here tilted 20 degrees off a flat square)
/// are turned with the geometry, not replaced by it.
#[test]
fn authored_normals_turn_with_the_geometry() {
    let (sin, cos) = 20f64.to_radians().sin_cos();
    let mut b = DocBuilder::new();
    let p = b.positions(&SQUARE);
    let authored = [0.0, sin as f32, cos as f32];
    let n = float_accessor(&mut b, &authored.repeat(4), "VEC3");
    let t = float_accessor(&mut b, &[1.0, 0.0, 0.0, 1.0].repeat(4), "VEC4");
    let i = b.indices_u16(&[0, 1, 2, 0, 2, 3]);
    b.mesh(
        "tilted",
        vec![json!({"attributes": {"POSITION": p, "NORMAL": n, "TANGENT": t}, "indices": i})],
    );
    let input = b.glb();
    let meshes = read(&input);
    let normals_of = |out: &[u8]| {
        let doc = json_of(out);
        (
            floats::<3>(out, attribute(&doc, 0, 0, "NORMAL").unwrap()),
            floats::<4>(out, attribute(&doc, 0, 0, "TANGENT").unwrap()),
        )
    };

    // Unmoved: the normals are the input's, bit for bit.
    let same = moved(&meshes, |p| p);
    let (normals, _) = normals_of(&rewrite(&input, &meshes, &same));
    assert!(normals.iter().all(|n| *n == authored), "{normals:?}");

    // Turned a quarter about x, (x, y, z) -> (x, -z, y): the normals turn the same way.
    let turn = |p: [f64; 3]| [p[0], -p[2], p[1]];
    let new = moved(&meshes, turn);
    let (normals, tangents) = normals_of(&rewrite(&input, &meshes, &new));
    let expected = turn([0.0, sin, cos]);
    for (n, t) in normals.iter().zip(&tangents) {
        for k in 0..3 {
            assert!(
                (f64::from(n[k]) - expected[k]).abs() < 1e-6,
                "{n:?} against {expected:?}"
            );
        }
        assert_unit([t[0], t[1], t[2]]);
        let d: f32 = (0..3).map(|k| t[k] * n[k]).sum();
        assert!(d.abs() < 1e-6 && t[0] > 0.9 && t[3] == 1.0, "{t:?} . {n:?}");
    }
}

#[test]
fn tangents_are_reorthogonalised() {
    // Gram-Schmidt, w kept as its sign.
    let t = reorthogonalised([1.0, 0.0, 1.0, -0.5], [0.0, 0.0, 1.0], None);
    assert_eq!(t, [1.0, 0.0, 0.0, -1.0]);
    // A tangent along the new normal: turned with the normal instead.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let t = reorthogonalised([1.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0], Some([0.0, 0.0, 1.0]));
    assert!((t[2] + 1.0).abs() < 1e-12 && t[3] == 1.0, "{t:?}");
    let t = reorthogonalised([0.0, 0.0, 0.0, 1.0], [s, s, 0.0], None);
    assert!(dot([t[0], t[1], t[2]], [s, s, 0.0]).abs() < 1e-12);
    assert!((norm([t[0], t[1], t[2]]) - 1.0).abs() < 1e-12);
}

/// Every shared glTF sample that reads, rewritten with positions moved by a smooth function
/// of the position (seams stay closed): `(name, path, input bytes, meshes, new positions,
/// output)`. Samples under `invalid/` whose other files are missing are left out.
pub(crate) type SampleOutput = (
    String,
    std::path::PathBuf,
    GltfMeshes,
    Vec<Vec<[f64; 3]>>,
    Vec<u8>,
);

pub(crate) fn rewritten_samples() -> Option<Vec<SampleOutput>> {
    use crate::formats::gltf::read::tests::{sample_dir, sample_files};
    let dir = sample_dir()?;
    let mut out = Vec::new();
    for (path, name, bytes, resources) in sample_files(&dir) {
        let Ok(meshes) = read_gltf(&bytes, &resources, &ReadLimits::default()) else {
            continue;
        };
        let new: Vec<Vec<[f64; 3]>> = meshes
            .meshes
            .iter()
            .map(|m| {
                let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
                for p in &m.mesh.positions {
                    for k in 0..3 {
                        lo[k] = lo[k].min(p[k]);
                        hi[k] = hi[k].max(p[k]);
                    }
                }
                let d = norm(sub(hi, lo)).max(1e-6);
                m.mesh
                    .positions
                    .iter()
                    .map(|p| [0, 1, 2].map(|k| p[k] + 0.02 * d * (7.0 * p[(k + 1) % 3] / d).sin()))
                    .collect()
            })
            .collect();
        let result = std::panic::catch_unwind(|| {
            rewrite_gltf_positions(
                &bytes,
                &resources,
                &meshes,
                &new,
                &GltfPositionsParams::default(),
            )
        })
        .unwrap_or_else(|_| panic!("{name}: rewrite_gltf_positions panicked"));
        match result {
            Ok(glb) => out.push((name, path, meshes, new, glb)),
            Err(e) if name.starts_with("invalid") => eprintln!("{name}: {e}"),
            Err(e) => panic!("{name}: {e}"),
        }
    }
    Some(out)
}

#[test]
fn shared_samples_rewrite_and_read_back() {
    let Some(outputs) = rewritten_samples() else {
        eprintln!("no shared glTF samples; skipped");
        return;
    };
    for (name, path, meshes, new, glb) in &outputs {
        assert_reads_back(glb, meshes, new);
        gltf::Gltf::from_slice_without_validation(glb).unwrap_or_else(|e| panic!("{name}: {e}"));
        let doc = json_of(glb);
        let input = std::fs::read(path).unwrap();
        let before: Value = serde_json::from_slice(split_container(&input).unwrap().json).unwrap();
        for (gm, positions) in meshes.meshes.iter().zip(new) {
            for r in &gm.primitives {
                let a = attribute(&doc, gm.mesh_index, r.primitive_index, "POSITION").unwrap();
                // A new POSITION: a new index, or the old one's index with new contents (the
                // old accessor dropped).
                assert_ne!(
                    doc["accessors"][a as usize], before["accessors"][r.position_accessor],
                    "{name}: a new POSITION"
                );
                let range = r.first_vertex..r.first_vertex + r.vertex_count;
                let mut max = [f32::NEG_INFINITY; 3];
                for p in &positions[range] {
                    for k in 0..3 {
                        max[k] = max[k].max(p[k] as f32);
                    }
                }
                assert_eq!(doc["accessors"][a as usize]["max"], json!(max), "{name}");
                if let Some(n) = attribute(&doc, gm.mesh_index, r.primitive_index, "NORMAL") {
                    let normals = floats::<3>(glb, n);
                    assert_eq!(normals.len(), r.vertex_count, "{name}");
                    normals.into_iter().for_each(assert_unit);
                }
            }
        }
    }
    assert!(outputs.len() > 20, "{} samples rewritten", outputs.len());
}

#[test]
fn a_vertex_no_face_uses_keeps_its_normal() {
    let mut b = DocBuilder::new();
    let mut positions = SQUARE.to_vec();
    positions.push([5.0, 5.0, 5.0]);
    let p = b.positions(&positions);
    let mut normals = [0.0, 0.0, 1.0].repeat(4);
    normals.extend([0.0, 1.0, 0.0]);
    let n = float_accessor(&mut b, &normals, "VEC3");
    let i = b.indices_u16(&[0, 1, 2, 0, 2, 3]);
    b.mesh(
        "square and a point",
        vec![json!({"attributes": {"POSITION": p, "NORMAL": n}, "indices": i})],
    );
    let Moved { out, .. } = rewrite_moved(&b, |q| [q[0], q[1], q[2] + 1.0]);
    let doc = json_of(&out);
    let normals = floats::<3>(&out, attribute(&doc, 0, 0, "NORMAL").unwrap());
    assert_eq!(normals[4], [0.0, 1.0, 0.0]);
    assert_eq!(normals[0], [0.0, 0.0, 1.0]);
}

use serde_json::{Value, json};

use crate::formats::gltf::container::split_container;
use crate::formats::gltf::positions::tests::{bend, json_of, moved, read, seam_doc, skinned_doc};
use crate::formats::gltf::test_docs::{DocBuilder, no_resources, square_doc};
use crate::formats::gltf::{GltfPositionsParams, rewrite_gltf_positions};

use super::*;

/// The input and its smoothing rewrite (every vertex bent).
fn rewritten(input: &[u8]) -> Vec<u8> {
    let meshes = read(input);
    let new = moved(&meshes, bend);
    rewrite_gltf_positions(
        input,
        &no_resources,
        &meshes,
        &new,
        &GltfPositionsParams::default(),
    )
    .unwrap()
}

fn count(doc: &Value, key: &str) -> usize {
    doc[key].as_array().map_or(0, Vec::len)
}

fn bin_len(glb: &[u8]) -> usize {
    split_container(glb).unwrap().bin.map_or(0, <[u8]>::len)
}

/// Every accessor and buffer view of `doc` is referenced.
fn assert_nothing_unused(doc: &Value) {
    let mut doc = doc.as_object().unwrap().clone();
    let accessors = referenced(&mut doc, accessor_references);
    assert_eq!(
        accessors,
        (0..count(&Value::Object(doc.clone()), "accessors")).collect::<Vec<_>>()
    );
    let views = referenced(&mut doc, view_references);
    assert_eq!(
        views,
        (0..count(&Value::Object(doc.clone()), "bufferViews")).collect::<Vec<_>>()
    );
}

#[test]
fn old_accessors_go_and_the_numbering_stays() {
    // Normals, tangents, UVs, a seam, a LINES primitive following the first POSITION; a skin,
    // a morph target and an animation, whose references must still be right.
    for b in [seam_doc(), skinned_doc()] {
        let input = b.glb();
        let out = rewritten(&input);
        let (before, after) = (json_of(&input), json_of(&out));
        assert_nothing_unused(&after);
        for key in ["accessors", "bufferViews"] {
            assert_eq!(count(&after, key), count(&before, key), "{key}");
        }
        for key in ["meshes", "skins", "animations", "images"] {
            assert_eq!(after[key], before[key], "{key}");
        }
        // New float data takes the old data's room.
        assert_eq!(bin_len(&out), bin_len(&input));
        gltf::Gltf::from_slice(&out).unwrap();
    }
}

#[test]
fn an_unknown_extension_keeps_the_old_accessors() {
    let mut b = square_doc();
    b.doc["extensionsUsed"] = json!(["EXT_made_up"]);
    let out = rewritten(&b.glb());
    let doc = json_of(&out);
    assert_eq!(
        count(&doc, "accessors"),
        3,
        "old POSITION, indices, new POSITION"
    );
    assert_eq!(
        doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"],
        2
    );
}

#[test]
fn an_old_accessor_something_else_uses_stays() {
    // A POINTS mesh (not smoothed) draws the square's POSITION accessor too.
    let mut b = square_doc();
    b.mesh(
        "points",
        vec![json!({"attributes": {"POSITION": 0}, "mode": 0})],
    );
    let input = b.glb();
    let out = rewritten(&input);
    let (before, doc) = (json_of(&input), json_of(&out));
    assert_eq!(count(&doc, "accessors"), 3);
    assert_eq!(doc["accessors"][0], before["accessors"][0]);
    assert_eq!(doc["meshes"][1], before["meshes"][1]);
    assert_eq!(
        doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"],
        2
    );
}

#[test]
fn an_old_accessor_without_a_place_moves_later_indices_down() {
    // Two primitives with their own NORMAL accessors over one POSITION: the rewrite writes one
    // NORMAL for both, so one old NORMAL has no replacement and goes; what follows moves down.
    let mut b = DocBuilder::new();
    let p = b.positions(&crate::formats::gltf::test_docs::SQUARE);
    let up: Vec<f32> = [0.0, 0.0, 1.0].repeat(4);
    let n0 = crate::formats::gltf::positions::tests::float_accessor(&mut b, &up, "VEC3");
    let n1 = crate::formats::gltf::positions::tests::float_accessor(&mut b, &up, "VEC3");
    let i0 = b.indices_u16(&[0, 1, 2]);
    let i1 = b.indices_u16(&[0, 2, 3]);
    b.mesh(
        "halves",
        vec![
            json!({"attributes": {"POSITION": p, "NORMAL": n0}, "indices": i0}),
            json!({"attributes": {"POSITION": p, "NORMAL": n1}, "indices": i1}),
        ],
    );
    let input = b.glb();
    let out = rewritten(&input);
    let (before, doc) = (json_of(&input), json_of(&out));
    assert_nothing_unused(&doc);
    assert_eq!(count(&doc, "accessors"), count(&before, "accessors") - 1);
    let primitives = &doc["meshes"][0]["primitives"];
    assert_eq!(
        primitives[0]["attributes"]["NORMAL"],
        primitives[1]["attributes"]["NORMAL"]
    );
    assert_eq!(primitives[0]["indices"], i0 - 1);
    assert_eq!(primitives[1]["indices"], i1 - 1);
    assert!(bin_len(&out) < bin_len(&input));
    gltf::Gltf::from_slice(&out).unwrap();
    // The indices still read as they were.
    let back = read(&out);
    assert_eq!(
        back.meshes[0].mesh.triangles,
        read(&input).meshes[0].mesh.triangles
    );
}

//! The plot's materials, variants and legend in the GLB writers' outputs, and the colours of
//! known vertices.

use serde_json::{Value, json};

use super::*;
use crate::formats::ReadLimits;
use crate::formats::gltf::container::split_container;
use crate::formats::gltf::test_docs::{SQUARE, no_resources, square_doc};
use crate::formats::gltf::{ColorBy, augment_gltf, mesh_to_glb, read_gltf};

/// A legend of the mean curvature over `range`, drawn in `colormap` with `material`.
fn style(material: PlotMaterial, colormap: Colormap, range: (f64, f64)) -> PlotStyle {
    PlotStyle {
        colormap,
        material,
        legend: Some(Legend {
            quantity: Quantity::MeanCurvature,
            range: Some(range),
        }),
    }
}

fn json_of(glb: &[u8]) -> Value {
    serde_json::from_slice(split_container(glb).unwrap().json).unwrap()
}

/// The `COLOR_0` of primitive 0 of mesh 0, read by the gltf crate (with its validation).
fn colors_of(glb: &[u8]) -> Vec<[f32; 4]> {
    let g = gltf::Gltf::from_slice(glb).unwrap();
    let doc = json_of(glb);
    let a = doc["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"]
        .as_u64()
        .unwrap();
    let accessor = g.accessors().nth(a as usize).unwrap();
    let blob = g.blob.as_deref().unwrap();
    gltf::accessor::Iter::<[f32; 4]>::new(accessor, |_| Some(blob))
        .unwrap()
        .collect()
}

/// [`square_doc`] (its primitive has the red material 0) plus a second mesh, the same square
/// without a material; the plot colours each by x: vertices 0..4 at x = 0, 1, 1, 0.
fn two_squares() -> (Vec<u8>, crate::formats::gltf::GltfMeshes, Vec<ColorBy>) {
    let mut b = square_doc();
    let p = b.positions(&SQUARE);
    let i = b.indices_u16(&[0, 1, 2, 0, 2, 3]);
    b.indexed_mesh("bare", p, i);
    let input = b.glb();
    let meshes = read_gltf(&input, &no_resources, &ReadLimits::default()).unwrap();
    let colors = meshes
        .meshes
        .iter()
        .map(|m| ColorBy {
            values: m.mesh.positions.iter().map(|p| p[0]).collect(),
            range: Some((-1.0, 1.0)),
        })
        .collect();
    (input, meshes, colors)
}

fn plot_of(material: PlotMaterial) -> Value {
    let (input, meshes, colors) = two_squares();
    let s = style(material, Colormap::CoolWarm, (-1.0, 1.0));
    let out = augment_gltf(
        &input,
        &no_resources,
        &meshes,
        &[vec![], vec![]],
        Some(&colors),
        &s,
    )
    .unwrap();
    // Vertex 1 is at x = 1, the top of the range: the map's last colour.
    let c = colors_of(&out);
    let [r, g, b] = Colormap::CoolWarm.linear(1.0);
    assert_eq!(
        c[1],
        [r, g, b, 1.0],
        "{material}: COLOR_0 is the map at the value"
    );
    let [r, g, b] = Colormap::CoolWarm.linear(0.5);
    assert_eq!(c[0], [r, g, b, 1.0], "{material}: 0 is the middle of -1..1");
    json_of(&out)
}

fn used(doc: &Value) -> Vec<&str> {
    doc["extensionsUsed"]
        .as_array()
        .map(|u| u.iter().filter_map(Value::as_str).collect())
        .unwrap_or_default()
}

/// The material is the unlit, white, untextured plot material.
fn assert_unlit_plot(doc: &Value, material: &Value) {
    let m = &doc["materials"][material.as_u64().unwrap() as usize];
    assert_eq!(m["extensions"], json!({UNLIT: {}}));
    let pbr = &m["pbrMetallicRoughness"];
    assert_eq!(pbr["baseColorFactor"], json!([1.0, 1.0, 1.0, 1.0]));
    assert!(pbr.get("baseColorTexture").is_none());
}

#[test]
fn variants_give_the_unlit_plot_and_keep_the_original_as_a_variant() {
    let doc = plot_of(PlotMaterial::Variants);
    let textured = &doc["meshes"][0]["primitives"][0];
    let bare = &doc["meshes"][1]["primitives"][0];
    assert_eq!(textured["material"], bare["material"], "one plot material");
    assert_unlit_plot(&doc, &textured["material"]);
    assert_eq!(doc["materials"][0]["name"], "red", "the original is kept");
    let plot = textured["material"].clone();
    assert_eq!(
        textured["extensions"][VARIANTS]["mappings"],
        json!([{"material": plot, "variants": [0]}, {"material": 0, "variants": [1]}])
    );
    assert!(bare.get("extensions").is_none(), "no original to map");
    assert_eq!(
        doc["extensions"][VARIANTS]["variants"],
        json!([{"name": PLOT_VARIANT}, {"name": ORIGINAL_VARIANT}])
    );
    assert_eq!(used(&doc), [UNLIT, VARIANTS]);
    assert_eq!(
        doc["asset"]["extras"][LEGEND_EXTRAS_KEY],
        json!({"quantity": "mean_curvature", "units": "1/length", "colormap": "cool_warm",
               "range": [-1.0, 1.0], "attribute": "COLOR_0"})
    );
}

#[test]
fn replace_gives_the_unlit_plot_alone() {
    let doc = plot_of(PlotMaterial::Replace);
    for m in 0..2 {
        let p = &doc["meshes"][m]["primitives"][0];
        assert_unlit_plot(&doc, &p["material"]);
        assert!(p.get("extensions").is_none());
    }
    assert!(doc.get("extensions").is_none());
    assert_eq!(used(&doc), [UNLIT]);
    assert_eq!(doc["materials"][0]["name"], "red", "left in the document");
    assert!(doc["asset"]["extras"][LEGEND_EXTRAS_KEY].is_object());
}

#[test]
fn keep_keeps_the_materials_and_lights_a_bare_primitive() {
    let doc = plot_of(PlotMaterial::Keep);
    assert_eq!(doc["meshes"][0]["primitives"][0]["material"], json!(0));
    let bare = doc["meshes"][1]["primitives"][0]["material"]
        .as_u64()
        .unwrap();
    let m = &doc["materials"][bare as usize];
    assert!(m.get("extensions").is_none(), "lit: {m}");
    assert_eq!(m["pbrMetallicRoughness"]["metallicFactor"], json!(0.0));
    assert!(doc.get("extensionsUsed").is_none());
    assert!(doc["asset"]["extras"][LEGEND_EXTRAS_KEY].is_object());
}

#[test]
fn variants_follow_the_inputs_own_and_asset_extras_are_kept() {
    let mut b = square_doc();
    b.doc["extensions"] = json!({VARIANTS: {"variants": [{"name": "red car"}]}});
    b.doc["extensionsUsed"] = json!([VARIANTS]);
    b.doc["meshes"][0]["primitives"][0]["extensions"] =
        json!({VARIANTS: {"mappings": [{"material": 0, "variants": [0]}]}});
    b.doc["asset"]["extras"] = json!({"author": "me"});
    let input = b.glb();
    let meshes = read_gltf(&input, &no_resources, &ReadLimits::default()).unwrap();
    let colors = [ColorBy {
        values: vec![0.0; 4],
        range: None,
    }];
    let s = style(PlotMaterial::Variants, Colormap::Viridis, (0.0, 1.0));
    let out = augment_gltf(&input, &no_resources, &meshes, &[vec![]], Some(&colors), &s).unwrap();
    let doc = json_of(&out);
    assert_eq!(
        doc["extensions"][VARIANTS]["variants"],
        json!([{"name": "red car"}, {"name": PLOT_VARIANT}, {"name": ORIGINAL_VARIANT}])
    );
    let plot = doc["meshes"][0]["primitives"][0]["material"].clone();
    assert_eq!(
        doc["meshes"][0]["primitives"][0]["extensions"][VARIANTS]["mappings"],
        json!([{"material": 0, "variants": [0]}, {"material": plot, "variants": [1]},
               {"material": 0, "variants": [2]}])
    );
    assert_eq!(used(&doc), [VARIANTS, UNLIT], "listed once");
    assert_eq!(doc["asset"]["extras"]["author"], "me");
    assert_eq!(
        doc["asset"]["extras"][LEGEND_EXTRAS_KEY]["colormap"],
        "viridis"
    );
}

#[test]
fn mesh_to_glb_plots_on_the_unlit_material_but_for_keep() {
    let positions: Vec<[f64; 3]> = SQUARE.iter().map(|p| p.map(f64::from)).collect();
    let color = ColorBy {
        values: vec![0.0, 1.0, 2.0, f64::NAN],
        range: Some((0.0, 2.0)),
    };
    for material in [
        PlotMaterial::Variants,
        PlotMaterial::Replace,
        PlotMaterial::Keep,
    ] {
        let mut s = style(material, Colormap::Rainbow, (0.0, 2.0));
        s.legend = Some(Legend {
            quantity: Quantity::MixedArea,
            range: Some((0.0, 2.0)),
        });
        let out = mesh_to_glb(
            &positions,
            &[[0, 1, 2], [0, 2, 3]],
            &[],
            Some(&color),
            &s,
            None,
        );
        let doc = json_of(&out);
        let m = &doc["meshes"][0]["primitives"][0]["material"];
        let unlit = doc["materials"][m.as_u64().unwrap() as usize]
            .pointer(&format!("/extensions/{UNLIT}"))
            .is_some();
        assert_eq!(unlit, material != PlotMaterial::Keep, "{material}");
        assert!(doc.get("extensions").is_none(), "{material}: no variants");
        let legend = &doc["asset"]["extras"][LEGEND_EXTRAS_KEY];
        assert_eq!(legend["units"], "length^2", "{material}");
        assert_eq!(legend["colormap"], "rainbow", "{material}");
        // MeshLab's ramp: red at the bottom, green in the middle, blue at the top.
        let c = colors_of(&out);
        assert_eq!(c[0], [1.0, 0.0, 0.0, 1.0], "{material}");
        assert_eq!(c[1], [0.0, 1.0, 0.0, 1.0], "{material}");
        assert_eq!(c[2], [0.0, 0.0, 1.0, 1.0], "{material}");
        assert_eq!(c[3][..3], crate::formats::gltf::colormap::UNDEFINED_GREY);
    }
    // Without colours (the smoothing GLB): the lit material and no legend, as before.
    let plain = mesh_to_glb(
        &positions,
        &[[0, 1, 2]],
        &[],
        None,
        &PlotStyle::default(),
        None,
    );
    let doc = json_of(&plain);
    assert!(doc["materials"][0].get("extensions").is_none());
    assert!(doc["asset"].get("extras").is_none());
}

#[test]
fn names_and_range_text() {
    for &n in PlotMaterial::NAMES {
        assert_eq!(n.parse::<PlotMaterial>().unwrap().name(), n);
    }
    assert_eq!(PlotMaterial::default(), PlotMaterial::Variants);
    let e = "unlit".parse::<PlotMaterial>().unwrap_err();
    assert_eq!(e, "expected variants, replace or keep, got 'unlit'");
    assert_eq!(range_text((-0.5, 2.0)), "-0.5,2");
    assert_eq!(range_text((3.0, -1e-9)), "3,-0.000000001");
}

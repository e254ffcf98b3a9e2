//! How a curvature plot is drawn and labelled: the material its primitives get
//! ([`PlotMaterial`]), the colormap, and the legend ([`Legend`]) that travels with it in the
//! asset's `extras` (and, on HTTP, in the `Beltrami-Plot-*` response headers).
//!
//! glTF multiplies `COLOR_0` by the material's base colour and its texture, so a textured
//! model's plot would show the texture tinted. The plot material is unlit
//! (`KHR_materials_unlit`), white and untextured: a viewer shows `COLOR_0` as it is.

use serde_json::{Value, json};

use crate::engine::options::named_options;
use crate::formats::Quantity;
use crate::formats::gltf::builder::Builder;
use crate::formats::gltf::colormap::Colormap;

pub(crate) const UNLIT: &str = "KHR_materials_unlit";
pub(crate) const VARIANTS: &str = "KHR_materials_variants";

/// The key of the legend in the asset's `extras`.
pub const LEGEND_EXTRAS_KEY: &str = "beltrami_plot";

/// The names of the [`VARIANTS`] a plot adds: the plot (the default material) and the
/// original materials.
pub const PLOT_VARIANT: &str = "curvature plot";
pub const ORIGINAL_VARIANT: &str = "original";

/// What the plotted primitives' materials become (`?plot_material=`, `--plot-material`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum PlotMaterial {
    /// Every plotted primitive gets the unlit plot material; a primitive that had a material
    /// keeps it as the `original` variant of `KHR_materials_variants` (the plot is the
    /// `curvature plot` variant and the default).
    #[default]
    Variants,
    /// Every plotted primitive gets the unlit plot material; the original materials stay in
    /// the document, unreferenced.
    Replace,
    /// The materials stay as they are (a textured or coloured material tints the plot); a
    /// primitive without one gets a white, non-metallic, lit material.
    Keep,
}

named_options!(PlotMaterial {
    Variants => "variants",
    Replace => "replace",
    Keep => "keep",
});

/// What the colours of a plot mean: the quantity and the value range its colormap spans.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Legend {
    pub quantity: Quantity,
    /// The values at the map's first and last colour (`lo > hi` for a reversed range); `None`
    /// when no vertex has a defined value (every vertex grey).
    pub range: Option<(f64, f64)>,
}

/// How a plot is drawn: its colormap, its material rule and the legend it carries.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlotStyle {
    pub colormap: Colormap,
    pub material: PlotMaterial,
    /// Written into `asset.extras.beltrami_plot` when given.
    pub legend: Option<Legend>,
}

impl PlotStyle {
    /// The legend as JSON: `{"quantity", "units", "colormap", "range": [lo, hi] or null,
    /// "attribute": "COLOR_0"}`; `None` without a legend.
    pub fn legend_json(&self) -> Option<Value> {
        let legend = self.legend?;
        Some(json!({
            "quantity": legend.quantity.name(),
            "units": legend.quantity.units(),
            "colormap": self.colormap.name(),
            "range": legend.range.map(|(lo, hi)| [lo, hi]),
            "attribute": "COLOR_0",
        }))
    }

    /// Writes the legend into the asset's `extras` (kept: any other member there). An asset
    /// `extras` that is not an object is left alone and gets no legend.
    pub(crate) fn write_legend(&self, out: &mut Builder) {
        let Some(legend) = self.legend_json() else {
            return;
        };
        let asset = out.doc.entry("asset").or_insert_with(|| json!({}));
        let Some(asset) = asset.as_object_mut() else {
            return;
        };
        let extras = asset.entry("extras").or_insert_with(|| json!({}));
        if let Some(extras) = extras.as_object_mut() {
            extras.insert(LEGEND_EXTRAS_KEY.into(), legend);
        }
    }
}

/// A range as the `Beltrami-Plot-Range` header and `?color_range=` write it: `lo,hi` with each
/// number in its shortest round-trip form.
pub fn range_text((lo, hi): (f64, f64)) -> String {
    format!("{lo},{hi}")
}

/// Sets the material of primitive `p` of mesh `m` by `style`'s rule (see [`PlotMaterial`]);
/// `plot` holds the one plot material made so far (unlit, or the lit one for `keep`) and
/// `variant_base` the index of the plot's variants once a primitive has mapped its original
/// material.
pub(crate) fn set_plot_material(
    out: &mut Builder,
    (m, p): (usize, usize),
    style: &PlotStyle,
    plot: &mut Option<usize>,
    variant_base: &mut Option<usize>,
) {
    let original = out.doc["meshes"][m]["primitives"][p]
        .get("material")
        .and_then(Value::as_u64);
    let material = match style.material {
        PlotMaterial::Keep if original.is_some() => return,
        _ => *plot.get_or_insert_with(|| new_plot_material(out, style)),
    };
    out.doc["meshes"][m]["primitives"][p]["material"] = json!(material);
    let Some(original) = original.filter(|_| style.material == PlotMaterial::Variants) else {
        return;
    };
    if !out.doc["meshes"][m]["primitives"][p]
        .get("extensions")
        .is_none_or(Value::is_object)
    {
        return; // not a valid primitive: no mapping
    }
    let base = *variant_base.get_or_insert_with(|| add_plot_variants(&mut out.doc));
    let primitive = out.doc["meshes"][m]["primitives"][p]
        .as_object_mut()
        .expect("a primitive object: it has attributes");
    let extensions = primitive
        .entry("extensions")
        .or_insert_with(|| json!({}))
        .as_object_mut()
        .expect("checked above");
    let mapping = extensions
        .entry(VARIANTS)
        .or_insert_with(|| json!({"mappings": []}));
    if let Some(mappings) = mapping.get_mut("mappings").and_then(Value::as_array_mut) {
        mappings.push(json!({"material": material, "variants": [base]}));
        mappings.push(json!({"material": original, "variants": [base + 1]}));
    }
}

/// Appends the [`PLOT_VARIANT`] and [`ORIGINAL_VARIANT`] to the document's variants (after any
/// it has) and lists the extension as used; returns the plot variant's index.
fn add_plot_variants(doc: &mut serde_json::Map<String, Value>) -> usize {
    let extensions = doc.entry("extensions").or_insert_with(|| json!({}));
    if !extensions.is_object() {
        *extensions = json!({});
    }
    let root = extensions
        .as_object_mut()
        .expect("an object")
        .entry(VARIANTS)
        .or_insert_with(|| json!({"variants": []}));
    if !root.get("variants").is_some_and(Value::is_array) {
        root["variants"] = json!([]);
    }
    let variants = root["variants"].as_array_mut().expect("an array");
    let base = variants.len();
    variants.push(json!({"name": PLOT_VARIANT}));
    variants.push(json!({"name": ORIGINAL_VARIANT}));
    add_extension_used(doc, VARIANTS);
    base
}

/// The plot material: unlit (`KHR_materials_unlit`, listed in `extensionsUsed`), white,
/// untextured, double-sided, so that a viewer shows `COLOR_0` as it is. Its PBR fallback (for
/// viewers without the extension) is the lit [`Builder::plot_material`]'s: non-metallic, as
/// the extension's spec advises.
pub(crate) fn unlit_plot_material(out: &mut Builder) -> usize {
    add_extension_used(&mut out.doc, UNLIT);
    out.push(
        "materials",
        json!({
            "name": "beltrami curvature plot (unlit)",
            "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.8},
            "doubleSided": true,
            "extensions": {UNLIT: {}},
        }),
    )
}

/// The material of a plotted primitive made by [`crate::formats::gltf::mesh_to_glb`] (no
/// original to keep): the lit one for [`PlotMaterial::Keep`], else the unlit one.
pub(crate) fn new_plot_material(out: &mut Builder, style: &PlotStyle) -> usize {
    match style.material {
        PlotMaterial::Keep => out.plot_material(),
        PlotMaterial::Replace | PlotMaterial::Variants => unlit_plot_material(out),
    }
}

/// Lists `name` in `extensionsUsed` once.
pub(crate) fn add_extension_used(doc: &mut serde_json::Map<String, Value>, name: &str) {
    let used = doc.entry("extensionsUsed").or_insert_with(|| json!([]));
    if !used.is_array() {
        *used = json!([]);
    }
    let used = used.as_array_mut().expect("an array");
    if !used.iter().any(|u| u == name) {
        used.push(json!(name));
    }
}

#[cfg(test)]
mod tests;

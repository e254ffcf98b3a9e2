//! What a smoothing rewrite leaves behind ([`drop_replaced`]): the old POSITION, NORMAL and
//! TANGENT accessors that no primitive uses any more, their buffer views and their bytes (what
//! the Khronos validator reports as `UNUSED_OBJECT`), dropped when nothing else refers to them.
//!
//! An old accessor goes only if no reference this code knows names it any more: primitive
//! attributes, indices and morph targets, skins' `inverseBindMatrices`, animation samplers,
//! `EXT_mesh_gpu_instancing` attributes. Its replacement takes its place (its index), so the
//! document keeps its numbering: an input whose every replaced accessor goes comes back with
//! the same accessor and buffer view indices, only their contents new. A buffer view goes (or
//! takes its replacement's place) when no accessor (sparse parts included), image or
//! `KHR_draco_mesh_compression` object refers to it any more, and its bytes go when no
//! remaining view (or `EXT_meshopt_compression` data) overlaps them. Where an old object has
//! no replacement to take its place, later indices move down, everywhere they are known.
//!
//! Other extensions may refer to accessors or buffer views in ways this code cannot know, so a
//! document that declares any extension outside [`KNOWN_EXTENSIONS`] in `extensionsUsed` keeps
//! every old accessor (unused). Removed byte ranges are shrunk to 4-byte boundaries, so every
//! remaining offset keeps its alignment.

use serde_json::{Map, Value, json};

use crate::formats::gltf::builder::Builder;

/// Extensions whose references to accessors and buffer views are the ones walked here (or
/// that have none: materials, textures, lights, quantization, variants).
pub const KNOWN_EXTENSIONS: &[&str] = &[
    "EXT_mesh_gpu_instancing",
    "EXT_meshopt_compression",
    "EXT_texture_avif",
    "EXT_texture_webp",
    "KHR_animation_pointer",
    "KHR_draco_mesh_compression",
    "KHR_lights_punctual",
    "KHR_materials_anisotropy",
    "KHR_materials_clearcoat",
    "KHR_materials_diffuse_transmission",
    "KHR_materials_dispersion",
    "KHR_materials_emissive_strength",
    "KHR_materials_ior",
    "KHR_materials_iridescence",
    "KHR_materials_pbrSpecularGlossiness",
    "KHR_materials_sheen",
    "KHR_materials_specular",
    "KHR_materials_transmission",
    "KHR_materials_unlit",
    "KHR_materials_variants",
    "KHR_materials_volume",
    "KHR_mesh_quantization",
    "KHR_meshopt_compression",
    "KHR_texture_basisu",
    "KHR_texture_transform",
    "KHR_xmp_json_ld",
];

const MESHOPT_EXTENSIONS: [&str; 2] = ["EXT_meshopt_compression", "KHR_meshopt_compression"];

/// The length of array `key` (0 if absent).
fn count(doc: &Map<String, Value>, key: &str) -> usize {
    doc.get(key).and_then(Value::as_array).map_or(0, Vec::len)
}

/// The objects of array `key` (none if absent).
fn objects<'a>(doc: &'a mut Map<String, Value>, key: &str) -> impl Iterator<Item = &'a mut Value> {
    doc.get_mut(key)
        .and_then(Value::as_array_mut)
        .into_iter()
        .flatten()
}

/// The items of an object's array member `key` (none if absent).
fn items<'a>(object: &'a mut Value, key: &str) -> impl Iterator<Item = &'a mut Value> {
    object
        .get_mut(key)
        .and_then(Value::as_array_mut)
        .into_iter()
        .flatten()
}

/// Every primitive of every mesh.
fn primitives(doc: &mut Map<String, Value>) -> impl Iterator<Item = &mut Value> {
    objects(doc, "meshes").flat_map(|mesh| items(mesh, "primitives"))
}

/// A visitor of references (JSON numbers naming an accessor or a buffer view).
type Visit<'a> = &'a mut dyn FnMut(&mut Value);

/// Calls `f` on the members of `object` at these JSON pointers that are present.
fn visit(object: &mut Value, pointers: &[&str], f: Visit<'_>) {
    for pointer in pointers {
        if let Some(v) = object.pointer_mut(pointer) {
            f(v);
        }
    }
}

/// Calls `f` on every value of an object (the attribute maps).
fn each_value(object: Option<&mut Value>, f: Visit<'_>) {
    if let Some(map) = object.and_then(Value::as_object_mut) {
        map.values_mut().for_each(f);
    }
}

/// Calls `f` on every reference to an accessor known here.
fn accessor_references(doc: &mut Map<String, Value>, f: Visit<'_>) {
    for primitive in primitives(doc) {
        each_value(primitive.get_mut("attributes"), f);
        visit(primitive, &["/indices"], f);
        for target in items(primitive, "targets") {
            each_value(Some(target), f);
        }
    }
    for skin in objects(doc, "skins") {
        visit(skin, &["/inverseBindMatrices"], f);
    }
    for animation in objects(doc, "animations") {
        for sampler in items(animation, "samplers") {
            visit(sampler, &["/input", "/output"], f);
        }
    }
    for node in objects(doc, "nodes") {
        each_value(
            node.pointer_mut("/extensions/EXT_mesh_gpu_instancing/attributes"),
            f,
        );
    }
}

/// Where an accessor names its buffer views.
const ACCESSOR_VIEWS: [&str; 3] = [
    "/bufferView",
    "/sparse/indices/bufferView",
    "/sparse/values/bufferView",
];

/// Calls `f` on every reference to a buffer view known here.
fn view_references(doc: &mut Map<String, Value>, f: Visit<'_>) {
    for accessor in objects(doc, "accessors") {
        visit(accessor, &ACCESSOR_VIEWS, f);
    }
    for image in objects(doc, "images") {
        visit(image, &["/bufferView"], f);
    }
    for primitive in primitives(doc) {
        visit(
            primitive,
            &["/extensions/KHR_draco_mesh_compression/bufferView"],
            f,
        );
    }
}

/// [`accessor_references`] or [`view_references`].
type Walk = fn(&mut Map<String, Value>, Visit<'_>);

/// The indices that `walk` finds referenced.
fn referenced(doc: &mut Map<String, Value>, walk: Walk) -> Vec<usize> {
    let mut found = Vec::new();
    walk(doc, &mut |v: &mut Value| {
        if let Some(i) = v.as_u64() {
            found.push(i as usize);
        }
    });
    found.sort_unstable();
    found.dedup();
    found
}

/// Rebuilds array `key`: entry `from` moves into slot `slot` for every `(slot, from)` of
/// `fills` (the slot's own entry, unreferenced, is discarded and `from`'s place emptied), the
/// other entries of `dropped` go, and every reference `walk` finds is renumbered.
fn relocate(
    doc: &mut Map<String, Value>,
    key: &str,
    fills: &[(usize, usize)],
    dropped: &[usize],
    walk: Walk,
) {
    let removed: Vec<usize> = dropped
        .iter()
        .copied()
        .filter(|d| !fills.iter().any(|&(slot, _)| slot == *d))
        .collect();
    let Some(Value::Array(list)) = doc.get_mut(key).map(std::mem::take) else {
        return;
    };
    let mut new_index = vec![None; list.len()];
    let mut moved: Vec<Option<Value>> = list.into_iter().map(Some).collect();
    let mut kept = Vec::with_capacity(moved.len());
    for i in 0..moved.len() {
        if removed.contains(&i) || fills.iter().any(|&(_, from)| from == i) {
            continue;
        }
        let from = fills
            .iter()
            .find(|&&(slot, _)| slot == i)
            .map_or(i, |&(_, from)| from);
        new_index[from] = Some(kept.len());
        kept.push(moved[from].take().expect("each entry moves once"));
    }
    doc.insert(key.into(), Value::Array(kept));
    walk(doc, &mut |v: &mut Value| {
        if let Some(i) = v
            .as_u64()
            .and_then(|i| new_index.get(i as usize).copied().flatten())
        {
            *v = json!(i);
        }
    });
}

/// Whether the document declares only extensions in [`KNOWN_EXTENSIONS`].
pub(crate) fn only_known_extensions(doc: &Map<String, Value>) -> bool {
    doc.get("extensionsUsed")
        .and_then(Value::as_array)
        .into_iter()
        .flatten()
        .all(|e| e.as_str().is_some_and(|e| KNOWN_EXTENSIONS.contains(&e)))
}

/// `[offset, offset + length)` of an object with `buffer` 0 (a view, a meshopt object).
fn merged_range(object: &Value) -> Option<(usize, usize)> {
    if object.get("buffer")?.as_u64()? != 0 {
        return None;
    }
    let offset = object
        .get("byteOffset")
        .and_then(Value::as_u64)
        .unwrap_or(0) as usize;
    let length = object.get("byteLength")?.as_u64()? as usize;
    Some((offset, offset + length))
}

/// The `EXT_meshopt_compression` (or `KHR_`) objects of every view: their compressed data
/// has a range of its own in the merged buffer.
fn meshopt_objects(doc: &mut Map<String, Value>) -> Vec<&mut Value> {
    objects(doc, "bufferViews")
        .filter_map(|view| view.get_mut("extensions").and_then(Value::as_object_mut))
        .flat_map(|extensions| {
            extensions
                .iter_mut()
                .filter(|(name, _)| MESHOPT_EXTENSIONS.contains(&name.as_str()))
                .map(|(_, e)| e)
        })
        .collect()
}

/// The buffer views an accessor reads (its own and its sparse parts').
fn views_of(accessor: &Value) -> Vec<usize> {
    ACCESSOR_VIEWS
        .iter()
        .filter_map(|p| accessor.pointer(p).and_then(Value::as_u64))
        .map(|v| v as usize)
        .collect()
}

/// `(slot, from)` pairs: each `old` of `replacements` in `droppable` takes its first `new`
/// not already placed.
fn fills(replacements: &[(usize, usize)], droppable: &[usize]) -> Vec<(usize, usize)> {
    let mut fills: Vec<(usize, usize)> = Vec::new();
    for &(old, new) in replacements {
        if droppable.contains(&old) && !fills.iter().any(|&(slot, from)| slot == old || from == new)
        {
            fills.push((old, new));
        }
    }
    fills
}

/// Drops the old accessors of `replacements` (`(old, new)` pairs) that nothing refers to any
/// more, each replaced in place by its new one, then the buffer views and bytes only they
/// used (see the module docs). Returns how many old accessors went.
pub(crate) fn drop_replaced(out: &mut Builder, replacements: &[(usize, usize)]) -> usize {
    if !only_known_extensions(&out.doc) {
        return 0;
    }
    let accessor_count = count(&out.doc, "accessors");
    let used = referenced(&mut out.doc, accessor_references);
    let mut droppable: Vec<usize> = replacements
        .iter()
        .map(|&(old, _)| old)
        .filter(|&a| a < accessor_count && used.binary_search(&a).is_err())
        .collect();
    droppable.sort_unstable();
    droppable.dedup();
    if droppable.is_empty() {
        return 0;
    }
    let accessor_fills = fills(replacements, &droppable);
    // Old view -> the new accessor's view that may take its place.
    let mut view_replacements: Vec<(usize, usize)> = Vec::new();
    let mut old_views: Vec<usize> = Vec::new();
    for &a in &droppable {
        let views = views_of(&out.doc["accessors"][a]);
        if let Some(&(_, new)) = accessor_fills.iter().find(|&&(slot, _)| slot == a)
            && let (Some(&old_view), Some(&new_view)) =
                (views.first(), views_of(&out.doc["accessors"][new]).first())
        {
            view_replacements.push((old_view, new_view));
        }
        old_views.extend(views);
    }
    relocate(
        &mut out.doc,
        "accessors",
        &accessor_fills,
        &droppable,
        accessor_references,
    );

    let view_count = count(&out.doc, "bufferViews");
    let used = referenced(&mut out.doc, view_references);
    let mut views: Vec<usize> = old_views
        .into_iter()
        .filter(|v| *v < view_count && used.binary_search(v).is_err())
        .collect();
    views.sort_unstable();
    views.dedup();
    let dropped_ranges: Vec<(usize, usize)> = views
        .iter()
        .filter_map(|&v| merged_range(&out.doc["bufferViews"][v]))
        .collect();
    let view_fills = fills(&view_replacements, &views);
    relocate(
        &mut out.doc,
        "bufferViews",
        &view_fills,
        &views,
        view_references,
    );
    drop_bytes(out, &dropped_ranges);
    droppable.len()
}

/// Removes from the merged buffer the 4-byte aligned inside of every range in `dropped` that no
/// remaining view or meshopt object overlaps, and moves every later offset back.
fn drop_bytes(out: &mut Builder, dropped: &[(usize, usize)]) {
    let mut kept: Vec<(usize, usize)> = objects(&mut out.doc, "bufferViews")
        .filter_map(|v| merged_range(v))
        .collect();
    kept.extend(
        meshopt_objects(&mut out.doc)
            .into_iter()
            .filter_map(|e| merged_range(e)),
    );
    let mut cuts: Vec<(usize, usize)> = dropped
        .iter()
        .map(|&(a, b)| (a.next_multiple_of(4), b.min(out.bin.len()) / 4 * 4))
        .filter(|&(a, b)| a < b)
        .filter(|&(a, b)| kept.iter().all(|&(c, d)| d <= a || b <= c))
        .collect();
    cuts.sort_unstable();
    // Merge touching or overlapping cuts (views may overlap one another).
    let mut merged: Vec<(usize, usize)> = Vec::new();
    for (a, b) in cuts {
        match merged.last_mut() {
            Some(last) if a <= last.1 => last.1 = last.1.max(b),
            _ => merged.push((a, b)),
        }
    }
    if merged.is_empty() {
        return;
    }
    let mut bin = Vec::with_capacity(out.bin.len());
    let mut copied = 0;
    for &(a, b) in &merged {
        bin.extend_from_slice(&out.bin[copied..a]);
        copied = b;
    }
    bin.extend_from_slice(&out.bin[copied..]);
    out.bin = bin;
    let moved = |offset: usize| {
        offset
            - merged
                .iter()
                .filter(|&&(_, b)| b <= offset)
                .map(|&(a, b)| b - a)
                .sum::<usize>()
    };
    let shift = |object: &mut Value| {
        if merged_range(object).is_some() {
            let offset = object
                .get("byteOffset")
                .and_then(Value::as_u64)
                .unwrap_or(0) as usize;
            object["byteOffset"] = json!(moved(offset));
        }
    };
    for e in meshopt_objects(&mut out.doc) {
        shift(e);
    }
    for v in objects(&mut out.doc, "bufferViews") {
        shift(v);
    }
}

#[cfg(test)]
mod tests;

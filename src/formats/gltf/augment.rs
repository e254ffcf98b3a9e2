//! The curvature plot of a glTF input: the client's own glTF with per-vertex results added
//! ([`augment_gltf`]; meshes from other formats get a minimal GLB,
//! [`crate::formats::gltf::minimal`]; the colours are [`crate::formats::gltf::colormap`]'s).
//!
//! What [`augment_gltf`] writes: a GLB holding the input document unchanged — scenes, nodes,
//! meshes, materials, textures, images, samplers, skins, animations, morph targets, cameras,
//! extensions, extras and `extensionsUsed`/`extensionsRequired` (so a file that required
//! `KHR_mesh_quantization` still does) — with these differences:
//! - every buffer that has data (GLB BIN chunk, `data:` URI, uploaded file) is copied into the
//!   one GLB binary buffer (4-byte aligned, so every accessor keeps its alignment) and every
//!   buffer view is re-pointed (`EXT_meshopt_compression` views too). Buffers without any data
//!   (meshopt fallback buffers without `uri`) are kept as they are, after buffer 0;
//! - images with a `data:` URI or an uploaded `uri` are embedded the same way (`bufferView` +
//!   `mimeType`, taken from the image, else sniffed from the bytes; an image of unknown type
//!   keeps its `uri`). An image whose file was not uploaded becomes a 1 x 1 white PNG (so the
//!   GLB is self-contained and valid, and the colours show unmodulated), its `uri` kept in
//!   the image's `extras` as `beltrami_missing_uri`, and the list of such URIs in
//!   `asset.extras.beltrami_missing_images` ([`missing_image_uris`]: what the service's
//!   `Beltrami-Missing-Images` header lists);
//! - every triangle primitive read by [`read_gltf`](crate::formats::gltf::read_gltf) gets,
//!   per [`VertexAttribute`], a FLOAT SCALAR or VEC3 accessor of that name (an `_` is put in
//!   front of names that lack one: glTF application-specific semantics must start with `_`);
//!   an attribute of the same name already there is replaced. Primitives sharing a POSITION
//!   accessor share these accessors too;
//! - with `color`, every such primitive gets `COLOR_0` (FLOAT VEC4, linear RGB, alpha 1) from
//!   the [`PlotStyle`]'s colormap, replacing any `COLOR_0` it had, and a material by its
//!   [`PlotMaterial`](crate::formats::gltf::PlotMaterial) rule: `variants` (the default) gives it
//!   the unlit plot material (`KHR_materials_unlit`, white, untextured) and keeps a material it
//!   had as the `original` variant of `KHR_materials_variants` (after any variants the input
//!   has); `replace` gives it the unlit plot material alone; `keep` keeps its material (so a
//!   coloured or textured material tints the plot) and gives a primitive without one a plain
//!   lit material (white, non-metallic, double-sided), since glTF's default material is fully
//!   metallic, which renders vertex colours nearly black. The style's legend (quantity, units,
//!   colormap, range) goes into `asset.extras.beltrami_plot`;
//! - the JSON is re-serialised: key order and number formatting may differ from the input
//!   (serde_json), values do not (f64 parsing is best-effort: at most one ulp of an f64, far
//!   below the f32 precision glTF uses).
//!
//! Undefined values (NaN or infinite): glTF forbids NaN and infinity in accessors (the Khronos
//! validator reports `ACCESSOR_INVALID_FLOAT` as an error), so they are written as `0.0`, and
//! an attribute that has any undefined vertex in a mesh gets a companion `<NAME>_VALID`
//! accessor on every primitive of that mesh: UNSIGNED_BYTE SCALAR, `1` where all components
//! of the vertex are defined, `0` where not, stored with `byteStride` 4 because vertex
//! attribute elements must be 4-byte aligned. Attributes without undefined vertices get none.
//! Undefined vertices are neutral grey in `COLOR_0`.
//!
//! Colormaps ([`Colormap`](crate::formats::gltf::Colormap)): viridis, cividis, cool to warm,
//! MeshLab's rainbow, interpolated linearly in sRGB and converted to linear RGB as glTF
//! requires for `COLOR_0`. The value range is [`ColorBy::range`] when given (a reversed range
//! reverses the map), else the 2nd to 98th percentile of the defined values
//! ([`color_range`](crate::formats::gltf::color_range)); a job gives every mesh the range of
//! its legend ([`plot_range`](crate::formats::gltf::plot_range): symmetric about 0 for a
//! signed quantity). Values outside the range get the end colours; equal ends give every
//! defined vertex the middle colour.

use serde_json::{Map, Value, json};

use crate::formats::gltf::GltfMeshes;
use crate::formats::gltf::builder::{Builder, Semantics};
use crate::formats::gltf::colormap::{ColorBy, VertexAttribute, vertex_colors};
use crate::formats::gltf::container::{
    Container, decode_data_uri, load_buffer, lookup_resource, sniff_image_mime_type,
    split_container,
};
use crate::formats::gltf::plot::{PlotStyle, set_plot_material};
use crate::formats::{MeshFormat, ReadError, ReadErrorKind};

const MESHOPT_EXTENSIONS: [&str; 2] = ["EXT_meshopt_compression", "KHR_meshopt_compression"];

/// A 1 x 1 white PNG, standing in for images that were not uploaded.
pub const WHITE_PNG: [u8; 69] = [
    0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x00, 0x0d, 0x49, 0x48, 0x44, 0x52,
    0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x01, 0x08, 0x02, 0x00, 0x00, 0x00, 0x90, 0x77, 0x53,
    0xde, 0x00, 0x00, 0x00, 0x0c, 0x49, 0x44, 0x41, 0x54, 0x78, 0xda, 0x63, 0xf8, 0xff, 0xff, 0x3f,
    0x00, 0x05, 0xfe, 0x02, 0xfe, 0x33, 0x12, 0x95, 0x14, 0x00, 0x00, 0x00, 0x00, 0x49, 0x45, 0x4e,
    0x44, 0xae, 0x42, 0x60, 0x82,
];

fn syntax(format: MeshFormat, message: String) -> ReadError {
    ReadError {
        format,
        kind: ReadErrorKind::Syntax,
        location: None,
        message,
    }
}

fn too_large(format: MeshFormat) -> ReadError {
    ReadError {
        format,
        kind: ReadErrorKind::TooLarge {
            limit: u32::MAX as usize,
        },
        location: None,
        message: "the output would exceed the 4 GiB a GLB file can hold".into(),
    }
}

/// Where each input buffer went: `Some(offset)` into the merged buffer 0, or `None` with its
/// new index among the kept buffers without data.
struct BufferMap {
    merged_offset: Vec<Option<u64>>,
    kept_index: Vec<usize>,
}

impl BufferMap {
    /// Re-points an object with `buffer` and `byteOffset` (a buffer view or a meshopt
    /// extension object).
    fn remap(&self, object: &mut Value, format: MeshFormat, what: &str) -> Result<(), ReadError> {
        let b = object
            .get("buffer")
            .and_then(Value::as_u64)
            .and_then(|b| usize::try_from(b).ok())
            .filter(|&b| b < self.merged_offset.len())
            .ok_or_else(|| {
                syntax(
                    format,
                    format!(
                        "{what} refers to buffer {}, which does not exist",
                        object.get("buffer").unwrap_or(&Value::Null)
                    ),
                )
            })?;
        match self.merged_offset[b] {
            Some(base) => {
                let offset = object
                    .get("byteOffset")
                    .and_then(Value::as_u64)
                    .unwrap_or(0);
                object["buffer"] = json!(0);
                object["byteOffset"] = json!(base + offset);
            }
            None => object["buffer"] = json!(self.kept_index[b]),
        }
        Ok(())
    }
}

/// Copies every buffer with data into `out.bin`, re-points the buffer views, and leaves in
/// `out.doc["buffers"]` the kept buffers without data (buffer 0 is added by the caller).
fn merge_buffers(
    out: &mut Builder,
    container: &Container,
    resources: &dyn Fn(&str) -> Option<Vec<u8>>,
) -> Result<(), ReadError> {
    let format = container.format;
    let buffers = match out.doc.remove("buffers") {
        None => Vec::new(),
        Some(Value::Array(b)) => b,
        Some(_) => return Err(syntax(format, "'buffers' is not an array".into())),
    };
    let mut map = BufferMap {
        merged_offset: vec![None; buffers.len()],
        kept_index: vec![0; buffers.len()],
    };
    let mut kept = Vec::new();
    for (i, buffer) in buffers.into_iter().enumerate() {
        let uri = match buffer.get("uri") {
            None => None,
            Some(Value::String(s)) => Some(s.as_str()),
            Some(_) => {
                return Err(syntax(
                    format,
                    format!("buffer {i} has a uri that is not a string"),
                ));
            }
        };
        let byte_length = buffer
            .get("byteLength")
            .and_then(Value::as_u64)
            .ok_or_else(|| syntax(format, format!("buffer {i} has no valid byteLength")))?;
        match load_buffer(container, i, uri, byte_length, resources)? {
            Some(data) => map.merged_offset[i] = Some(out.append(&data) as u64),
            None => {
                kept.push(buffer);
                map.kept_index[i] = kept.len(); // after the merged buffer 0
            }
        }
    }
    for (v, view) in out.array("bufferViews").iter_mut().enumerate() {
        map.remap(view, format, &format!("bufferView {v}"))?;
        for ext in MESHOPT_EXTENSIONS {
            if let Some(e) = view.pointer_mut(&format!("/extensions/{ext}")) {
                map.remap(e, format, &format!("bufferView {v} ({ext})"))?;
            }
        }
    }
    out.doc.insert("buffers".into(), Value::Array(kept));
    Ok(())
}

/// Embeds images given by `data:` URIs or uploaded files whose media type is known.
fn embed_images(
    out: &mut Builder,
    format: MeshFormat,
    resources: &dyn Fn(&str) -> Option<Vec<u8>>,
) -> Result<(), ReadError> {
    let image_count = out
        .doc
        .get("images")
        .and_then(Value::as_array)
        .map_or(0, Vec::len);
    let mut missing: Vec<String> = Vec::new();
    for k in 0..image_count {
        let image = &out.doc["images"][k];
        let Some(uri) = image.get("uri").and_then(Value::as_str) else {
            continue;
        };
        let (data, uri_mime) = match decode_data_uri(uri) {
            Some(Ok(d)) => (d.data, d.mime_type),
            Some(Err(why)) => return Err(syntax(format, format!("image {k}: {why}"))),
            None => match lookup_resource(uri, resources) {
                Some(data) => (data, None),
                None => {
                    // Not uploaded: a white placeholder keeps the GLB self-contained and valid
                    // (and shows the vertex colours unmodulated); the uri goes into extras.
                    let uri = uri.to_string();
                    let image = embed_image(out, k, &WHITE_PNG, "image/png");
                    let extras = image.entry("extras").or_insert_with(|| json!({}));
                    if let Some(extras) = extras.as_object_mut() {
                        extras.insert("beltrami_missing_uri".into(), json!(uri));
                    }
                    if !missing.contains(&uri) {
                        missing.push(uri);
                    }
                    continue;
                }
            },
        };
        let mime = image
            .get("mimeType")
            .and_then(Value::as_str)
            .map(str::to_string)
            .or_else(|| sniff_image_mime_type(&data).map(str::to_string))
            .or(uri_mime.filter(|m| m.starts_with("image/")));
        let Some(mime) = mime else {
            continue; // unknown media type: an embedded image needs one, keep the uri
        };
        embed_image(out, k, &data, &mime);
    }
    if !missing.is_empty() {
        let asset = out.doc.entry("asset").or_insert_with(|| json!({}));
        if let Some(asset) = asset.as_object_mut() {
            let extras = asset.entry("extras").or_insert_with(|| json!({}));
            if let Some(extras) = extras.as_object_mut() {
                extras.insert(MISSING_IMAGES_EXTRAS_KEY.into(), json!(missing));
            }
        }
    }
    Ok(())
}

/// The `asset.extras` member listing the URIs of images that were not uploaded.
pub const MISSING_IMAGES_EXTRAS_KEY: &str = "beltrami_missing_images";

/// The `uri`s of the document's images that are neither `data:` URIs nor in `resources`, in
/// image order without repeats: the images a GLB result holds a 1 x 1 white PNG in place of.
/// Empty for a document that cannot be parsed (its reading reports that).
pub fn missing_image_uris(
    document_bytes: &[u8],
    resources: &dyn Fn(&str) -> Option<Vec<u8>>,
) -> Vec<String> {
    let Ok(container) = split_container(document_bytes) else {
        return Vec::new();
    };
    let Ok(doc) = serde_json::from_slice::<Value>(container.json) else {
        return Vec::new();
    };
    let mut missing: Vec<String> = Vec::new();
    for image in doc["images"].as_array().into_iter().flatten() {
        let Some(uri) = image.get("uri").and_then(Value::as_str) else {
            continue;
        };
        if decode_data_uri(uri).is_none()
            && lookup_resource(uri, resources).is_none()
            && !missing.iter().any(|m| m == uri)
        {
            missing.push(uri.to_string());
        }
    }
    missing
}

/// Moves image `k`'s bytes into the binary buffer: `data` becomes a new buffer view that
/// replaces the image's `uri`, with `mime` as its `mimeType`. Returns the image object.
fn embed_image<'a>(
    out: &'a mut Builder,
    k: usize,
    data: &[u8],
    mime: &str,
) -> &'a mut Map<String, Value> {
    let view = out.view(data, None, None);
    let image = out.doc["images"][k]
        .as_object_mut()
        .expect("an image object");
    image.remove("uri");
    image.insert("bufferView".into(), json!(view));
    image.insert("mimeType".into(), json!(mime));
    image
}

/// Checks the per-mesh inputs against `meshes`; panics on a mismatch (a caller bug).
fn check_inputs(
    meshes: &GltfMeshes,
    attributes_per_mesh: &[Vec<VertexAttribute>],
    color: Option<&[ColorBy]>,
) {
    assert_eq!(
        attributes_per_mesh.len(),
        meshes.meshes.len(),
        "augment_gltf: one attribute list per GltfMesh"
    );
    if let Some(c) = color {
        assert_eq!(
            c.len(),
            meshes.meshes.len(),
            "augment_gltf: one ColorBy per GltfMesh"
        );
    }
    for (k, (m, attributes)) in meshes.meshes.iter().zip(attributes_per_mesh).enumerate() {
        let n = m.mesh.positions.len();
        for a in attributes {
            a.assert_fits(n, &format!("attribute {} of mesh {k}", a.name));
        }
        if let Some(c) = color {
            assert_eq!(
                c[k].values.len(),
                n,
                "ColorBy of mesh {k}: {} values for {n} vertices",
                c[k].values.len()
            );
        }
    }
}

/// The input document as GLB, with per-vertex attributes and optionally a false-colour
/// `COLOR_0` drawn in `style` added to every triangle primitive in `meshes` (see the module
/// docs; without `color`, `style` is not used).
///
/// `document_bytes` and `resources` must be what `meshes` was read from; `attributes_per_mesh`
/// and `color` have one entry per [`GltfMeshes::meshes`] entry, with values in that mesh's
/// concatenated vertex order.
///
/// # Errors
/// Those of reading the document: a malformed container, a buffer that was not uploaded
/// (every buffer is needed now, not only those of triangle primitives), and `TooLarge` when
/// the output would not fit in a GLB (4 GiB).
///
/// # Panics
/// If the inputs do not match `meshes` (counts, lengths, components other than 1 or 3), or
/// `meshes` does not describe this document (a primitive or POSITION accessor differs).
pub fn augment_gltf(
    document_bytes: &[u8],
    resources: &dyn Fn(&str) -> Option<Vec<u8>>,
    meshes: &GltfMeshes,
    attributes_per_mesh: &[Vec<VertexAttribute>],
    color: Option<&[ColorBy]>,
    style: &PlotStyle,
) -> Result<Vec<u8>, ReadError> {
    check_inputs(meshes, attributes_per_mesh, color);
    let (mut out, format) = open_document(document_bytes, resources)?;

    let mut plot_material = None;
    let mut variant_base = None;
    for (k, gm) in meshes.meshes.iter().enumerate() {
        let attributes = &attributes_per_mesh[k];
        let with_valid: Vec<bool> = attributes
            .iter()
            .map(|a| a.values.iter().any(|x| !x.is_finite()))
            .collect();
        let colors = color.map(|c| vertex_colors(&c[k], style.colormap));
        // (first_vertex, vertex_count) -> the accessors written for it.
        let mut written: Vec<((usize, usize), Semantics)> = Vec::new();
        for range in &gm.primitives {
            let key = (range.first_vertex, range.vertex_count);
            let m = gm.mesh_index;
            let p = range.primitive_index;
            let pointer = format!("/meshes/{m}/primitives/{p}");
            let position = out
                .doc
                .get("meshes")
                .and_then(|v| v.pointer(&format!("/{m}/primitives/{p}/attributes/POSITION")));
            assert_eq!(
                position.and_then(Value::as_u64),
                Some(range.position_accessor as u64),
                "augment_gltf: {pointer} is not what `meshes` was read from"
            );
            if range.vertex_count == 0 {
                continue; // an accessor needs count >= 1
            }
            let semantics = match written.iter().find(|(r, _)| *r == key) {
                Some((_, s)) => s.clone(),
                None => {
                    let (first, n) = key;
                    let mut s = Vec::new();
                    for (a, valid) in attributes.iter().zip(&with_valid) {
                        let c = a.components;
                        s.extend(out.attribute(
                            &a.name,
                            c,
                            &a.values[first * c..(first + n) * c],
                            *valid,
                        ));
                    }
                    if let Some(colors) = &colors {
                        s.push(out.colors(&colors[first..first + n]));
                    }
                    written.push((key, s.clone()));
                    s
                }
            };
            if colors.is_some() {
                set_plot_material(
                    &mut out,
                    (m, p),
                    style,
                    &mut plot_material,
                    &mut variant_base,
                );
            }
            let primitive_attributes = out.doc["meshes"][m]["primitives"][p]["attributes"]
                .as_object_mut()
                .expect("attributes is an object: it has POSITION");
            for (name, accessor) in semantics {
                primitive_attributes.insert(name, json!(accessor));
            }
        }
    }
    if color.is_some() {
        style.write_legend(&mut out);
    }
    finish_glb(out, format)
}

/// The input document as a [`Builder`] with every buffer merged into the binary buffer and
/// every image embedded (see the module docs), and the input's format.
pub(crate) fn open_document(
    document_bytes: &[u8],
    resources: &dyn Fn(&str) -> Option<Vec<u8>>,
) -> Result<(Builder, MeshFormat), ReadError> {
    let container = split_container(document_bytes)?;
    let format = container.format;
    let doc = match serde_json::from_slice::<Value>(container.json) {
        Ok(Value::Object(doc)) => doc,
        Ok(_) => return Err(syntax(format, "the glTF JSON is not an object".into())),
        Err(e) => return Err(syntax(format, format!("invalid glTF JSON: {e}"))),
    };
    let mut out = Builder {
        doc,
        bin: Vec::new(),
    };
    merge_buffers(&mut out, &container, resources)?;
    embed_images(&mut out, format, resources)?;
    Ok((out, format))
}

/// Puts the merged buffer first in `buffers` and writes the GLB file; `TooLarge` past 4 GiB.
pub(crate) fn finish_glb(mut out: Builder, format: MeshFormat) -> Result<Vec<u8>, ReadError> {
    if out.bin.is_empty() {
        out.bin.extend_from_slice(&[0; 4]); // a buffer needs byteLength >= 1
    }
    let merged = json!({"byteLength": out.bin.len()});
    out.array("buffers").insert(0, merged);
    out.glb().ok_or_else(|| too_large(format))
}

#[cfg(test)]
mod tests;

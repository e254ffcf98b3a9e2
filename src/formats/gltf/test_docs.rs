//! Small glTF documents built in code, for the reader's and the writer's tests.

use base64::Engine as _;
use serde_json::{Value, json};

use crate::formats::gltf::builder::bounds;

/// Builds a glTF document with one binary buffer; every mesh gets a node in scene 0, and
/// there is one material (`"red"`) for preservation checks.
pub(crate) struct DocBuilder {
    pub bin: Vec<u8>,
    pub doc: Value,
}

impl Default for DocBuilder {
    fn default() -> Self {
        Self::new()
    }
}

fn push(doc: &mut Value, key: &str, value: Value) -> usize {
    let array = doc
        .as_object_mut()
        .unwrap()
        .entry(key)
        .or_insert_with(|| json!([]))
        .as_array_mut()
        .unwrap();
    array.push(value);
    array.len() - 1
}

impl DocBuilder {
    pub fn new() -> Self {
        Self {
            bin: Vec::new(),
            doc: json!({
                "asset": {"version": "2.0", "generator": "beltrami tests"},
                "scene": 0,
                "scenes": [{"nodes": [], "name": "scene"}],
                "materials": [{"name": "red", "pbrMetallicRoughness": {"baseColorFactor": [1.0, 0.0, 0.0, 1.0]}}],
            }),
        }
    }

    /// Appends `bytes` (4-byte aligned) as a new buffer view.
    pub fn view(&mut self, bytes: &[u8], stride: Option<usize>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let mut view =
            json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()});
        if let Some(s) = stride {
            view["byteStride"] = json!(s);
        }
        self.bin.extend_from_slice(bytes);
        push(&mut self.doc, "bufferViews", view)
    }

    pub fn accessor(&mut self, accessor: Value) -> usize {
        push(&mut self.doc, "accessors", accessor)
    }

    /// A FLOAT VEC3 accessor with min and max.
    pub fn positions(&mut self, p: &[[f32; 3]]) -> usize {
        let bytes: Vec<u8> = p.iter().flatten().flat_map(|c| c.to_le_bytes()).collect();
        let view = self.view(&bytes, None);
        let (min, max) = bounds(p);
        self.accessor(json!({
            "bufferView": view, "componentType": 5126, "count": p.len(), "type": "VEC3",
            "min": min, "max": max,
        }))
    }

    pub fn indices_u8(&mut self, i: &[u8]) -> usize {
        let view = self.view(i, None);
        self.accessor(
            json!({"bufferView": view, "componentType": 5121, "count": i.len(), "type": "SCALAR"}),
        )
    }

    pub fn indices_u16(&mut self, i: &[u16]) -> usize {
        let bytes: Vec<u8> = i.iter().flat_map(|c| c.to_le_bytes()).collect();
        let view = self.view(&bytes, None);
        self.accessor(
            json!({"bufferView": view, "componentType": 5123, "count": i.len(), "type": "SCALAR"}),
        )
    }

    pub fn indices_u32(&mut self, i: &[u32]) -> usize {
        let bytes: Vec<u8> = i.iter().flat_map(|c| c.to_le_bytes()).collect();
        let view = self.view(&bytes, None);
        self.accessor(
            json!({"bufferView": view, "componentType": 5125, "count": i.len(), "type": "SCALAR"}),
        )
    }

    /// A view of the `f32` `values`, tightly packed.
    pub fn float_view(&mut self, values: &[f32]) -> usize {
        let bytes: Vec<u8> = values.iter().flat_map(|c| c.to_le_bytes()).collect();
        self.view(&bytes, None)
    }

    /// The document as `.gltf` JSON with its buffer in the external file `uri`, and the
    /// resources that hold that file.
    pub fn gltf_with_resources(
        &self,
        uri: &'static str,
    ) -> (Vec<u8>, impl Fn(&str) -> Option<Vec<u8>> + use<>) {
        let bin = self.bin.clone();
        let resources = move |asked: &str| (asked == uri).then(|| bin.clone());
        (self.gltf_external(uri), resources)
    }

    /// [`SQUARE`]'s positions and its two triangles `[0, 1, 2]`, `[0, 2, 3]` as separate
    /// UNSIGNED_SHORT index accessors: `(position, [indices of each])`.
    pub fn square_halves(&mut self) -> (usize, [usize; 2]) {
        let p = self.positions(&SQUARE);
        let i0 = self.indices_u16(&[0, 1, 2]);
        let i1 = self.indices_u16(&[0, 2, 3]);
        (p, [i0, i1])
    }

    /// Declares `KHR_mesh_quantization` used and required.
    pub fn require_mesh_quantization(&mut self) {
        self.doc["extensionsUsed"] = json!(["KHR_mesh_quantization"]);
        self.doc["extensionsRequired"] = json!(["KHR_mesh_quantization"]);
    }

    /// A view of SHORT VEC3 elements padded to 8 bytes (the fourth value of each is the
    /// padding), the layout of a quantized SHORT position.
    pub fn short_vec3_view(&mut self, elements: &[[i16; 4]]) -> usize {
        let bytes: Vec<u8> = elements
            .iter()
            .flatten()
            .flat_map(|c| c.to_le_bytes())
            .collect();
        self.view(&bytes, Some(8))
    }

    /// Adds a mesh of one indexed triangle primitive (see [`Self::mesh`]).
    pub fn indexed_mesh(&mut self, name: &str, position: usize, indices: usize) -> usize {
        self.mesh(
            name,
            vec![json!({"attributes": {"POSITION": position}, "indices": indices})],
        )
    }

    /// Adds a mesh with these primitives, and a node for it in scene 0.
    pub fn mesh(&mut self, name: &str, primitives: Vec<Value>) -> usize {
        let m = push(
            &mut self.doc,
            "meshes",
            json!({"name": name, "primitives": primitives}),
        );
        let n = push(
            &mut self.doc,
            "nodes",
            json!({"mesh": m, "name": format!("node {m}")}),
        );
        self.doc["scenes"][0]["nodes"]
            .as_array_mut()
            .unwrap()
            .push(json!(n));
        m
    }

    /// A triangle strip over the unit square (mode 5), as mesh `strip`.
    pub fn strip_square(&mut self) -> usize {
        let strip = self.positions(&[
            [0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
        ]);
        self.mesh(
            "strip",
            vec![json!({"attributes": {"POSITION": strip}, "mode": 5})],
        )
    }

    /// A triangle fan over [`SQUARE`] (mode 6) with the given indices accessor, as mesh `fan`.
    pub fn fan_square(&mut self, indices: impl FnOnce(&mut Self) -> usize) -> usize {
        let fan = self.positions(&SQUARE);
        let fi = indices(self);
        self.mesh(
            "fan",
            vec![json!({"attributes": {"POSITION": fan}, "indices": fi, "mode": 6})],
        )
    }

    /// One view interleaving POSITION ([`SQUARE`]) and NORMAL (+Z), stride 24: the view and
    /// the two accessors.
    pub fn interleaved_square(&mut self) -> (usize, usize, usize) {
        let mut interleaved = Vec::new();
        for p in SQUARE {
            for c in p.into_iter().chain([0.0, 0.0, 1.0]) {
                interleaved.extend_from_slice(&c.to_le_bytes());
            }
        }
        let v = self.view(&interleaved, Some(24));
        let ip = self.accessor(json!({"bufferView": v, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}));
        let inn = self.accessor(json!({"bufferView": v, "byteOffset": 12, "componentType": 5126, "count": 4, "type": "VEC3"}));
        (v, ip, inn)
    }

    /// A sparse VEC3 accessor of 3 zeros without a buffer view, element 2 replaced by
    /// `value` (`min`/`max` given): mesh `sparse` over it.
    pub fn sparse_mesh(&mut self, value: [f32; 3], min: Value, max: Value) -> usize {
        let si = self.view(&2u32.to_le_bytes(), None);
        let sv = self.float_view(&value);
        let sparse = self.accessor(json!({
            "componentType": 5126, "count": 3, "type": "VEC3", "min": min, "max": max,
            "sparse": {"count": 1, "indices": {"bufferView": si, "componentType": 5125}, "values": {"bufferView": sv}}
        }));
        self.mesh("sparse", vec![json!({"attributes": {"POSITION": sparse}})])
    }

    fn with_buffer(&self, uri: Option<String>) -> Value {
        let mut doc = self.doc.clone();
        if !self.bin.is_empty() {
            let mut buffer = json!({"byteLength": self.bin.len()});
            if let Some(uri) = uri {
                buffer["uri"] = json!(uri);
            }
            doc["buffers"] = json!([buffer]);
        }
        doc
    }

    /// The document as GLB.
    pub fn glb(&self) -> Vec<u8> {
        glb_bytes(
            &serde_json::to_vec(&self.with_buffer(None)).unwrap(),
            &self.bin,
        )
    }

    /// The document as `.gltf` with the buffer in a base64 data URI.
    pub fn gltf_data_uri(&self) -> Vec<u8> {
        let uri = format!(
            "data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(&self.bin)
        );
        serde_json::to_vec_pretty(&self.with_buffer(Some(uri))).unwrap()
    }

    /// The document as `.gltf` referring to its buffer as `uri` (the bytes are `self.bin`).
    pub fn gltf_external(&self, uri: &str) -> Vec<u8> {
        serde_json::to_vec_pretty(&self.with_buffer(Some(uri.into()))).unwrap()
    }
}

/// A GLB file from JSON and binary chunk contents (written independently of the crate's writer).
pub(crate) fn glb_bytes(json: &[u8], bin: &[u8]) -> Vec<u8> {
    let pad = |n: usize| n.div_ceil(4) * 4;
    let mut out = Vec::new();
    let total = 12
        + 8
        + pad(json.len())
        + if bin.is_empty() {
            0
        } else {
            8 + pad(bin.len())
        };
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(pad(json.len()) as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(json);
    out.resize(out.len() + pad(json.len()) - json.len(), b' ');
    if !bin.is_empty() {
        out.extend_from_slice(&(pad(bin.len()) as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(bin);
        out.resize(out.len() + pad(bin.len()) - bin.len(), 0);
    }
    out
}

/// [`square_doc`] with what a writer must keep besides the geometry: a node translation,
/// node extras and the `KHR_materials_unlit` extension on its material.
pub(crate) fn decorated_square_doc() -> DocBuilder {
    let mut b = square_doc();
    b.doc["nodes"][0]["translation"] = json!([1.0, 2.0, 3.0]);
    b.doc["nodes"][0]["extras"] = json!({"keep": "me"});
    b.doc["extensionsUsed"] = json!(["KHR_materials_unlit"]);
    b.doc["materials"][0]["extensions"] = json!({"KHR_materials_unlit": {}});
    b
}

/// Resources for documents without external files.
pub(crate) fn no_resources(_: &str) -> Option<Vec<u8>> {
    None
}

/// The unit square `(0,0,0) (1,0,0) (1,1,0) (0,1,0)`.
pub(crate) const SQUARE: [[f32; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [1.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
];

/// The square as one indexed (u16) primitive of two triangles, in GLB and in the builder.
pub(crate) fn square_doc() -> DocBuilder {
    let mut b = DocBuilder::new();
    let p = b.positions(&SQUARE);
    let i = b.indices_u16(&[0, 1, 2, 0, 2, 3]);
    b.mesh(
        "square",
        vec![json!({"attributes": {"POSITION": p}, "indices": i, "material": 0})],
    );
    b
}

/// Asserts that the written document `doc` keeps the input's scene graph, materials, asset and
/// extensions as they were; returns the input's JSON.
pub(crate) fn assert_scene_kept(input: &[u8], doc: &Value) -> Value {
    let container = crate::formats::gltf::container::split_container(input).unwrap();
    let before: Value = serde_json::from_slice(container.json).unwrap();
    for key in [
        "nodes",
        "scenes",
        "scene",
        "materials",
        "asset",
        "extensionsUsed",
    ] {
        assert_eq!(doc[key], before[key], "{key} unchanged");
    }
    before
}

/// A [`ColorBy`](crate::formats::gltf::ColorBy) per mesh: its positions' coordinate `axis`.
pub(crate) fn color_by_axis(
    meshes: &crate::formats::gltf::GltfMeshes,
    axis: usize,
) -> Vec<crate::formats::gltf::ColorBy> {
    meshes
        .meshes
        .iter()
        .map(|m| crate::formats::gltf::ColorBy {
            values: m.mesh.positions.iter().map(|p| p[axis]).collect(),
            range: None,
        })
        .collect()
}

/// Today's material rule, [`PlotMaterial::Keep`](crate::formats::gltf::PlotMaterial::Keep), in
/// viridis without a legend: the style the writer tests of materials, buffers and attributes
/// take.
pub(crate) fn keep() -> crate::formats::gltf::PlotStyle {
    crate::formats::gltf::PlotStyle {
        material: crate::formats::gltf::PlotMaterial::Keep,
        ..Default::default()
    }
}

//! The glTF document and binary buffer being built: accessors, buffer views and the GLB
//! container, shared by every glTF writer.

use serde_json::{Map, Value, json};

/// The glTF semantic for an attribute name: `_` prepended when missing.
fn semantic(name: &str) -> String {
    if name.starts_with('_') {
        name.to_string()
    } else {
        format!("_{name}")
    }
}

/// `(attribute semantic, accessor index)` pairs to add to a primitive.
pub(crate) type Semantics = Vec<(String, usize)>;

pub(crate) const FLOAT: u32 = 5126;
pub(crate) const UNSIGNED_BYTE: u32 = 5121;
pub(crate) const UNSIGNED_INT: u32 = 5125;
pub(crate) const ARRAY_BUFFER: u32 = 34962;
pub(crate) const ELEMENT_ARRAY_BUFFER: u32 = 34963;
/// The per-axis minimum and maximum of `points` (an accessor's `min` and `max`; infinities
/// for no points).
pub(crate) fn bounds(points: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let mut min = [f32::INFINITY; 3];
    let mut max = [f32::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            min[k] = min[k].min(p[k]);
            max[k] = max[k].max(p[k]);
        }
    }
    (min, max)
}

/// The JSON document and binary buffer being built.
pub(crate) struct Builder {
    pub(crate) doc: Map<String, Value>,
    pub(crate) bin: Vec<u8>,
}

impl Builder {
    pub(crate) fn array(&mut self, key: &str) -> &mut Vec<Value> {
        let entry = self.doc.entry(key).or_insert_with(|| json!([]));
        if !entry.is_array() {
            *entry = json!([]);
        }
        entry.as_array_mut().expect("an array")
    }

    pub(crate) fn push(&mut self, key: &str, value: Value) -> usize {
        let array = self.array(key);
        array.push(value);
        array.len() - 1
    }

    /// Appends `bytes` to the binary buffer at a 4-byte aligned offset; returns the offset.
    pub(crate) fn append(&mut self, bytes: &[u8]) -> usize {
        self.bin.resize(self.bin.len().next_multiple_of(4), 0);
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        offset
    }

    /// A new buffer view of buffer 0 holding `bytes`.
    pub(crate) fn view(
        &mut self,
        bytes: &[u8],
        stride: Option<usize>,
        target: Option<u32>,
    ) -> usize {
        let offset = self.append(bytes);
        let mut view = json!({"buffer": 0, "byteOffset": offset, "byteLength": bytes.len()});
        if let Some(s) = stride {
            view["byteStride"] = json!(s);
        }
        if let Some(t) = target {
            view["target"] = json!(t);
        }
        self.push("bufferViews", view)
    }

    /// A new accessor over a new view of `bytes`.
    pub(crate) fn accessor(
        &mut self,
        bytes: &[u8],
        stride: Option<usize>,
        target: Option<u32>,
        mut accessor: Value,
    ) -> usize {
        accessor["bufferView"] = json!(self.view(bytes, stride, target));
        self.push("accessors", accessor)
    }

    /// FLOAT VEC3 or SCALAR values with non-finite ones written as 0, and (when `with_valid`)
    /// the `<name>_VALID` companion; returns `(semantic, accessor)` pairs.
    pub(crate) fn attribute(
        &mut self,
        name: &str,
        components: usize,
        values: &[f32],
        with_valid: bool,
    ) -> Semantics {
        let count = values.len() / components;
        let bytes: Vec<u8> = values
            .iter()
            .flat_map(|&x| if x.is_finite() { x } else { 0.0 }.to_le_bytes())
            .collect();
        let type_ = if components == 1 { "SCALAR" } else { "VEC3" };
        let a = self.accessor(
            &bytes,
            None,
            Some(ARRAY_BUFFER),
            json!({"componentType": FLOAT, "count": count, "type": type_}),
        );
        let name = semantic(name);
        let mut out = vec![(name.clone(), a)];
        if with_valid {
            let bytes: Vec<u8> = values
                .chunks_exact(components)
                .flat_map(|v| [v.iter().all(|x| x.is_finite()) as u8, 0, 0, 0])
                .collect();
            let a = self.accessor(
                &bytes,
                Some(4),
                Some(ARRAY_BUFFER),
                json!({"componentType": UNSIGNED_BYTE, "count": count, "type": "SCALAR"}),
            );
            out.push((format!("{name}_VALID"), a));
        }
        out
    }

    /// `COLOR_0` as FLOAT VEC4.
    pub(crate) fn colors(&mut self, colors: &[[f32; 4]]) -> (String, usize) {
        let a = self.floats(colors.as_flattened(), "VEC4", colors.len());
        ("COLOR_0".to_string(), a)
    }

    /// A new FLOAT accessor of `type_` (`VEC3`, `VEC4`) with `count` elements over a new
    /// tightly packed ARRAY_BUFFER view of `values` (`count` x components).
    pub(crate) fn floats(&mut self, values: &[f32], type_: &str, count: usize) -> usize {
        let bytes: Vec<u8> = values.iter().flat_map(|c| c.to_le_bytes()).collect();
        self.accessor(
            &bytes,
            None,
            Some(ARRAY_BUFFER),
            json!({"componentType": FLOAT, "count": count, "type": type_}),
        )
    }

    /// A new POSITION accessor over `positions`: FLOAT VEC3 with the `min` and `max` glTF
    /// requires. It keeps the `name` and `extras` of the accessor it `replaces`, if any.
    pub(crate) fn positions(&mut self, positions: &[[f32; 3]], replaces: Option<usize>) -> usize {
        let (min, max) = bounds(positions);
        let bytes: Vec<u8> = positions
            .iter()
            .flatten()
            .flat_map(|c| c.to_le_bytes())
            .collect();
        let mut accessor = json!({
            "componentType": FLOAT, "count": positions.len(), "type": "VEC3", "min": min, "max": max,
        });
        let replaced = replaces.and_then(|old| self.doc.get("accessors")?.get(old));
        if let Some(old) = replaced {
            for key in ["name", "extras"] {
                if let Some(v) = old.get(key) {
                    accessor[key] = v.clone();
                }
            }
        }
        self.accessor(&bytes, None, Some(ARRAY_BUFFER), accessor)
    }

    /// A material that shows vertex colours as they are: white, non-metallic, double-sided.
    pub(crate) fn plot_material(&mut self) -> usize {
        self.push(
            "materials",
            json!({
                "name": "beltrami curvature plot",
                "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.8},
                "doubleSided": true,
            }),
        )
    }

    /// The GLB file: JSON chunk (space padded) and BIN chunk (zero padded), or `None` if it
    /// would exceed the 4 GiB a GLB header can describe.
    pub(crate) fn glb(self) -> Option<Vec<u8>> {
        let json = serde_json::to_vec(&Value::Object(self.doc)).expect("JSON values serialise");
        let json_len = json.len().next_multiple_of(4);
        let bin_len = self.bin.len().next_multiple_of(4);
        let total = 12 + 8 + json_len + if self.bin.is_empty() { 0 } else { 8 + bin_len };
        let total32 = u32::try_from(total).ok()?;
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&total32.to_le_bytes());
        out.extend_from_slice(&(json_len as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&json);
        out.resize(out.len() + json_len - json.len(), b' ');
        if !self.bin.is_empty() {
            out.extend_from_slice(&(bin_len as u32).to_le_bytes());
            out.extend_from_slice(b"BIN\0");
            out.extend_from_slice(&self.bin);
            out.resize(out.len() + bin_len - self.bin.len(), 0);
        }
        Some(out)
    }
}

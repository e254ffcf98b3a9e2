//! glTF output of smoothing: the client's own glTF with new vertex positions
//! ([`rewrite_gltf_positions`]).
//!
//! The input is what [`read_gltf`](crate::formats::gltf::read_gltf) read (one
//! [`GltfMesh`](crate::formats::gltf::GltfMesh) per glTF mesh with triangles) and, per
//! mesh, one new position for every vertex of its concatenated vertex order. The output is a
//! GLB holding the input document unchanged — scenes, nodes, materials, textures, images,
//! samplers, skins, animations, morph targets, cameras, extensions, extras, `extensionsUsed` /
//! `extensionsRequired`, and every attribute other than these three, in the same vertex order
//! — with buffers merged and images embedded as [`augment_gltf`](crate::formats::gltf::augment_gltf)
//! does, and these differences:
//!
//! - **POSITION**: every triangle primitive read points to a new FLOAT VEC3 accessor (tightly
//!   packed, `min`/`max` of the values written, the old accessor's `name` and `extras`
//!   copied) holding its new positions as `f32`. This is how quantized (`KHR_mesh_quantization`:
//!   BYTE/SHORT, normalized or not), sparse and buffer-less POSITION accessors are handled too:
//!   the new values are in the accessor's own coordinate space (the dequantized values the
//!   reader gave), so the node transforms (which carry a quantization's scale and offset) stay
//!   right. `KHR_mesh_quantization` stays declared (other attributes may still use it).
//! - **Shared POSITION accessors.** Primitives of one mesh sharing a POSITION accessor share
//!   the new one (written once). A POSITION accessor shared by several *meshes* is one set of
//!   vertices drawn as separate surfaces, which the smoother moves separately: each mesh gets
//!   its own new accessor, except that meshes whose new positions are bit-identical share one.
//! - **Old accessors** (POSITION, NORMAL, TANGENT) that nothing uses any more are dropped,
//!   with the buffer views and bytes only they used, each new accessor taking its old one's
//!   index ([`drop_replaced`]), unless the document uses an extension that may refer to
//!   accessors in ways not known here (then they stay, unused: the validator's
//!   `UNUSED_OBJECT` information). One that something else still uses (another primitive, a
//!   morph target, an animation) stays.
//! - Primitives of the same glTF mesh that were not read (POINTS, LINES) but use the same
//!   POSITION accessor as a triangle primitive follow it: they point to the new POSITION (and
//!   to the new NORMAL and TANGENT where they shared those too), so a wireframe overlay stays
//!   on its surface.
//! - **NORMAL** (only on primitives that had one: a primitive without NORMAL is rendered with
//!   flat normals, which the new positions give by themselves, so none is added): a new FLOAT
//!   VEC3 accessor of unit normals. The input normals are *turned with the geometry*, not
//!   replaced by it: each vertex's geometric normal (the angle-weighted average of the
//!   incident faces' unit normals, Thürmer and Wüthrich 1998) is taken before and after, on the
//!   *welded* geometry of the whole mesh (all its triangle primitives; vertices with
//!   bit-identical new positions are one vertex), and the input normal is turned by the
//!   smallest rotation that takes the old geometric normal to the new one. So authored normals
//!   (smooth shading of a coarse mesh, normals baked from a finer one) keep what they add to
//!   the geometry, a vertex whose neighbourhood does not move keeps its normal exactly, and
//!   normals that were the geometry's become the new geometry's. Copies of a vertex at a UV or
//!   material seam are one group and get one normal (their input normals averaged, then
//!   turned); copies whose *input* normals differ by more than
//!   [`GltfPositionsParams::hard_edge_angle`] were split on purpose (a hard edge, a
//!   flat-shaded box) and form separate groups, each turned with the faces around its own
//!   copies. A vertex no face uses keeps its input normal.
//! - **TANGENT** (where present): a new FLOAT VEC4 accessor, the input tangent turned by the
//!   same rotation as its vertex's normal, made orthogonal to the new normal (Gram-Schmidt; if
//!   it is parallel to the new normal, any perpendicular) and normalised, `w` kept (as `+1` or
//!   `-1`).
//! - A primitive rewritten here loses its `KHR_draco_mesh_compression` extension (its
//!   compressed data holds the old positions; the reader only accepts Draco primitives with an
//!   uncompressed fallback), and the extension leaves `extensionsUsed` when no primitive uses
//!   it any more. New data is never meshopt-compressed, so `EXT_meshopt_compression` views are
//!   left as they are.
//!
//! Morph targets hold displacements, which apply to the new base positions unchanged.

use hashbrown::HashMap;
use serde_json::{Value, json};

use crate::engine::operators::normal_transport::{grouped_normals, turned_tangent};
use crate::formats::gltf::augment::{finish_glb, open_document};
use crate::formats::gltf::builder::Builder;
use crate::formats::gltf::prune::drop_replaced;
use crate::formats::gltf::{GltfMeshes, read_vertex_attributes};
use crate::formats::write::{MeshWriteError, Precision, check_mesh};

/// The Draco extension, whose data a rewritten primitive no longer matches.
const DRACO_EXTENSION: &str = "KHR_draco_mesh_compression";

/// Options of [`rewrite_gltf_positions`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GltfPositionsParams {
    /// Radians. Copies of a vertex whose input NORMALs make a larger angle keep separate
    /// normals (a hard edge in the input); `PI` gives every welded vertex one normal.
    /// Default 10 degrees: far above the rounding noise of seam copies (quantized normals
    /// included), below the hard edges exporters split on (30 degrees and more).
    pub hard_edge_angle: f64,
}

impl Default for GltfPositionsParams {
    fn default() -> Self {
        Self {
            hard_edge_angle: 10f64.to_radians(),
        }
    }
}

/// The input document as GLB with new positions for every triangle primitive in `meshes`, and
/// NORMAL and TANGENT recomputed from them (see the module docs).
///
/// `document_bytes` and `resources` must be what `meshes` was read from; `new_positions` has
/// one entry per [`GltfMeshes::meshes`] entry, each with one position per vertex of that
/// mesh's `mesh.positions`, in that order. Copies of a vertex (seams) should have
/// bit-identical new positions: that is how they are recognised as one vertex.
///
/// # Errors
/// [`MeshWriteError::BadCoordinate`] for a new position that is not finite or outside the
/// `f32` range (naming the mesh entry and vertex); [`MeshWriteError::Document`] for what
/// reading the document can fail on (every buffer is needed now, not only those of triangle
/// primitives; a NORMAL or TANGENT accessor that cannot be decoded), including `TooLarge` when
/// the output would exceed the 4 GiB of a GLB file.
///
/// # Panics
/// If `new_positions` does not match `meshes` (counts, lengths), or `meshes` does not describe
/// this document (a primitive's POSITION accessor differs).
pub fn rewrite_gltf_positions(
    document_bytes: &[u8],
    resources: &dyn Fn(&str) -> Option<Vec<u8>>,
    meshes: &GltfMeshes,
    new_positions: &[Vec<[f64; 3]>],
    params: &GltfPositionsParams,
) -> Result<Vec<u8>, MeshWriteError> {
    assert_eq!(
        new_positions.len(),
        meshes.meshes.len(),
        "rewrite_gltf_positions: one position list per GltfMesh"
    );
    for (k, (gm, p)) in meshes.meshes.iter().zip(new_positions).enumerate() {
        assert_eq!(
            p.len(),
            gm.mesh.positions.len(),
            "rewrite_gltf_positions: mesh entry {k} has {} vertices, {} new positions given",
            gm.mesh.positions.len(),
            p.len()
        );
        check_mesh(p, &gm.mesh.triangles, Precision::F32, Some(k))?;
    }
    let (mut out, format) = open_document(document_bytes, resources)?;

    // The NORMAL and TANGENT accessors of every triangle primitive read, and their values.
    let attributes: Vec<Vec<PrimitiveAttributes>> = meshes
        .meshes
        .iter()
        .map(|gm| {
            gm.primitives
                .iter()
                .map(|r| primitive_attributes(&out, gm.mesh_index, r))
                .collect()
        })
        .collect();
    let decoded = decode_inputs(&out, document_bytes, resources, meshes, &attributes)?;

    // Old POSITION accessor -> (mesh entry, first vertex, new accessor), to share bit-identical
    // rewrites of one accessor between meshes.
    let mut written_positions: HashMap<usize, Vec<(usize, usize, usize)>> = HashMap::new();
    // (old, new) for every accessor a primitive stopped using, to drop where nothing else
    // uses it.
    let mut replaced: Vec<(usize, usize)> = Vec::new();
    for (k, gm) in meshes.meshes.iter().enumerate() {
        let positions = &new_positions[k];
        let n = positions.len();
        let prims = &attributes[k];

        // Per vertex: the input normal and tangent, from the first primitive of its range
        // that has them.
        let mut input_normals: Vec<Option<[f64; 3]>> = vec![None; n];
        let mut input_tangents: Vec<Option<[f64; 4]>> = vec![None; n];
        for (r, a) in gm.primitives.iter().zip(prims) {
            let range = r.first_vertex..r.first_vertex + r.vertex_count;
            if let Some(values) = a.normal.and_then(|i| decoded.get(&(i, 3))) {
                for (v, c) in range.clone().zip(values.chunks_exact(3)) {
                    input_normals[v].get_or_insert([c[0], c[1], c[2]]);
                }
            }
            if let Some(values) = a.tangent.and_then(|i| decoded.get(&(i, 4))) {
                for (v, c) in range.zip(values.chunks_exact(4)) {
                    input_tangents[v].get_or_insert([c[0], c[1], c[2], c[3]]);
                }
            }
        }
        let normals = grouped_normals(
            &gm.mesh.positions,
            positions,
            &gm.mesh.triangles,
            &input_normals,
            params.hard_edge_angle,
        );

        // One set of new accessors per range (primitives sharing a POSITION accessor share it).
        let mut ranges: Vec<((usize, usize), NewAccessors)> = Vec::new();
        for (r, a) in gm.primitives.iter().zip(prims) {
            let key = (r.first_vertex, r.vertex_count);
            if r.vertex_count == 0 || ranges.iter().any(|(k, _)| *k == key) {
                continue;
            }
            let (first, count) = key;
            let slice = first..first + count;
            let users: Vec<&PrimitiveAttributes> = gm
                .primitives
                .iter()
                .zip(prims)
                .filter(|(q, _)| (q.first_vertex, q.vertex_count) == key)
                .map(|(_, b)| b)
                .collect();
            let position = match written_positions
                .get(&r.position_accessor)
                .and_then(|list| {
                    list.iter().find(|&&(k2, first2, _)| {
                        same_f32(
                            &new_positions[k2][first2..first2 + count],
                            &positions[slice.clone()],
                        )
                    })
                }) {
                Some(&(_, _, accessor)) => accessor,
                None => {
                    let p32: Vec<[f32; 3]> = positions[slice.clone()]
                        .iter()
                        .map(|p| p.map(|c| c as f32))
                        .collect();
                    let accessor = out.positions(&p32, Some(a.position));
                    written_positions
                        .entry(r.position_accessor)
                        .or_default()
                        .push((k, first, accessor));
                    accessor
                }
            };
            let normal = users.iter().any(|u| u.normal.is_some()).then(|| {
                let values: Vec<f32> = normals[slice.clone()]
                    .iter()
                    .flat_map(|n| n.normal)
                    .map(|c| c as f32)
                    .collect();
                out.floats(&values, "VEC3", count)
            });
            let tangent = users
                .iter()
                .any(|u| u.tangent.is_some())
                .then(|| {
                    let values: Option<Vec<f32>> = slice
                        .clone()
                        .map(|v| {
                            input_tangents[v]
                                .map(|t| turned_tangent(t, normals[v], input_normals[v]))
                        })
                        .collect::<Option<Vec<[f64; 4]>>>()
                        .map(|t| t.iter().flatten().map(|&c| c as f32).collect());
                    values.map(|values| out.floats(&values, "VEC4", count))
                })
                .flatten();
            ranges.push((
                key,
                NewAccessors {
                    position,
                    normal,
                    tangent,
                },
            ));
        }

        // Re-point the triangle primitives, and collect old -> new for their followers.
        let m = gm.mesh_index;
        let mut follow: Vec<(usize, usize)> = Vec::new(); // (old accessor, new accessor)
        for (r, a) in gm.primitives.iter().zip(prims) {
            let Some((_, new)) = ranges
                .iter()
                .find(|(k, _)| *k == (r.first_vertex, r.vertex_count))
            else {
                continue;
            };
            let primitive = &mut out.doc["meshes"][m]["primitives"][r.primitive_index];
            let attrs = primitive["attributes"]
                .as_object_mut()
                .expect("attributes is an object: it has POSITION");
            attrs.insert("POSITION".into(), json!(new.position));
            follow.push((a.position, new.position));
            if let (Some(old), Some(new)) = (a.normal, new.normal) {
                attrs.insert("NORMAL".into(), json!(new));
                follow.push((old, new));
            }
            if let (Some(old), Some(new)) = (a.tangent, new.tangent) {
                attrs.insert("TANGENT".into(), json!(new));
                follow.push((old, new));
            }
            drop_draco(primitive);
        }
        let read: Vec<usize> = gm.primitives.iter().map(|r| r.primitive_index).collect();
        let primitive_count = out.doc["meshes"][m]["primitives"]
            .as_array()
            .map_or(0, Vec::len);
        for p in (0..primitive_count).filter(|p| !read.contains(p)) {
            let primitive = &mut out.doc["meshes"][m]["primitives"][p];
            let Some(attrs) = primitive
                .get_mut("attributes")
                .and_then(Value::as_object_mut)
            else {
                continue;
            };
            let new_of = |semantic: &str| {
                let old = attrs.get(semantic)?.as_u64()? as usize;
                follow.iter().find(|(o, _)| *o == old).map(|&(_, n)| n)
            };
            let Some(position) = new_of("POSITION") else {
                continue;
            };
            let normal = new_of("NORMAL");
            let tangent = new_of("TANGENT");
            attrs.insert("POSITION".into(), json!(position));
            if let Some(n) = normal {
                attrs.insert("NORMAL".into(), json!(n));
            }
            if let Some(t) = tangent {
                attrs.insert("TANGENT".into(), json!(t));
            }
            drop_draco(primitive);
        }
        replaced.extend_from_slice(&follow);
    }
    drop_replaced(&mut out, &replaced);
    drop_unused_draco_declaration(&mut out);
    Ok(finish_glb(out, format)?)
}

/// The accessors a triangle primitive reads.
#[derive(Debug, Clone, Copy)]
struct PrimitiveAttributes {
    position: usize,
    normal: Option<usize>,
    tangent: Option<usize>,
}

/// The accessors written for one POSITION range.
#[derive(Debug, Clone, Copy)]
struct NewAccessors {
    position: usize,
    normal: Option<usize>,
    tangent: Option<usize>,
}

fn primitive_attributes(
    out: &Builder,
    mesh: usize,
    range: &crate::formats::gltf::PrimitiveRange,
) -> PrimitiveAttributes {
    let p = range.primitive_index;
    let attrs = out
        .doc
        .get("meshes")
        .and_then(|v| v.pointer(&format!("/{mesh}/primitives/{p}/attributes")));
    let get = |name: &str| {
        attrs
            .and_then(|a| a.get(name))
            .and_then(Value::as_u64)
            .map(|a| a as usize)
    };
    assert_eq!(
        get("POSITION"),
        Some(range.position_accessor),
        "rewrite_gltf_positions: /meshes/{mesh}/primitives/{p} is not what `meshes` was read from"
    );
    PrimitiveAttributes {
        position: range.position_accessor,
        normal: get("NORMAL"),
        tangent: get("TANGENT"),
    }
}

/// Decodes every NORMAL (3 components) and TANGENT (4) accessor of the primitives read whose
/// count matches the primitive's POSITION count (others are treated as absent: a document
/// with unequal attribute counts is invalid, and its NORMAL cannot be matched to vertices).
fn decode_inputs(
    out: &Builder,
    document_bytes: &[u8],
    resources: &dyn Fn(&str) -> Option<Vec<u8>>,
    meshes: &GltfMeshes,
    attributes: &[Vec<PrimitiveAttributes>],
) -> Result<HashMap<(usize, usize), Vec<f64>>, MeshWriteError> {
    let count_of = |a: usize| {
        out.doc
            .get("accessors")
            .and_then(|v| v.get(a))
            .and_then(|a| a.get("count"))
            .and_then(Value::as_u64)
    };
    let mut requests: Vec<(usize, usize)> = Vec::new();
    for (gm, prims) in meshes.meshes.iter().zip(attributes) {
        for (r, a) in gm.primitives.iter().zip(prims) {
            for (accessor, components) in [(a.normal, 3), (a.tangent, 4)] {
                let Some(accessor) = accessor else { continue };
                if count_of(accessor) == Some(r.vertex_count as u64)
                    && !requests.contains(&(accessor, components))
                {
                    requests.push((accessor, components));
                }
            }
        }
    }
    let values = read_vertex_attributes(document_bytes, resources, &requests)?;
    Ok(requests.into_iter().zip(values).collect())
}

/// Whether two position lists are the same once written as f32.
fn same_f32(a: &[[f64; 3]], b: &[[f64; 3]]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(p, q)| p.map(|c| (c as f32).to_bits()) == q.map(|c| (c as f32).to_bits()))
}

/// Removes `KHR_draco_mesh_compression` from a primitive (and an `extensions` object it
/// leaves empty).
fn drop_draco(primitive: &mut Value) {
    let Some(extensions) = primitive
        .get_mut("extensions")
        .and_then(Value::as_object_mut)
    else {
        return;
    };
    extensions.remove(DRACO_EXTENSION);
    if extensions.is_empty()
        && let Some(p) = primitive.as_object_mut()
    {
        p.remove("extensions");
    }
}

/// Drops the Draco extension from `extensionsUsed` / `extensionsRequired` when no primitive
/// uses it any more.
fn drop_unused_draco_declaration(out: &mut Builder) {
    let used = out
        .doc
        .get("meshes")
        .and_then(Value::as_array)
        .into_iter()
        .flatten()
        .filter_map(|m| m.get("primitives").and_then(Value::as_array))
        .flatten()
        .any(|p| {
            p.pointer(&format!("/extensions/{DRACO_EXTENSION}"))
                .is_some()
        });
    if used {
        return;
    }
    for key in ["extensionsUsed", "extensionsRequired"] {
        let Some(list) = out.doc.get_mut(key).and_then(Value::as_array_mut) else {
            continue;
        };
        list.retain(|e| e.as_str() != Some(DRACO_EXTENSION));
        if list.is_empty() {
            out.doc.remove(key);
        }
    }
}

#[cfg(test)]
pub(crate) mod tests;

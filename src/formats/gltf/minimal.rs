//! A minimal GLB of a mesh that did not come as glTF: one scene, node, mesh and triangle
//! primitive with POSITION (min/max), NORMAL, u32 indices and the plot's attributes.

use serde_json::{Map, json};

use crate::engine::operators::normal_transport::welded_vertex_normals;
use crate::formats::gltf::builder::{Builder, ELEMENT_ARRAY_BUFFER, UNSIGNED_INT};
use crate::formats::gltf::colormap::{ColorBy, VertexAttribute, vertex_colors};
use crate::formats::gltf::plot::{PlotStyle, new_plot_material};
use crate::formats::write::{MeshWriteError, Precision, check_mesh};

/// A unit normal for every vertex: `normals[v]` normalised where it is finite and not zero,
/// else the area-weighted normal of the triangles around `v`, else +Z.
fn unit_normals(
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    normals: &[[f32; 3]],
) -> Vec<[f32; 3]> {
    let normalise = |n: [f64; 3]| -> Option<[f32; 3]> {
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        (len.is_finite() && len > 1e-30).then(|| n.map(|c| (c / len) as f32))
    };
    let mut out: Vec<Option<[f32; 3]>> = normals
        .iter()
        .map(|n| normalise(n.map(f64::from)))
        .collect();
    if out.iter().any(Option::is_none) {
        let mut sums = vec![[0.0f64; 3]; positions.len()];
        for t in triangles {
            let [a, b, c] = t.map(|v| positions[v as usize].map(f64::from));
            let (u, w) = (
                [0, 1, 2].map(|k| b[k] - a[k]),
                [0, 1, 2].map(|k| c[k] - a[k]),
            );
            let n = [
                u[1] * w[2] - u[2] * w[1],
                u[2] * w[0] - u[0] * w[2],
                u[0] * w[1] - u[1] * w[0],
            ];
            for &v in t {
                for k in 0..3 {
                    sums[v as usize][k] += n[k];
                }
            }
        }
        for (v, n) in out.iter_mut().enumerate() {
            if n.is_none() {
                *n = normalise(sums[v]);
            }
        }
    }
    out.into_iter()
        .map(|n| n.unwrap_or([0.0, 0.0, 1.0]))
        .collect()
}

/// A minimal valid GLB for a mesh that was not glTF: one scene, one node, one mesh with one
/// triangle primitive (POSITION with min/max, optional NORMAL, u32 indices, the attributes
/// and, with `color`, `COLOR_0` in `style`'s colormap, its material by `style`'s rule: the unlit
/// plot material but for `keep`, and its legend in the asset's `extras`; without `color`, the
/// lit plot material). Attributes follow the same rules as in
/// [`augment_gltf`](crate::formats::gltf::augment_gltf) (NaN written as 0 plus `<NAME>_VALID`).
///
/// Positions are written as f32; non-finite ones (which a validated mesh never has) as 0.
/// Normals that are not finite or zero are replaced by the area-weighted triangle normal (glTF
/// requires unit normals). Without vertices the document has no scene; without triangles the
/// vertices are written as POINTS.
///
/// # Panics
/// If an attribute, `color` or `normals` does not have one entry per vertex, if an index is out
/// of range, or if the output would exceed 4 GiB.
pub fn mesh_to_glb(
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
    attributes: &[VertexAttribute],
    color: Option<&ColorBy>,
    style: &PlotStyle,
    normals: Option<&[[f32; 3]]>,
) -> Vec<u8> {
    let n = positions.len();
    for a in attributes {
        a.assert_fits(n, &format!("attribute {}", a.name));
    }
    assert!(
        color.is_none_or(|c| c.values.len() == n),
        "ColorBy: one value per vertex"
    );
    assert!(
        normals.is_none_or(|v| v.len() == n),
        "normals: one per vertex"
    );
    assert!(
        triangles.iter().flatten().all(|&v| (v as usize) < n),
        "a triangle index is out of range"
    );

    let mut out = Builder {
        doc: Map::new(),
        bin: Vec::new(),
    };
    out.doc.insert(
        "asset".into(),
        json!({"version": "2.0", "generator": concat!("beltrami ", env!("CARGO_PKG_VERSION"))}),
    );
    if n == 0 {
        return out.glb().expect("tiny"); // `asset` alone is a valid glTF document
    }
    out.doc.insert("scene".into(), json!(0));
    let p32: Vec<[f32; 3]> = positions
        .iter()
        .map(|p| p.map(|c| if c.is_finite() { c as f32 } else { 0.0 }))
        .collect();
    let position = out.positions(&p32, None);
    let mut attrs = Map::new();
    attrs.insert("POSITION".into(), json!(position));
    if let Some(normals) = normals {
        let unit = unit_normals(&p32, triangles, normals);
        let a = out.floats(unit.as_flattened(), "VEC3", n);
        attrs.insert("NORMAL".into(), json!(a));
    }
    for a in attributes {
        let valid = a.values.iter().any(|x| !x.is_finite());
        for (name, accessor) in out.attribute(&a.name, a.components, &a.values, valid) {
            attrs.insert(name, json!(accessor));
        }
    }
    if let Some(c) = color {
        let (name, accessor) = out.colors(&vertex_colors(c, style.colormap));
        attrs.insert(name, json!(accessor));
        style.write_legend(&mut out);
    }
    let material = match color {
        Some(_) => new_plot_material(&mut out, style),
        None => out.plot_material(),
    };
    let mut primitive = json!({"attributes": attrs, "material": material});
    if triangles.is_empty() {
        primitive["mode"] = json!(0);
    } else {
        let bytes: Vec<u8> = triangles
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let indices = out.accessor(
            &bytes,
            None,
            Some(ELEMENT_ARRAY_BUFFER),
            json!({"componentType": UNSIGNED_INT, "count": 3 * triangles.len(), "type": "SCALAR"}),
        );
        primitive["indices"] = json!(indices);
    }
    out.push("meshes", json!({"name": "mesh", "primitives": [primitive]}));
    out.push("nodes", json!({"name": "mesh", "mesh": 0}));
    out.push("scenes", json!({"nodes": [0]}));
    let merged = json!({"byteLength": out.bin.len()});
    out.push("buffers", merged);
    out.glb().expect("the mesh fits in a GLB file (4 GiB)")
}

/// A minimal GLB of a mesh that did not come as glTF ([`mesh_to_glb`]: one
/// scene, node, mesh and triangle primitive, POSITION with min/max, u32 indices) with unit
/// NORMALs computed on the welded geometry
/// ([`welded_vertex_normals`], the engine's), so that copies of a vertex (an STL
/// soup's corners, an OBJ's seams) shade as one smooth surface.
///
/// # Errors
/// A coordinate that is not finite or outside the `f32` range, an index out of range, or a
/// mesh beyond the 4 GiB of a GLB file.
pub fn mesh_glb(positions: &[[f64; 3]], triangles: &[[u32; 3]]) -> Result<Vec<u8>, MeshWriteError> {
    check_mesh(positions, triangles, Precision::F32, None)?;
    // 12 bytes per position, 12 per normal, 12 per triangle, and the JSON.
    let estimate = 24 * positions.len() as u64 + 12 * triangles.len() as u64 + 4096;
    if estimate > u32::MAX as u64 {
        return Err(MeshWriteError::TooLarge(
            "a GLB file holds at most 4 GiB".into(),
        ));
    }
    let normals: Vec<[f32; 3]> = welded_vertex_normals(positions, triangles)
        .iter()
        .map(|n| n.map(|c| c as f32))
        .collect();
    let style = PlotStyle::default(); // not used: no colours
    Ok(mesh_to_glb(
        positions,
        triangles,
        &[],
        None,
        &style,
        Some(&normals),
    ))
}

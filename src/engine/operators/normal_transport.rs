//! Normals that follow a moved surface: new unit vertex normals for new positions, with
//! authored normals and tangents turned by the smallest rotation of their vertex's geometric
//! normal (Rodrigues) instead of replaced by it, and groups of copies split at hard edges.
//! The glTF smoothing output uses them ([`grouped_normals`], [`turned_tangent`]), and the
//! minimal GLB of a non-glTF mesh takes [`welded_vertex_normals`].
//!
//! Geometric normals are angle-weighted averages of the incident faces' unit normals
//! (Thürmer and Wüthrich 1998) on the welded geometry (bit-identical positions are one
//! vertex). Everything is in f64; the private vector helpers keep the exact operation order
//! the outputs were fixed with (the engine's generic `vector` helpers sum from 0.0, which can
//! differ in the sign of a zero).

use crate::engine::mesh::weld::exact_weld_map;

/// `a - b`.
pub fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `a x b`.
pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `a . b`, summed left to right.
pub fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `|a|`.
pub fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// `a / |a|`, or `None` for a zero or non-finite vector.
pub fn unit(a: [f64; 3]) -> Option<[f64; 3]> {
    let len = norm(a);
    (len > 0.0 && len.is_finite()).then(|| a.map(|c| c / len))
}

/// Exact welding ([`exact_weld_map`], the default weld): the welded vertex of every
/// vertex, numbered in order of first appearance, and the welded count.
fn weld_exact(positions: &[[f64; 3]]) -> (Vec<u32>, usize) {
    exact_weld_map(positions)
        .unwrap_or_else(|| ((0..positions.len() as u32).collect(), positions.len()))
}

const NONE: u32 = u32::MAX;

/// A vertex's new normal, and the rotation its group's geometric normal underwent.
#[derive(Debug, Clone, Copy)]
pub struct NewNormal {
    pub normal: [f64; 3],
    /// `(old, new)` unit geometric normals of the vertex's group, where both exist: the
    /// rotation that carried the input normal, which the input tangent follows.
    pub turn: Option<([f64; 3], [f64; 3])>,
}

/// Copies of each welded vertex (bit-identical `positions`) split into groups whose
/// `input_normals` agree within `hard_edge_angle` (a copy without an input normal joins the
/// first group of its vertex).
struct NormalGroups {
    /// The welded vertex of every vertex, and how many there are.
    welded: Vec<u32>,
    welded_count: usize,
    /// The group of every vertex.
    group: Vec<u32>,
    /// Per group: the first unit input normal of its copies, if any.
    representative: Vec<Option<[f64; 3]>>,
    /// Per group: the sum of its copies' unit input normals.
    authored_sum: Vec<[f64; 3]>,
}

fn normal_groups(
    positions: &[[f64; 3]],
    input_normals: &[Option<[f64; 3]>],
    hard_edge_angle: f64,
) -> NormalGroups {
    let (welded, welded_count) = weld_exact(positions);
    let cos_limit = hard_edge_angle.cos();
    // Groups of copies per welded vertex, as linked lists.
    let mut group = vec![0u32; positions.len()];
    let mut first_group = vec![NONE; welded_count];
    let mut next_group: Vec<u32> = Vec::new();
    let mut representative: Vec<Option<[f64; 3]>> = Vec::new();
    let mut authored_sum: Vec<[f64; 3]> = Vec::new();
    for (v, n) in input_normals.iter().enumerate() {
        let n = n.and_then(unit);
        let w = welded[v] as usize;
        let (mut g, mut last) = (first_group[w], NONE);
        while g != NONE {
            let agrees = match (n, representative[g as usize]) {
                (Some(a), Some(b)) => dot(a, b) >= cos_limit,
                _ => true,
            };
            if agrees {
                break;
            }
            last = g;
            g = next_group[g as usize];
        }
        if g == NONE {
            g = representative.len() as u32;
            representative.push(n);
            authored_sum.push([0.0; 3]);
            next_group.push(NONE);
            if last == NONE {
                first_group[w] = g;
            } else {
                next_group[last as usize] = g;
            }
        } else if representative[g as usize].is_none() {
            representative[g as usize] = n;
        }
        if let Some(n) = n {
            let sum = &mut authored_sum[g as usize];
            for c in 0..3 {
                sum[c] += n[c];
            }
        }
        group[v] = g;
    }
    NormalGroups {
        welded,
        welded_count,
        group,
        representative,
        authored_sum,
    }
}

/// Unit area-weighted vertex normals of `positions`: per group of copies ([`NormalGroups`]:
/// bit-identical positions whose `input_normals` agree within `hard_edge_angle`), the
/// normalised sum of `(p1 - p0) x (p2 - p0)` (twice the area times the unit normal) of the
/// triangles at its copies. `None` for a vertex whose group touches no triangle of area: the
/// caller keeps what it had. Used for the normals of a smoothed PLY.
pub fn area_weighted_normals(
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
    input_normals: &[Option<[f64; 3]>],
    hard_edge_angle: f64,
) -> Vec<Option<[f64; 3]>> {
    let groups = normal_groups(positions, input_normals, hard_edge_angle);
    let mut sums = vec![[0.0; 3]; groups.representative.len()];
    for t in triangles {
        let p = t.map(|v| positions[v as usize]);
        let face = cross(sub(p[1], p[0]), sub(p[2], p[0]));
        for &v in t {
            let sum = &mut sums[groups.group[v as usize] as usize];
            for c in 0..3 {
                sum[c] += face[c];
            }
        }
    }
    groups
        .group
        .iter()
        .map(|&g| unit(sums[g as usize]))
        .collect()
}

/// Unit vertex normals for the new `positions` (see the module docs). Copies of a welded
/// vertex whose `input_normals` agree within `hard_edge_angle` form a group (a copy without
/// an input normal joins the first group of its vertex); each group's geometric normal is the
/// angle-weighted sum of its copies' face normals, before (`old_positions`) and after. A group
/// with input normals gets their mean turned by the smallest rotation from its old geometric
/// normal to its new one, so authored normals keep what they add to the geometry (a vertex
/// that does not move keeps its normal exactly); a group without gets its new geometric
/// normal. Fallbacks: the whole welded vertex's sum, then the input normal, then +Z.
pub fn grouped_normals(
    old_positions: &[[f64; 3]],
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
    input_normals: &[Option<[f64; 3]>],
    hard_edge_angle: f64,
) -> Vec<NewNormal> {
    let NormalGroups {
        welded,
        welded_count,
        group,
        representative,
        authored_sum,
    } = normal_groups(positions, input_normals, hard_edge_angle);

    // Angle-weighted face normals per group and per welded vertex, of one set of positions.
    let geometric = |positions: &[[f64; 3]]| {
        let mut group_sum = vec![[0.0; 3]; representative.len()];
        let mut welded_sum = vec![[0.0; 3]; welded_count];
        for t in triangles {
            let p = t.map(|v| positions[v as usize]);
            let Some(face) = unit(cross(sub(p[1], p[0]), sub(p[2], p[0]))) else {
                continue; // degenerate (also a face collapsed by the welding)
            };
            for k in 0..3 {
                let a = sub(p[(k + 1) % 3], p[k]);
                let b = sub(p[(k + 2) % 3], p[k]);
                let angle = norm(cross(a, b)).atan2(dot(a, b));
                let v = t[k] as usize;
                for (sum, i) in [
                    (&mut group_sum, group[v] as usize),
                    (&mut welded_sum, welded[v] as usize),
                ] {
                    for c in 0..3 {
                        sum[i][c] += angle * face[c];
                    }
                }
            }
        }
        (0..positions.len())
            .map(|v| {
                unit(group_sum[group[v] as usize]).or_else(|| unit(welded_sum[welded[v] as usize]))
            })
            .collect::<Vec<_>>()
    };
    let after = geometric(positions);
    let before = if input_normals.iter().any(Option::is_some) {
        geometric(old_positions)
    } else {
        vec![None; positions.len()]
    };
    (0..positions.len())
        .map(|v| {
            let authored = unit(authored_sum[group[v] as usize]);
            match (authored, before[v], after[v]) {
                (Some(a), Some(old), Some(new)) => NewNormal {
                    normal: unit(rotate(a, old, new)).unwrap_or(new),
                    turn: Some((old, new)),
                },
                (_, _, Some(new)) => NewNormal {
                    normal: new,
                    turn: None,
                },
                (_, _, None) => NewNormal {
                    normal: input_normals[v].and_then(unit).unwrap_or([0.0, 0.0, 1.0]),
                    turn: None,
                },
            }
        })
        .collect()
}

/// Unit normals of a mesh given without normals, on its welded geometry: the angle-weighted
/// average of the incident faces' unit normals, summed over every copy of a vertex
/// (bit-identical positions), so that seams and triangle soups shade smoothly. A vertex no
/// non-degenerate face uses gets +Z. Used for the GLB output of non-glTF meshes.
pub fn welded_vertex_normals(positions: &[[f64; 3]], triangles: &[[u32; 3]]) -> Vec<[f64; 3]> {
    grouped_normals(
        positions,
        positions,
        triangles,
        &vec![None; positions.len()],
        std::f64::consts::PI,
    )
    .into_iter()
    .map(|n| n.normal)
    .collect()
}

/// The input tangent `t` turned with its vertex's normal group, then made orthogonal to the
/// new normal ([`reorthogonalised`]; the turn keeps an orthogonal input orthogonal, so this
/// only removes rounding and what the input itself had off).
pub fn turned_tangent(t: [f64; 4], n: NewNormal, input_normal: Option<[f64; 3]>) -> [f64; 4] {
    match n.turn {
        Some((old, new)) => {
            let xyz = rotate([t[0], t[1], t[2]], old, new);
            reorthogonalised([xyz[0], xyz[1], xyz[2], t[3]], n.normal, Some(n.normal))
        }
        None => reorthogonalised(t, n.normal, input_normal),
    }
}

/// The tangent `t` (xyz, w) made orthogonal to the unit normal `n` and normalised, `w` as
/// `+1` or `-1`; see the module docs.
pub fn reorthogonalised(t: [f64; 4], n: [f64; 3], old_normal: Option<[f64; 3]>) -> [f64; 4] {
    let w = if t[3] < 0.0 { -1.0 } else { 1.0 };
    let xyz = [t[0], t[1], t[2]];
    let project = |a: [f64; 3]| {
        let d = dot(a, n);
        [a[0] - d * n[0], a[1] - d * n[1], a[2] - d * n[2]]
    };
    let length = norm(xyz);
    let gram_schmidt = project(xyz);
    let tangent = if length > 0.0 && norm(gram_schmidt) > 1e-6 * length {
        unit(gram_schmidt)
    } else {
        None
    }
    .or_else(|| {
        let old = old_normal.and_then(unit)?;
        unit(project(rotate(xyz, old, n)))
    })
    .unwrap_or_else(|| any_perpendicular(n));
    [tangent[0], tangent[1], tangent[2], w]
}

/// `v` turned by the smallest rotation taking unit `from` to unit `to` (Rodrigues).
pub fn rotate(v: [f64; 3], from: [f64; 3], to: [f64; 3]) -> [f64; 3] {
    let axis = cross(from, to);
    let (sin, cos) = (norm(axis), dot(from, to));
    let Some(k) = unit(axis) else {
        return if cos >= 0.0 { v } else { v.map(|c| -c) };
    };
    let kv = cross(k, v);
    let kd = dot(k, v) * (1.0 - cos);
    [0, 1, 2].map(|i| v[i] * cos + kv[i] * sin + k[i] * kd)
}

/// A unit vector perpendicular to unit `n`.
fn any_perpendicular(n: [f64; 3]) -> [f64; 3] {
    let helper = if n[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    unit(cross(n, helper)).unwrap_or([1.0, 0.0, 0.0])
}

//! Welding: merging vertices that share a position.
//!
//! Real meshes are often split at seams (glTF, OBJ exported per UV island) or given as a
//! triangle soup (STL). The paper's operators need the 1-ring, so the geometry is computed on
//! the welded mesh and every input copy gets its welded vertex's values through
//! [`Welded::input_to_welded`].

use hashbrown::HashMap;
use rayon::prelude::*;

use super::SurfaceMesh;
use crate::engine::error::MeshError;
use crate::engine::parallel::split_rows_mut;
use crate::engine::vector::{norm2, sub};

/// How coincident vertices are found.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum WeldMode {
    /// Keep every vertex as given.
    None,
    /// Merge vertices with bit-identical coordinates (`-0.0` equals `0.0`). The default: it
    /// never merges two points a client meant to be distinct.
    #[default]
    Exact,
    /// Merge each vertex into the first earlier representative within this Euclidean distance
    /// (mesh units, > 0). Not transitive: a chain of points each within the tolerance of the
    /// next is not collapsed into one.
    Tolerance(f64),
}

/// A welded mesh and the maps back to the input.
#[derive(Debug, Clone)]
pub struct Welded<const N: usize> {
    /// The mesh the geometry is computed on. Welded vertices are numbered in order of first
    /// appearance in the input and keep that first copy's position.
    pub mesh: SurfaceMesh<N>,
    /// `input_to_welded[v]` is the welded vertex of input vertex `v`; `None` means the identity
    /// (nothing was merged).
    pub input_to_welded: Option<Vec<u32>>,
    /// Input faces that collapsed (two corners welded together) and were dropped, ascending.
    pub collapsed_faces: Vec<u32>,
    /// Number of input vertices merged into an earlier one.
    pub merged_vertices: usize,
}

impl<const N: usize> Welded<N> {
    /// The welded vertex of input vertex `v`.
    #[inline]
    pub fn welded_vertex(&self, v: usize) -> usize {
        self.input_to_welded.as_ref().map_or(v, |m| m[v] as usize)
    }

    /// Number of input vertices.
    pub fn input_vertex_count(&self) -> usize {
        self.input_to_welded
            .as_ref()
            .map_or(self.mesh.vertex_count(), Vec::len)
    }

    /// Expands a per-welded-vertex array into input vertex order.
    pub fn expand<T: Copy>(&self, welded_values: &[T]) -> Vec<T> {
        match &self.input_to_welded {
            None => welded_values.to_vec(),
            Some(map) => map.iter().map(|&w| welded_values[w as usize]).collect(),
        }
    }
}

/// Welds `mesh` by `mode`. Fails only if every face collapses.
pub fn weld<const N: usize>(mesh: SurfaceMesh<N>, mode: WeldMode) -> Result<Welded<N>, MeshError> {
    let map = match mode {
        WeldMode::None => None,
        WeldMode::Exact => exact_map(mesh.positions()),
        WeldMode::Tolerance(distance) => {
            if !(distance > 0.0 && distance.is_finite()) {
                return Err(MeshError::Dimension(format!(
                    "the weld tolerance must be a positive finite distance, got {distance}"
                )));
            }
            tolerance_map(mesh.positions(), distance)
        }
    };
    let Some((map, welded_count)) = map else {
        return Ok(Welded {
            mesh,
            input_to_welded: None,
            collapsed_faces: Vec::new(),
            merged_vertices: 0,
        });
    };
    let (positions, faces) = mesh.into_parts();
    let input_count = positions.len();
    let mut welded_positions = vec![[0.0; N]; welded_count];
    let mut seen = vec![false; welded_count];
    for (v, &w) in map.iter().enumerate() {
        if !seen[w as usize] {
            seen[w as usize] = true;
            welded_positions[w as usize] = positions[v];
        }
    }
    let mut collapsed_faces = Vec::new();
    let mut welded_faces = Vec::with_capacity(faces.len());
    for (face, f) in faces.iter().enumerate() {
        let g = f.map(|v| map[v as usize]);
        if g[0] == g[1] || g[1] == g[2] || g[0] == g[2] {
            collapsed_faces.push(face as u32);
        } else {
            welded_faces.push(g);
        }
    }
    if welded_faces.is_empty() {
        return Err(MeshError::Empty {
            vertices: welded_count,
            faces: 0,
        });
    }
    Ok(Welded {
        mesh: SurfaceMesh::from_valid_parts(welded_positions, welded_faces),
        input_to_welded: Some(map),
        collapsed_faces,
        merged_vertices: input_count - welded_count,
    })
}

/// Bit pattern of a coordinate with `-0.0` folded onto `0.0` (NaN cannot occur: validated).
#[inline]
fn key_bits(c: f64) -> u64 {
    (c + 0.0).to_bits()
}

/// A 64-bit mix of a position's key bits (splitmix64 finaliser per component). Collisions are
/// harmless: equal hashes are compared exactly.
#[inline]
fn position_hash<const N: usize>(key: &[u64; N]) -> u64 {
    let mut h = 0x243f_6a88_85a3_08d3u64;
    for &k in key {
        let mut z = (h ^ k).wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        h = z ^ (z >> 31);
    }
    h
}

/// The map [`weld`] uses for [`WeldMode::Exact`], for positions alone (no mesh needed):
/// `(input_to_welded, welded_count)` with welded vertices numbered in order of first
/// appearance, or `None` if all positions are distinct. The glTF writer welds a smoothed mesh's
/// new positions with it, so that its normals join the copies the engine joined.
pub fn exact_weld_map<const N: usize>(positions: &[[f64; N]]) -> Option<(Vec<u32>, usize)> {
    exact_map(positions)
}

/// Input-to-welded map for exact welding, or `None` if all positions are distinct.
///
/// Sort-based and parallel: every vertex becomes one `u64`, its position's hash with the low
/// `index_bits` replaced by its index, and these are sorted (a radix partition on the top bits,
/// then small sorts), so copies of a position sit next to each other with the first appearance
/// first. The common case of no duplicates is decided by one parallel scan without building any
/// map. Hash prefixes shared by distinct positions (at least 33 hash bits remain) are harmless:
/// equal prefixes are compared exactly.
fn exact_map<const N: usize>(positions: &[[f64; N]]) -> Option<(Vec<u32>, usize)> {
    let key = |v: u32| positions[v as usize].map(key_bits);
    let index_bits = usize::BITS - positions.len().leading_zeros();
    let index_mask = (1u64 << index_bits) - 1;
    let keys: Vec<u64> = positions
        .par_iter()
        .enumerate()
        .with_min_len(WELD_CHUNK)
        .map(|(v, p)| (position_hash(&p.map(key_bits)) & !index_mask) | v as u64)
        .collect();
    let order = radix_sort(keys);
    let same_hash = |a: u64, b: u64| (a ^ b) <= index_mask;
    if !order.par_windows(2).any(|w| same_hash(w[0], w[1])) {
        return None;
    }
    let order: Vec<(u64, u32)> = order
        .iter()
        .map(|&k| (k >> index_bits, (k & index_mask) as u32))
        .collect();
    // representative[v]: the first input vertex with v's exact position.
    let mut representative: Vec<u32> = (0..positions.len() as u32).collect();
    let mut any_merged = false;
    let mut start = 0;
    while start < order.len() {
        let mut end = start + 1;
        while end < order.len() && order[end].0 == order[start].0 {
            end += 1;
        }
        // Runs are short (copies of one position, rarely a true hash collision): quadratic is fine.
        for i in start + 1..end {
            let v = order[i].1;
            if let Some(first) = order[start..i].iter().find(|(_, u)| key(*u) == key(v)) {
                representative[v as usize] = representative[first.1 as usize];
                any_merged = true;
            }
        }
        start = end;
    }
    if !any_merged {
        return None;
    }
    let mut map = vec![0u32; positions.len()];
    let mut next = 0u32;
    for v in 0..positions.len() {
        let r = representative[v] as usize;
        if r == v {
            map[v] = next;
            next += 1;
        } else {
            map[v] = map[r];
        }
    }
    Some((map, next as usize))
}

/// Vertices per parallel task of the weld's passes.
const WELD_CHUNK: usize = 4096;

/// Sorts `keys` ascending: a counting sort on the top bits into buckets of about 16 keys, then
/// each bucket sorted in place (in parallel). Hash keys are uniform, so the buckets are even;
/// about twice as fast as a comparison sort of the whole array.
fn radix_sort(keys: Vec<u64>) -> Vec<u64> {
    let bucket_bits = (usize::BITS - (keys.len() / 16).leading_zeros()).clamp(1, 16);
    let shift = u64::BITS - bucket_bits;
    let buckets = 1usize << bucket_bits;
    let mut offsets = vec![0usize; buckets + 1];
    for &k in &keys {
        offsets[(k >> shift) as usize + 1] += 1;
    }
    for b in 0..buckets {
        offsets[b + 1] += offsets[b];
    }
    let mut cursor = offsets.clone();
    let mut sorted = vec![0u64; keys.len()];
    for &k in &keys {
        let slot = &mut cursor[(k >> shift) as usize];
        sorted[*slot] = k;
        *slot += 1;
    }
    let buckets_per_task = (WELD_CHUNK / 16).max(1);
    split_rows_mut(&mut sorted, &offsets, buckets_per_task)
        .into_par_iter()
        .for_each(|(first, piece)| {
            let mut at = 0;
            for b in first..(first + buckets_per_task).min(buckets) {
                let len = offsets[b + 1] - offsets[b];
                piece[at..at + len].sort_unstable();
                at += len;
            }
        });
    sorted
}

/// Input-to-welded map for tolerance welding on a uniform grid of cell size `distance`, or
/// `None` if nothing merges.
fn tolerance_map<const N: usize>(
    positions: &[[f64; N]],
    distance: f64,
) -> Option<(Vec<u32>, usize)> {
    let cell_of = |p: &[f64; N]| -> [i64; N] { p.map(|c| (c / distance).floor() as i64) };
    let mut grid: HashMap<[i64; N], Vec<u32>> = HashMap::new();
    let mut representatives: Vec<u32> = Vec::new();
    let mut map = Vec::with_capacity(positions.len());
    let d2 = distance * distance;
    let neighbor_cells = 3usize.pow(N as u32);
    for (v, p) in positions.iter().enumerate() {
        let cell = cell_of(p);
        let mut found: Option<u32> = None;
        for code in 0..neighbor_cells {
            let mut c = cell;
            let mut rest = code;
            for axis in c.iter_mut() {
                *axis += (rest % 3) as i64 - 1;
                rest /= 3;
            }
            if let Some(reps) = grid.get(&c) {
                for &r in reps {
                    let q = &positions[representatives[r as usize] as usize];
                    if norm2(&sub(p, q)) <= d2 && found.is_none_or(|f| r < f) {
                        found = Some(r);
                    }
                }
            }
        }
        let w = found.unwrap_or_else(|| {
            let r = representatives.len() as u32;
            representatives.push(v as u32);
            grid.entry(cell).or_default().push(r);
            r
        });
        map.push(w);
    }
    let welded = representatives.len();
    (welded < positions.len()).then_some((map, welded))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::mesh::TriMesh;

    /// A unit square as a triangle soup: 6 vertices, two of them duplicated.
    fn soup() -> TriMesh {
        TriMesh::new(
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 1.0, 0.0],
                [-0.0, 0.0, 0.0],
                [1.0, 1.0, 0.0],
                [0.0, 1.0, 0.0],
            ],
            vec![[0, 1, 2], [3, 4, 5]],
        )
        .unwrap()
    }

    #[test]
    fn exact_weld_merges_identical_positions_including_signed_zero() {
        let w = weld(soup(), WeldMode::Exact).unwrap();
        assert_eq!(w.mesh.vertex_count(), 4);
        assert_eq!(w.merged_vertices, 2);
        assert_eq!(w.input_to_welded.as_deref(), Some(&[0, 1, 2, 0, 2, 3][..]));
        assert_eq!(w.mesh.faces(), &[[0, 1, 2], [0, 2, 3]]);
        assert_eq!(w.expand(&[10, 11, 12, 13]), vec![10, 11, 12, 10, 12, 13]);
    }

    #[test]
    fn no_duplicates_means_identity() {
        let m = TriMesh::new(
            vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            vec![[0, 1, 2]],
        )
        .unwrap();
        let w = weld(m.clone(), WeldMode::Exact).unwrap();
        assert!(w.input_to_welded.is_none());
        assert_eq!(w.mesh, m);
    }

    #[test]
    fn tolerance_weld_and_collapsed_faces() {
        let m = TriMesh::new(
            vec![
                [0.0; 3],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [1e-7, 0.0, 0.0],
                [1.0, 1e-7, 0.0],
                [0.5, -1.0, 0.0],
            ],
            vec![[0, 1, 2], [3, 5, 4], [0, 3, 5]],
        )
        .unwrap();
        assert_eq!(weld(m.clone(), WeldMode::Exact).unwrap().merged_vertices, 0);
        let w = weld(m, WeldMode::Tolerance(1e-6)).unwrap();
        assert_eq!(w.input_to_welded.as_deref(), Some(&[0, 1, 2, 0, 1, 3][..]));
        assert_eq!(w.collapsed_faces, vec![2]);
        assert_eq!(w.mesh.face_count(), 2);
        assert!(weld(soup(), WeldMode::Tolerance(-1.0)).is_err());
    }
}

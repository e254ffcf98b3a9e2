// The level of detail of large meshes: a coarse index buffer by vertex clustering, drawn while
// the camera moves (scene.js). It refers to the mesh's own vertices, so positions, normals, the
// shown values and their validity are the same arrays, and the colours the same colours.

/** Meshes with more vertices than this are drawn coarser while the camera moves. */
export const LOD_MIN_VERTICES = 200000;
/** About how many vertices the coarse index buffer keeps. */
export const LOD_TARGET_VERTICES = 50000;

/**
 * A coarse index buffer of an indexed triangle geometry by vertex clustering: the bounding box
 * is cut into cubic cells, every vertex stands for the first vertex of its cell, and a triangle
 * is kept (once) when its three vertices fall in three different cells. The cell size is chosen
 * so that between half and twice `target` cells are occupied (where the mesh allows). Indices
 * refer to the geometry's own vertices.
 */
export function clusterIndex(positions, index, target = LOD_TARGET_VERTICES) {
  const n = positions.length / 3;
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < 3 * n; i++) {
    const c = i % 3;
    if (positions[i] < lo[c]) lo[c] = positions[i];
    if (positions[i] > hi[c]) hi[c] = positions[i];
  }
  const extent = Math.max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) || 1;
  const cluster = (resolution) => {
    const cell = extent / resolution;
    const cells = new Map();
    const representative = new Uint32Array(n);
    const id = new Uint32Array(n);
    const at = (v, c) => Math.min(resolution - 1, Math.floor((positions[3 * v + c] - lo[c]) / cell));
    for (let v = 0; v < n; v++) {
      const key = (at(v, 0) * resolution + at(v, 1)) * resolution + at(v, 2);
      let k = cells.get(key);
      if (k === undefined) {
        k = cells.size;
        cells.set(key, k);
        representative[k] = v;
      }
      id[v] = k;
    }
    return { count: cells.size, id, representative };
  };
  // A surface's occupied cells grow with the square of the resolution: a pass at one resolution
  // predicts the next; stop within a factor 2 of the target (or when the guess stops moving). At
  // most 1023 cells a side, so that a cell's key stays a small integer, which a Map hashes fast.
  let resolution = 64;
  let clusters = cluster(resolution);
  for (let pass = 0; pass < 6; pass++) {
    if (clusters.count <= 2 * target && clusters.count >= target / 2) break;
    const next = Math.max(2, Math.min(1023, Math.round(resolution * Math.sqrt(target / clusters.count))));
    if (next === resolution) break;
    resolution = next;
    clusters = cluster(resolution);
  }
  const { count, id, representative } = clusters;
  // Each kept triangle as one number, its three cells sorted (the material is double-sided, so
  // the order does not matter); sorting the numbers puts repeats side by side.
  const keys = new Float64Array(index.length / 3);
  let m = 0;
  for (let t = 0; t < index.length; t += 3) {
    const a = id[index[t]];
    const b = id[index[t + 1]];
    const c = id[index[t + 2]];
    if (a === b || b === c || a === c) continue;
    const p = Math.min(a, b, c);
    const r = Math.max(a, b, c);
    const q = a + b + c - p - r;
    keys[m++] = (p * count + q) * count + r;
  }
  const sorted = keys.subarray(0, m).sort();
  const kept = [];
  for (let i = 0; i < m; i++) {
    if (i > 0 && sorted[i] === sorted[i - 1]) continue;
    const key = sorted[i];
    const r = key % count;
    const pq = (key - r) / count;
    const q = pq % count;
    const p = (pq - q) / count;
    kept.push(representative[p], representative[q], representative[r]);
  }
  return Uint32Array.from(kept);
}

// Colour maps and the quantities they show: which maps exist, which suits a quantity (diverging
// and symmetric about 0 for signed quantities, sequential for unsigned ones), the units of each
// quantity, and the default range (a percentile clip of the defined values).

// The tables are not a file of this folder: the service writes `/viewer/colormap_tables.js` from
// its own maps (src/service/http/routes/viewer.rs), so the page colours exactly as the GLB plots'
// COLOR_0 do, from one source.
import { COLORMAP_TABLES } from '../colormap_tables.js';

/**
 * Every colour map, keyed as the page names them; `table` is sRGB triples in [0, 1], evenly
 * spaced from low to high, under the service's name of the map (`?colormap=`).
 */
export const COLORMAPS = {
  coolwarm: { label: 'cool-warm (diverging)', table: COLORMAP_TABLES.cool_warm, diverging: true },
  viridis: { label: 'viridis', table: COLORMAP_TABLES.viridis, diverging: false },
  cividis: { label: 'cividis', table: COLORMAP_TABLES.cividis, diverging: false },
  rainbow: { label: 'rainbow (MeshLab)', table: COLORMAP_TABLES.rainbow, diverging: false },
};

/** sRGB of undefined vertices (50 % grey), as the service's GLB plot writes them. */
export const UNDEFINED_SRGB = [0.5, 0.5, 0.5];

/** The map's colour at `t` in [0, 1] (clamped), linearly interpolated, sRGB in [0, 1]. */
export function sampleColormap(name, t) {
  const table = COLORMAPS[name].table;
  const n = table.length / 3;
  const x = Math.min(1, Math.max(0, Number.isFinite(t) ? t : 0)) * (n - 1);
  const i = Math.min(n - 2, Math.floor(x));
  const f = x - i;
  return [0, 1, 2].map((c) => table[3 * i + c] * (1 - f) + table[3 * (i + 1) + c] * f);
}

/** The map as `width` RGBA8 sRGB texels, the texture the shader looks values up in. */
export function colormapTexels(name, width = 256) {
  const texels = new Uint8Array(4 * width);
  for (let i = 0; i < width; i++) {
    const rgb = sampleColormap(name, i / (width - 1));
    for (let c = 0; c < 3; c++) texels[4 * i + c] = Math.round(255 * rgb[c]);
    texels[4 * i + 3] = 255;
  }
  return texels;
}

/**
 * The quantities the page offers, in menu order (H first). `attribute` is the GLB attribute
 * the values come from (the service's `_NAME`, lower-cased by three.js's loader); `derive`
 * computes a quantity from others. `signed` picks a diverging map symmetric about 0. `units`
 * are in the mesh's length unit L.
 */
export const QUANTITIES = [
  { key: 'mean_curvature', label: 'H (mean curvature)', attribute: '_mean_curvature', signed: true, units: '1/L' },
  { key: 'gaussian_curvature', label: 'K (Gaussian curvature)', attribute: '_gaussian_curvature', signed: true, units: '1/L²' },
  { key: 'k1', label: 'k1 (max. principal)', attribute: '_k1', signed: true, units: '1/L' },
  { key: 'k2', label: 'k2 (min. principal)', attribute: '_k2', signed: true, units: '1/L' },
  { key: 'abs_mean_curvature', label: '|H|', derive: 'abs:mean_curvature', signed: false, units: '1/L' },
  { key: 'mixed_area', label: 'A_mixed (vertex area)', attribute: '_mixed_area', signed: false, units: 'L²' },
  { key: 'angle_defect', label: 'angle defect', attribute: '_angle_defect', signed: true, units: 'rad' },
  { key: 'integrated_mean_curvature', label: 'H·A (integrated H)', attribute: '_integrated_mean_curvature', signed: true, units: 'L' },
  { key: 'displacement', label: 'displacement |x′ − x| (smoothing)', derive: 'displacement', signed: false, units: 'L' },
  { key: 'normal_displacement', label: 'normal displacement (x′ − x)·n', derive: 'normal_displacement', signed: true, units: 'L' },
];

/**
 * The quantity list the page asks the service for (`?quantities=`): every scalar above and the
 * principal directions (the glyphs). Not `normals`: the GLB's NORMAL attribute holds them
 * already, and 12 bytes a vertex less matter on large meshes.
 */
export const REQUESTED_QUANTITIES = [
  'mean_curvature', 'gaussian_curvature', 'k1', 'k2', 'principal_direction_1',
  'principal_direction_2', 'mixed_area', 'angle_defect', 'integrated_mean_curvature',
].join(',');

/** The default map of a quantity: cool-warm for signed ones, viridis for the others. */
export function defaultColormap(quantity) {
  return quantity.signed ? 'coolwarm' : 'viridis';
}

/**
 * The default range of `values` (finite ones where `valid` is 1 or absent): the `lo`-th and
 * `hi`-th percentiles; for a signed quantity [-m, m] with m the larger magnitude of the two,
 * so that 0 sits in the middle of a diverging map. `[0, 0]` without defined values.
 */
export function percentileRange(values, valid, signed, lo = 2, hi = 98) {
  const defined = new Float32Array(values.length);
  let n = 0;
  for (let i = 0; i < values.length; i++) {
    const v = values[i];
    if (Number.isFinite(v) && (!valid || valid[i])) defined[n++] = v;
  }
  if (n === 0) return [0, 0];
  const sorted = defined.subarray(0, n).sort();
  const at = (p) => sorted[Math.min(n - 1, Math.max(0, Math.round((p / 100) * (n - 1))))];
  const [a, b] = [at(lo), at(hi)];
  if (signed) {
    const m = Math.max(Math.abs(a), Math.abs(b));
    return [-m, m];
  }
  return [a, b];
}

/** A number for labels: 4 significant digits, exponent form for very small or large values. */
export function formatValue(v) {
  if (!Number.isFinite(v)) return String(v);
  if (v === 0) return '0';
  const a = Math.abs(v);
  if (a >= 1e5 || a < 1e-3) return v.toExponential(3);
  return Number(v.toPrecision(4)).toString();
}

// The page: opening files (drop or file button), the jobs that analyse them, the controls
// that colour, show, smooth and download, and the panels that report. The 3D work is
// `scene.js`'s, the service calls `api.js`'s, the colour maps `colormaps.js`'s.
//
// One mesh makes two curvature jobs from the same upload: the values (every scalar, the
// normals and principal directions, fetched as GLB: geometry and values in one binary) and the
// status (`quantities=vertex_status`, fetched as JSON: the summary, the status of every
// vertex, where each glTF mesh starts). The `.npz` download is the values job's result fetched
// again as `.npz`; the smoothed mesh the smoothing job's result in the input's own format.

import * as api from './api.js';
import {
  COLORMAPS,
  QUANTITIES,
  REQUESTED_QUANTITIES,
  defaultColormap,
  formatValue,
  percentileRange,
  sampleColormap,
} from './colormaps.js';
import { View, loadModel } from './scene.js';

const $ = (id) => document.getElementById(id);

/** What the page holds; `window.beltramiViewer` exposes it to the browser tests. */
const state = {
  files: null, // the files opened (the upload is rebuilt from them for smoothing)
  name: '',
  /** `{model, valuesJob, status, upload}` for the input and, after smoothing, the smoothed mesh. */
  before: null,
  after: null,
  smoothJob: null,
  shown: 'before',
  quantity: 'mean_curvature',
  colormap: 'coolwarm',
  colormapChosen: false, // a map picked by hand stays when the quantity changes
  range: [0, 1],
  abort: null, // the AbortController of the running work
  stats: { loadToFirstFrameMs: null, requests: 0 },
};

const view = new View($('canvas'));
window.beltramiViewer = { state, view };

// ------------------------------------------------------------------------------ messages

function setBusy(label, fraction, cancellable = true) {
  $('job').hidden = false;
  $('job-label').textContent = label;
  $('progress').value = fraction;
  $('cancel').hidden = !cancellable;
  document.body.dataset.state = 'working';
}

function setIdle(which = 'ready') {
  $('job').hidden = true;
  document.body.dataset.state = which;
}

function clearProblem() {
  $('problem').hidden = true;
}

/** Shows an RFC 9457 problem: title, detail and every member naming the culprit. */
function showProblem(problem) {
  $('problem').hidden = false;
  $('problem-title').textContent = problem.title ?? 'Error';
  $('problem-detail').textContent = problem.detail ?? '';
  const members = $('problem-members');
  members.replaceChildren();
  for (const [key, value] of Object.entries(problem)) {
    if (['type', 'title', 'detail', 'status', 'instance'].includes(key)) continue;
    members.append(el('dt', key), el('dd', typeof value === 'object' ? JSON.stringify(value) : String(value)));
  }
  if (problem.status) members.append(el('dt', 'status'), el('dd', String(problem.status)));
  if (problem.type) members.append(el('dt', 'type'), el('dd', problem.type));
  setIdle('error');
}

function el(tag, text) {
  const e = document.createElement(tag);
  e.textContent = text;
  return e;
}

/** Runs `work(signal)` with the job panel's Cancel wired; problems are shown, not thrown. */
async function guarded(work) {
  state.abort?.abort();
  const abort = new AbortController();
  state.abort = abort;
  clearProblem();
  try {
    await work(abort.signal);
  } catch (e) {
    if (e instanceof api.Cancelled || abort.signal.aborted) {
      setIdle('cancelled');
      $('job').hidden = false;
      $('job-label').textContent = 'Cancelled';
      $('cancel').hidden = true;
    } else if (e instanceof api.ProblemError) {
      showProblem(e.problem);
    } else {
      console.error(e);
      showProblem({ title: 'The page failed', detail: String(e?.message ?? e) });
    }
  } finally {
    if (state.abort === abort) state.abort = null;
  }
}

/** Runs `work` beside the running job (a download): its problems are shown, nothing is cancelled. */
async function reporting(work) {
  try {
    await work();
  } catch (e) {
    showProblem(e instanceof api.ProblemError ? e.problem : { title: 'The page failed', detail: String(e?.message ?? e) });
  }
}

$('cancel').addEventListener('click', () => state.abort?.abort());

// ------------------------------------------------------------------------------ opening

/**
 * Analyses an upload: the values and status jobs side by side, with upload and job progress;
 * resolves to `{model, valuesJob, status, timing, upload}`.
 */
async function analyse(upload, signal, label) {
  const fractions = [0, 0, 0, 0]; // uploads, then jobs
  // When one job fails, the other is cancelled and its progress no longer reported.
  const sibling = new AbortController();
  signal.addEventListener('abort', () => sibling.abort());
  const report = (phase) =>
    sibling.signal.aborted || setBusy(`${label}: ${phase}`, fractions.reduce((a, b) => a + b, 0) / 4);
  const job = (query, k) =>
    api
      .runJob(`/v1/curvature?${query}`, upload, {
        signal: sibling.signal,
        onUpload: (f) => {
          fractions[k] = f;
          report('uploading');
        },
        onProgress: (j) => {
          fractions[k] = 1;
          fractions[2 + k] = j.progress ?? 0;
          report(j.status);
        },
      })
      .catch((e) => {
        sibling.abort();
        throw e;
      });
  report('uploading');
  const t0 = performance.now();
  const [valuesJob, statusJob] = await Promise.all([
    job(`quantities=${REQUESTED_QUANTITIES}`, 0),
    job('quantities=vertex_status', 1),
  ]);
  const t1 = performance.now();
  setBusy(`${label}: downloading the result`, 1);
  const [glb, status] = await Promise.all([
    api.fetchResult(valuesJob, 'model/gltf-binary'),
    api.fetchResultJson(statusJob),
  ]);
  const t2 = performance.now();
  const model = await loadModel(glb, status.meshes ?? null);
  // Milliseconds: upload and both jobs, fetching the results, reading the GLB.
  const timing = { jobsMs: t1 - t0, resultsMs: t2 - t1, loadMs: performance.now() - t2, glbBytes: glb.byteLength };
  return { model, valuesJob, status, timing, upload };
}

/** Opens dropped or chosen files: a PNG is denoised, anything else analysed as a mesh. */
function openFiles(fileList) {
  const files = [...fileList];
  if (files.length === 0) return;
  if (files.length === 1 && api.extensionOf(files[0].name) === 'png') {
    openField(files[0]);
    return;
  }
  const t0 = performance.now();
  guarded(async (signal) => {
    const upload = await api.uploadOf(files);
    const analysed = await analyse(upload, signal, upload.name);
    state.files = files;
    state.name = upload.name;
    state.before = analysed;
    state.after = null;
    state.smoothJob = null;
    state.shown = 'before';
    // A new mesh starts from H, its default map and the percentile range.
    state.quantity = 'mean_curvature';
    state.colormapChosen = false;
    document.querySelector('input[name=range-mode][value=percentile]').checked = true;
    $('before-after').hidden = true;
    $('download-smoothed').disabled = true;
    $('field-view').hidden = true;
    document.body.classList.add('has-model');
    pinned = false;
    showVertex(null);
    view.show(analysed.model, { fit: true });
    refreshQuantities();
    applyQuantity();
    refreshOverlays();
    showSummary();
    view.onFrame = () => {
      view.onFrame = null;
      state.stats.loadToFirstFrameMs = performance.now() - t0;
      state.stats.vertexCount = analysed.model.vertexCount;
      state.stats.timing = analysed.timing;
    };
    setIdle('ready');
  });
}

$('file').addEventListener('change', (e) => {
  openFiles(e.target.files);
  e.target.value = '';
});
document.addEventListener('dragover', (e) => {
  e.preventDefault();
  document.body.classList.add('dragging');
});
document.addEventListener('dragleave', () => document.body.classList.remove('dragging'));
document.addEventListener('drop', (e) => {
  e.preventDefault();
  document.body.classList.remove('dragging');
  openFiles(e.dataTransfer.files);
});

// ------------------------------------------------------------------------------ colouring

function current() {
  return state.shown === 'after' && state.after ? state.after : state.before;
}

/** The quantities the shown model has (or can derive), in menu order. */
function availableQuantities() {
  const model = current()?.model;
  if (!model) return [];
  const has = (name) => model.meshes.some((m) => m.userData.fields[name]);
  return QUANTITIES.filter((q) => {
    if (q.attribute) return has(q.attribute.slice(1));
    if (q.derive === 'abs:mean_curvature') return has('mean_curvature');
    return state.shown === 'after' && state.after && has('displacement');
  });
}

function refreshQuantities() {
  const select = $('quantity');
  const available = availableQuantities();
  select.replaceChildren(...available.map((q) => new Option(q.label, q.key)));
  if (!available.some((q) => q.key === state.quantity)) state.quantity = available[0]?.key ?? '';
  select.value = state.quantity;
}

/** A mesh's values of quantity `q` (derived ones computed once and kept) and their validity. */
function valuesOf(mesh, q) {
  const f = mesh.userData.fields;
  if (q.attribute) return f[q.attribute.slice(1)] ?? null;
  if (q.derive === 'abs:mean_curvature' && f.mean_curvature) {
    f.abs_mean_curvature ??= f.mean_curvature.map(Math.abs);
    return f.abs_mean_curvature;
  }
  return f[q.key] ?? null;
}

function validOf(mesh, q) {
  const v = mesh.userData.valid;
  if (q.attribute) return v[q.attribute.slice(1)] ?? null;
  if (q.derive === 'abs:mean_curvature') return v.mean_curvature ?? null;
  return null;
}

function quantityInfo() {
  return QUANTITIES.find((q) => q.key === state.quantity);
}

/** Binds the chosen quantity, picks its default map (unless one was chosen) and its range. */
function applyQuantity() {
  const q = quantityInfo();
  if (!q) return;
  if (!state.colormapChosen) {
    state.colormap = defaultColormap(q);
    $('colormap').value = state.colormap;
  }
  view.setColormap(state.colormap);
  view.bindValues(
    (m) => valuesOf(m, q),
    (m) => validOf(m, q),
  );
  applyRange();
}

/** The range from the percentile inputs, or the typed one; then the colour bar. */
function applyRange() {
  const q = quantityInfo();
  const model = current()?.model;
  if (!q || !model) return;
  const typed = document.querySelector('input[name=range-mode]:checked').value === 'typed';
  let range;
  if (typed) {
    range = [Number($('range-lo').value), Number($('range-hi').value)];
  } else {
    const all = collect(model, q);
    range = percentileRange(all.values, all.valid, q.signed, Number($('pct-lo').value), Number($('pct-hi').value));
    $('range-lo').value = formatValue(range[0]);
    $('range-hi').value = formatValue(range[1]);
  }
  state.range = range;
  view.setRange(range[0], range[1]);
  drawColorbar();
}

function collect(model, q) {
  const values = new Float32Array(model.vertexCount);
  const valid = new Uint8Array(model.vertexCount);
  let at = 0;
  for (const m of model.meshes) {
    const n = m.geometry.attributes.position.count;
    const v = valuesOf(m, q);
    if (v) {
      values.set(v, at);
      const ok = validOf(m, q);
      if (ok) valid.set(ok, at);
      else valid.fill(1, at, at + n);
    }
    at += n;
  }
  return { values, valid };
}

function drawColorbar() {
  const q = quantityInfo();
  const canvas = $('colorbar');
  const ctx = canvas.getContext('2d');
  for (let x = 0; x < canvas.width; x++) {
    const [r, g, b] = sampleColormap(state.colormap, x / (canvas.width - 1));
    ctx.fillStyle = `rgb(${r * 255},${g * 255},${b * 255})`;
    ctx.fillRect(x, 0, 1, canvas.height);
  }
  const [lo, hi] = state.range;
  const ticks = $('colorbar-ticks');
  ticks.replaceChildren();
  for (let k = 0; k <= 4; k++) {
    const s = el('span', formatValue(lo + ((hi - lo) * k) / 4));
    s.style.left = `${k * 25}%`;
    ticks.append(s);
  }
  const undefinedCount = countUndefined();
  $('colorbar-title').textContent =
    `${q.label} [${q.units}]` + (undefinedCount ? ` · grey: undefined (${undefinedCount} vertices)` : '');
}

function countUndefined() {
  const q = quantityInfo();
  let n = 0;
  for (const m of current()?.model.meshes ?? []) {
    const ok = validOf(m, q);
    if (ok) for (const v of ok) n += v ? 0 : 1;
  }
  return n;
}

$('quantity').addEventListener('change', (e) => {
  state.quantity = e.target.value;
  // A typed range is in the old quantity's units: the new one starts from its percentiles.
  document.querySelector('input[name=range-mode][value=percentile]').checked = true;
  applyQuantity();
});
$('colormap').replaceChildren(...Object.entries(COLORMAPS).map(([k, m]) => new Option(m.label, k)));
$('colormap').addEventListener('change', (e) => {
  state.colormap = e.target.value;
  state.colormapChosen = true;
  view.setColormap(state.colormap);
  drawColorbar();
});
for (const id of ['pct-lo', 'pct-hi']) $(id).addEventListener('change', applyRange);
for (const id of ['range-lo', 'range-hi']) {
  $(id).addEventListener('change', () => {
    document.querySelector('input[name=range-mode][value=typed]').checked = true;
    applyRange();
  });
}
for (const r of document.querySelectorAll('input[name=range-mode]')) r.addEventListener('change', applyRange);

// ------------------------------------------------------------------------------ display

function refreshOverlays() {
  const summary = current()?.status.summary;
  view.setOverlays({
    wireframe: $('wireframe').checked,
    glyphs: $('glyphs').checked,
    glyphLength: 0.6 * (summary?.mean_edge_length || 0.01),
  });
}

$('shading').addEventListener('change', (e) => view.setFlat(e.target.value === 'flat'));
$('wireframe').addEventListener('change', refreshOverlays);
$('glyphs').addEventListener('change', refreshOverlays);
$('reset-view').addEventListener('click', () => view.resetView());

// ------------------------------------------------------------------------------ summary

const SUMMARY_ROWS = [
  ['vertices', (r) => r.vertex_count],
  ['faces', (r) => r.face_count],
  ['total area [L²]', (r) => r.summary.total_area],
  ['Euler characteristic', (r) => r.summary.euler_characteristic],
  ['Gauss–Bonnet residual', (r) => r.summary.gauss_bonnet_residual],
  ['total Gaussian curvature', (r) => r.summary.total_gaussian_curvature],
  ['components', (r) => r.summary.components],
  ['boundary loops', (r) => r.summary.boundary_loops],
  ['mean edge length [L]', (r) => r.summary.mean_edge_length],
  ['non-manifold edges', (r) => r.summary.non_manifold_edges],
];

function showSummary() {
  const status = current()?.status;
  if (!status) return;
  $('summary').replaceChildren(
    ...SUMMARY_ROWS.flatMap(([label, get]) => {
      const v = get(status);
      return v === undefined ? [] : [el('dt', label), el('dd', typeof v === 'number' ? formatValue(v) : String(v))];
    }),
  );
  const counts = status.summary.status_counts ?? {};
  $('status-counts').replaceChildren(
    ...Object.entries(counts)
      .filter(([, n]) => n > 0)
      .flatMap(([k, n]) => [el('dt', k), el('dd', String(n))]),
  );
}

// ------------------------------------------------------------------------------ vertex info

function describe(picked) {
  const { mesh, index } = picked;
  const global = mesh.userData.vertexOffset + index;
  const p = picked.point;
  const lines = [`vertex ${global}` + (global !== index ? ` (primitive vertex ${index})` : '')];
  lines.push(`position  ${[p.x, p.y, p.z].map(formatValue).join(', ')}`);
  const status = current()?.status.vertex_status?.[global];
  if (status) lines.push(`status    ${status}`);
  const normal = mesh.geometry.attributes.normal;
  lines.push(`${'normal'.padEnd(28)}${[normal.getX(index), normal.getY(index), normal.getZ(index)].map(formatValue).join(', ')}`);
  for (const [name, values] of Object.entries(mesh.userData.fields)) {
    const size = values.length / mesh.geometry.attributes.position.count;
    const ok = mesh.userData.valid[name];
    const shown =
      ok && !ok[index]
        ? 'undefined'
        : Array.from(values.slice(size * index, size * index + size), formatValue).join(', ');
    lines.push(`${name.padEnd(28)}${shown}`);
  }
  return lines.join('\n');
}

let hoverTimer = 0;
let pinned = false;
$('canvas').addEventListener('pointermove', (e) => {
  if (pinned || e.buttons) return;
  clearTimeout(hoverTimer);
  // Picking walks every triangle: wait until the pointer rests, longer on large meshes.
  const delay = (current()?.model.vertexCount ?? 0) > 200000 ? 150 : 30;
  hoverTimer = setTimeout(() => showVertex(view.pick(e.clientX, e.clientY)), delay);
});
let downAt = null;
$('canvas').addEventListener('pointerdown', (e) => (downAt = [e.clientX, e.clientY]));
$('canvas').addEventListener('pointerup', (e) => {
  if (!downAt || Math.hypot(e.clientX - downAt[0], e.clientY - downAt[1]) > 3) return;
  const picked = view.pick(e.clientX, e.clientY);
  pinned = !!picked;
  showVertex(picked);
});

function showVertex(picked) {
  $('vertex-info').hidden = !picked;
  if (picked) $('vertex-info').textContent = describe(picked) + (pinned ? '\n(click again to release)' : '');
  view.mark(picked);
}

// ------------------------------------------------------------------------------ smoothing

function smoothQuery() {
  const method = $('smooth-method').value;
  const params = new URLSearchParams({
    method,
    steps: $('smooth-steps').value,
    time_step: $('smooth-time-step').value,
    preserve_volume: String($('smooth-preserve-volume').checked),
    fix_boundary: String($('smooth-fix-boundary').checked),
    rebuild_operator: String($('smooth-rebuild-operator').checked),
    solver: $('smooth-solver').value,
  });
  if (method === 'anisotropic') {
    params.set('threshold', $('smooth-threshold').value);
    params.set('min_weight', $('smooth-min-weight').value);
    params.set('mollify', $('smooth-mollify').value);
    params.set('mollifier', $('smooth-mollifier').value);
    params.set('straighten_features', String($('smooth-straighten-features').checked));
  }
  return params.toString();
}

$('smooth-method').addEventListener('change', (e) => {
  document.querySelector('.aniso').hidden = e.target.value !== 'anisotropic';
});
document.querySelector('.aniso').hidden = true;

$('smooth').addEventListener('click', () =>
  guarded(async (signal) => {
    const upload = await api.uploadOf(state.files);
    const smoothJob = await api.runJob(`/v1/smooth?${smoothQuery()}`, upload, {
      signal,
      onUpload: (f) => setBusy('smoothing: uploading', f / 3),
      onProgress: (j) => setBusy(`smoothing: ${j.status}`, 1 / 3 + (j.progress ?? 0) / 3),
    });
    setBusy('smoothing: downloading', 2 / 3);
    const glb = await api.fetchResult(smoothJob, 'model/gltf-binary');
    const smoothed = { body: new Blob([glb]), contentType: 'model/gltf-binary', name: 'smoothed.glb' };
    const after = await analyse(smoothed, signal, 'curvature of the smoothed mesh');
    addDisplacement(state.before.model, after.model);
    state.after = after;
    state.smoothJob = smoothJob;
    $('before-after').hidden = false;
    $('download-smoothed').disabled = false;
    document.querySelector('input[name=which][value=after]').checked = true;
    showWhich('after');
    setIdle('ready');
  }),
);

/** Per-vertex displacement |x' - x| and its normal component, on the smoothed model. */
function addDisplacement(before, after) {
  for (const m of after.meshes) {
    const b = before.meshes.find(
      (o) => o.userData.gltfMesh === m.userData.gltfMesh && o.userData.gltfPrimitive === m.userData.gltfPrimitive,
    );
    const p1 = m.geometry.attributes.position.array;
    const p0 = b?.geometry.attributes.position.array;
    if (!p0 || p0.length !== p1.length) continue;
    const n0 = b.geometry.attributes.normal.array;
    const count = p1.length / 3;
    const magnitude = new Float32Array(count);
    const normal = new Float32Array(count);
    for (let v = 0; v < count; v++) {
      const d = [0, 1, 2].map((k) => p1[3 * v + k] - p0[3 * v + k]);
      magnitude[v] = Math.hypot(...d);
      normal[v] = d[0] * n0[3 * v] + d[1] * n0[3 * v + 1] + d[2] * n0[3 * v + 2];
    }
    m.userData.fields.displacement = magnitude;
    m.userData.fields.normal_displacement = normal;
  }
}

function showWhich(which) {
  state.shown = which;
  view.show(current().model);
  refreshQuantities();
  applyQuantity();
  refreshOverlays();
  showSummary();
  showVertex(null);
}

for (const r of document.querySelectorAll('input[name=which]')) {
  r.addEventListener('change', (e) => showWhich(e.target.value));
}

// ------------------------------------------------------------------------------ downloads

function save(blob, name) {
  const url = URL.createObjectURL(blob);
  const a = document.createElement('a');
  a.href = url;
  a.download = name;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
}

const stem = () => state.name.replace(/\.[^.]*$/, '') + (state.shown === 'after' && state.after ? '-smoothed' : '');

/**
 * The curvature GLB of the shown model with `COLOR_0` baked for the quantity and range on
 * screen (in the service's viridis): a new job with `color_by` and `color_range` on the same
 * upload. Quantities the service does not compute (|H|, displacement) get the values job's
 * own result (`COLOR_0` of H over its 2nd to 98th percentile).
 */
async function curvatureGlb() {
  const shown = current();
  const q = quantityInfo();
  if (!q.attribute) return api.fetchResult(shown.valuesJob, 'model/gltf-binary');
  const query = new URLSearchParams({
    quantities: REQUESTED_QUANTITIES,
    color_by: q.key,
    color_range: state.range.join(','),
  });
  const job = await api.runJob(`/v1/curvature?${query}`, shown.upload, {
    onProgress: (j) => setBusy(`curvature GLB: ${j.status}`, j.progress ?? 0, false),
  });
  setIdle('ready');
  return api.fetchResult(job, 'model/gltf-binary');
}

$('download-glb').addEventListener('click', () =>
  reporting(async () => {
    const bytes = await curvatureGlb();
    save(new Blob([bytes], { type: 'model/gltf-binary' }), `${stem()}-curvature.glb`);
  }),
);
$('download-npz').addEventListener('click', () =>
  reporting(async () => {
    const bytes = await api.fetchResult(current().valuesJob, 'application/x-npz');
    save(new Blob([bytes], { type: 'application/x-npz' }), `${stem()}-curvature.npz`);
  }),
);
$('download-smoothed').addEventListener('click', () =>
  reporting(async () => {
    const ext = api.extensionOf(state.name);
    const gltf = ext === 'gltf' || ext === 'glb';
    const type = gltf ? 'model/gltf-binary' : api.mediaTypeOf(state.name);
    const bytes = await api.fetchResult(state.smoothJob, type === 'application/octet-stream' ? 'model/gltf-binary' : type);
    const outExt = gltf || type === 'application/octet-stream' ? 'glb' : ext;
    save(new Blob([bytes], { type }), `${state.name.replace(/\.[^.]*$/, '')}-smoothed.${outExt}`);
  }),
);
$('download-png').addEventListener('click', async () => save(await view.screenshot(), `${stem()}.png`));

// ------------------------------------------------------------------------------ fields

let fieldFile = null;

function fieldQuery() {
  return new URLSearchParams({ method: $('field-method').value, steps: $('field-steps').value }).toString();
}

/** Denoises a PNG with `/v1/fields/smooth` and shows it before and after. */
function openField(file) {
  fieldFile = file;
  guarded(async (signal) => {
    $('field-section').hidden = false;
    const job = await api.runJob(
      `/v1/fields/smooth?${fieldQuery()}`,
      { body: file, contentType: 'image/png', name: file.name },
      {
        signal,
        onUpload: (f) => setBusy(`${file.name}: uploading`, f / 2),
        onProgress: (j) => setBusy(`${file.name}: ${j.status}`, 0.5 + (j.progress ?? 0) / 2),
      },
    );
    const png = await api.fetchResult(job, 'image/png');
    for (const img of [$('field-before'), $('field-after')]) if (img.src) URL.revokeObjectURL(img.src);
    $('field-before').src = URL.createObjectURL(file);
    $('field-after').src = URL.createObjectURL(new Blob([png], { type: 'image/png' }));
    await Promise.all([$('field-before'), $('field-after')].map((i) => i.decode()));
    $('field-view').hidden = false;
    $('drop-hint').hidden = true;
    setIdle('ready');
  });
}

$('field-rerun').addEventListener('click', () => fieldFile && openField(fieldFile));

document.body.dataset.state = 'idle';

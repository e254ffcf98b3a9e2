#!/usr/bin/env node
// Runs client.js in headless Chromium against a Beltrami server and checks what it gets:
//
//   node docs/clients/web/check.mjs client|render BASE_URL MESH.obj
//
// client: curvature JSON through fetch (synchronous, and the 202 -> job -> result path of
//   `post`); the GLB plot of MESH.obj loaded by three.js's GLTFLoader, whose custom
//   attributes arrive lower-cased (`_mean_curvature`, never `_MEAN_CURVATURE`), `color`
//   holding COLOR_0.
// render: the plot of MESH.obj (untextured) and of a textured GLB of it (a checker texture,
//   textured_glb.mjs), rendered with a viewer's lights: its pixels must be the colormap's
//   colours (the GLB's own COLOR_0, in sRGB), many of them. Only an unlit, untextured plot
//   material (KHR_materials_unlit) gives that in every viewer.
// Prints one line per check; exits 1 on the first failure, naming it.
// Chromium is /usr/bin/chromium (or $CHROMIUM); WebGL through SwiftShader, no GPU needed.
import { createServer } from 'node:http';
import { readFile } from 'node:fs/promises';
import { existsSync } from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';
import { texturedGlb } from './textured_glb.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const [mode, base, meshPath] = process.argv.slice(2);
if (!['client', 'render'].includes(mode) || !base || !meshPath) {
  console.error('usage: check.mjs client|render BASE_URL MESH.obj');
  process.exit(2);
}
const executablePath = process.env.CHROMIUM ?? '/usr/bin/chromium';
if (!existsSync(executablePath)) {
  console.error(`${executablePath} is missing: apt-get install -y chromium (or set CHROMIUM)`);
  process.exit(1);
}
const meshText = await readFile(meshPath, 'utf8');

// The page's own origin (not the API's, so the fetches are cross-origin as in real use).
const files = {
  '/': ['index.html', 'text/html'],
  '/client.js': ['client.js', 'text/javascript'],
};
const fixtures = {
  '/fixtures/mesh.obj': [Buffer.from(meshText), 'model/obj'],
  '/fixtures/textured.glb': [texturedGlb(meshText), 'model/gltf-binary'],
};
const site = createServer(async (request, response) => {
  const url = new URL(request.url, 'http://page').pathname;
  try {
    let body, type;
    if (url === '/favicon.ico') {
      response.writeHead(204).end();
      return;
    } else if (files[url]) {
      body = await readFile(path.join(here, files[url][0]));
      type = files[url][1];
    } else if (fixtures[url]) {
      [body, type] = fixtures[url];
    } else if (url.startsWith('/three/') && !url.includes('..')) {
      body = await readFile(path.join(here, 'node_modules', url.slice(1)));
      type = 'text/javascript';
    } else {
      throw new Error('not found');
    }
    response.writeHead(200, { 'Content-Type': type }).end(body);
  } catch {
    response.writeHead(404).end();
  }
});
await new Promise((done) => site.listen(0, '127.0.0.1', done));
const pageUrl = `http://127.0.0.1:${site.address().port}/`;

const browser = await chromium.launch({
  executablePath,
  args: ['--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
});
let failed = false;
try {
  const page = await browser.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => m.type() === 'error' && errors.push(m.text()));
  await page.goto(pageUrl);
  const results = await page.evaluate(inPage, { mode, base });
  for (const [name, ok, detail] of results) {
    console.log(`${ok ? 'ok  ' : 'FAIL'} ${name}: ${detail}`);
    if (!ok) failed = true;
  }
  if (errors.length) {
    console.log(`FAIL page errors: ${errors.join('; ')}`);
    failed = true;
  }
} finally {
  await browser.close();
  site.close();
}
process.exit(failed ? 1 : 0);

// ---------------------------------------------------------------- in the page

/** Every check, run in the page; returns [name, ok, detail] per check. */
async function inPage({ mode, base }) {
  const client = await import('/client.js');
  const results = [];
  const check = (name, ok, detail) => results.push([name, Boolean(ok), detail]);
  const fixture = async (name) => new Uint8Array(await (await fetch(`/fixtures/${name}`)).arrayBuffer());
  try {
    const mesh = await fixture('mesh.obj');
    if (mode === 'client') await clientChecks(mesh);
    if (mode === 'render') await renderChecks();
  } catch (e) {
    check('page', false, String(e.stack ?? e));
  }
  return results;

  async function clientChecks(mesh) {
    const json = await client.curvatureJson(base, mesh, 'model/obj');
    check('curvature JSON by fetch', json.vertex_count > 0 && json.mean_curvature.length === json.vertex_count,
      `${json.vertex_count} vertices, H[0] = ${json.mean_curvature[0]}`);
    const viaJob = await client.post(`${base}/v1/curvature`, mesh,
      { 'Content-Type': 'model/obj', Accept: 'application/json', Prefer: 'respond-async' });
    const jobJson = await viaJob.json();
    check('curvature through a job (202, Location, Retry-After)',
      JSON.stringify(jobJson.mean_curvature) === JSON.stringify(json.mean_curvature),
      `${viaJob.url.replace(base, '')}`);
    const gltf = await client.loadPlot(base, mesh, 'model/obj');
    const names = Object.keys(plotGeometry(gltf).attributes);
    check('GLTFLoader lower-cases custom attributes',
      names.includes('_mean_curvature') && !names.includes('_MEAN_CURVATURE') && names.includes('color'),
      names.join(' '));
  }

  function plotGeometry(gltf) {
    let geometry;
    gltf.scene.traverse((o) => { if (o.isMesh) geometry ??= o.geometry; });
    return geometry;
  }

  async function renderChecks() {
    for (const [label, name, type] of [['untextured OBJ', 'mesh.obj', 'model/obj'],
      ['textured GLB', 'textured.glb', 'model/gltf-binary']]) {
      const gltf = await client.loadPlot(base, await fixture(name), type);
      const geometry = plotGeometry(gltf);
      const canvas = document.getElementById('plot');
      const fresh = canvas.cloneNode();
      canvas.replaceWith(fresh);
      fresh.id = 'plot';
      const renderer = client.renderPlot(fresh, gltf);
      check(`${label}: plot pixels follow the colormap`, ...pixelsFollowColormap(renderer, geometry));
      renderer.dispose();
    }
  }

  /** The rendered object's pixels against the GLB's COLOR_0 colours (linear -> sRGB). */
  function pixelsFollowColormap(renderer, geometry) {
    const gl = renderer.getContext();
    const { drawingBufferWidth: w, drawingBufferHeight: h } = gl;
    const pixels = new Uint8Array(w * h * 4);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, pixels);
    // The colormap as the plot holds it: COLOR_0 (linear RGB) ordered by the plotted value
    // (`_mean_curvature`, the default color_by), each step between neighbours filled in linear
    // RGB as the rasteriser interpolates, then converted to sRGB as three.js outputs it.
    const color = geometry.attributes.color;
    const value = geometry.attributes._mean_curvature;
    const order = [...Array(color.count).keys()].filter((i) => Number.isFinite(value.getX(i)));
    order.sort((a, b) => value.getX(a) - value.getX(b));
    const ramp = [];
    for (const i of order) {
      const c = [color.getX(i), color.getY(i), color.getZ(i)];
      const last = ramp[ramp.length - 1];
      if (!last || c.some((x, k) => x !== last[k])) ramp.push(c);
    }
    const srgb = (c) => 255 * (c <= 0.0031308 ? 12.92 * c : 1.055 * c ** (1 / 2.4) - 0.055);
    const colors = [];
    for (let k = 0; k < ramp.length; k++) {
      const next = ramp[Math.min(k + 1, ramp.length - 1)];
      for (let t = 0; t < 1; t += 1 / 16) {
        colors.push(ramp[k].map((x, j) => srgb(x + t * (next[j] - x))));
      }
    }
    let object = 0, off = 0, worst = 0;
    const bins = new Set();
    for (let p = 0; p < w * h; p++) {
      const px = [pixels[4 * p], pixels[4 * p + 1], pixels[4 * p + 2]];
      if (px[0] + px[1] + px[2] === 0) continue; // the black background
      object++;
      let best = Infinity;
      for (const c of colors) {
        const d = Math.hypot(px[0] - c[0], px[1] - c[1], px[2] - c[2]);
        if (d < best) best = d;
      }
      worst = Math.max(worst, best);
      if (best > 12) off++;
      bins.add(px.map((v) => v >> 4).join());
    }
    const detail = `${object} of ${w * h} pixels are the object, ${off} of them more than 12/255 ` +
      `from the COLOR_0 ramp (worst ${worst.toFixed(1)}), ${bins.size} distinct colours ` +
      `(16 levels a channel), ramp of ${ramp.length} colours`;
    const ok = object > (w * h) / 10 && off <= object / 100 && bins.size >= 8;
    const why = ok ? '' : '; lights or a texture changed the colours: the plot needs an unlit, ' +
      'untextured material (KHR_materials_unlit)';
    return [ok, detail + why];
  }
}

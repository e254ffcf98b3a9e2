// The viewer in a real browser against the real release server (see harness.mjs): colouring
// read back from the canvas, quantity changes without requests, multi-file glTF, job progress
// and cancel, the smoothing round trip, problems, downloads checked by third-party readers,
// PNG denoising, and no request to any other origin. Screenshots: target/viewer-tests/.

import assert from 'node:assert/strict';
import { existsSync, readFileSync } from 'node:fs';
import path from 'node:path';
import { after, before, test } from 'node:test';
import { deflateSync } from 'node:zlib';
import * as h from './harness.mjs';

let server;
let viewer;
let page;

before(async () => {
  server = await h.startServer();
  viewer = await h.openViewer(server.base);
  page = viewer.page;
});

after(async () => {
  await viewer?.close();
  await server?.stop();
});

const requestCount = () => viewer.requests.length;

async function selectQuantity(key) {
  await page.selectOption('#quantity', key);
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
}

test('a sphere is coloured uniformly for H', async () => {
  await h.openFiles(page, [h.generated('sphere4.obj', 'sphere', '--levels', '4')]);
  const px = await h.canvasPixels(page);
  await h.screenshot(page, 'sphere-mean-curvature');
  assert.ok(px.count > 50000, `the sphere covers the view: ${px.count}`);
  // H = +1 everywhere, the range symmetric about 0: the warm end of cool-warm throughout.
  assert.ok(px.warm > 0.95, JSON.stringify(px));
  assert.ok(px.spread < 0.08, `one hue: ${JSON.stringify(px)}`);
  const stats = await page.evaluate(() => window.beltramiViewer.state.stats);
  assert.equal(stats.vertexCount, 1026);
  assert.ok(stats.loadToFirstFrameMs > 0);
  assert.match(await page.innerText('#summary'), /Euler characteristic\s+2/);
  assert.match(await page.innerText('#colorbar-title'), /H \(mean curvature\) \[1\/L\]/);
});

test('while the camera moves a large mesh is drawn coarse in the same colours, at rest whole', async () => {
  // The sphere of the test before, taken as large: above 100 vertices, about 200 kept.
  const full = await h.canvasPixels(page);
  const indices = () =>
    page.evaluate(() => {
      const g = window.beltramiViewer.view.model.meshes[0].geometry;
      return { drawn: g.index.count, full: g.userData.fullIndex.count, coarse: g.userData.coarseIndex?.count ?? 0 };
    });
  await page.evaluate(() => {
    const v = window.beltramiViewer.view;
    v.lod = { minVertices: 100, targetVertices: 200 };
    v.controls.dispatchEvent({ type: 'start' });
    v.render();
  });
  const moving = await indices();
  assert.ok(moving.coarse > 0 && moving.coarse < moving.full / 4, JSON.stringify(moving));
  assert.equal(moving.drawn, moving.coarse);
  const coarse = await h.canvasPixels(page);
  await h.screenshot(page, 'sphere-moving-coarse');
  assert.ok(coarse.warm > 0.95 && coarse.spread < 0.08, `the same colours: ${JSON.stringify(coarse)}`);
  assert.ok(Math.abs(coarse.count - full.count) < 0.05 * full.count, 'the same silhouette');
  await page.evaluate(() => window.beltramiViewer.view.controls.dispatchEvent({ type: 'end' }));
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  const rest = await indices();
  assert.equal(rest.drawn, rest.full, 'at rest the whole mesh');
  assert.equal((await h.canvasPixels(page)).hash, full.hash, 'the frame at rest is the frame before');
  await page.evaluate(() => {
    window.beltramiViewer.view.lod = { minVertices: 200000, targetVertices: 50000 };
  });
});

test('a saddle reaches both ends of the diverging map; changing the quantity needs no request', async () => {
  const saddle = h.inputFile('saddle.obj', h.saddleObj(40));
  await h.openFiles(page, [saddle]);
  const meanCurvature = await h.canvasPixels(page);
  await h.screenshot(page, 'saddle-mean-curvature');
  assert.ok(meanCurvature.warm > 0.05 && meanCurvature.cool > 0.05, JSON.stringify(meanCurvature));
  assert.ok(meanCurvature.grey > 0, 'the boundary vertices are undefined: grey');
  assert.match(await page.innerText('#status-counts'), /boundary\s+156/);
  assert.match(await page.innerText('#colorbar-title'), /grey: undefined \(156 vertices\)/);

  const before = requestCount();
  await selectQuantity('gaussian_curvature');
  const gaussian = await h.canvasPixels(page);
  await h.screenshot(page, 'saddle-gaussian-curvature');
  assert.notEqual(gaussian.hash, meanCurvature.hash);
  // K < 0 on the whole saddle: the cool half of the map only.
  assert.ok(gaussian.cool > 0.5 && gaussian.warm < 0.01, JSON.stringify(gaussian));
  await page.selectOption('#colormap', 'viridis');
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  const viridis = await h.canvasPixels(page);
  assert.notEqual(viridis.hash, gaussian.hash);
  await page.fill('#range-lo', '-2');
  await page.fill('#range-hi', '0');
  await page.dispatchEvent('#range-hi', 'change');
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  assert.notEqual((await h.canvasPixels(page)).hash, viridis.hash);
  assert.equal(requestCount(), before, 'quantity, map and range change on the GPU only');

  // Clicking the middle of the view shows that vertex's values.
  const box = await page.locator('#canvas').boundingBox();
  await page.mouse.click(box.x + box.width / 2, box.y + box.height / 2);
  const info = await page.innerText('#vertex-info');
  assert.match(info, /vertex \d+/);
  assert.match(info, /mean_curvature\s+\S+/);
  assert.match(info, /status\s+(ok|clamped)/);
  await h.screenshot(page, 'saddle-vertex-info');
  await page.mouse.click(box.x + box.width / 2, box.y + box.height / 2);
  await page.selectOption('#colormap', 'coolwarm');
});

test('a dropped torus, with glyphs, wireframe and flat shading', async () => {
  const torus = readFileSync(h.generated('torus.obj', 'torus', '--major', '1.2', '--minor', '1', '--nu', '96', '--nv', '48'));
  const before = requestCount();
  await page.evaluate(() => (document.body.dataset.state = 'opening'));
  const dataTransfer = await page.evaluateHandle((text) => {
    const dt = new DataTransfer();
    dt.items.add(new File([text], 'torus.obj', { type: 'model/obj' }));
    return dt;
  }, torus.toString());
  await page.dispatchEvent('#stage', 'drop', { dataTransfer });
  await h.waitState(page, 'ready');
  assert.ok(requestCount() > before, 'the drop started the analysis');
  const px = await h.canvasPixels(page);
  assert.ok(px.warm > 0.05 && px.cool > 0.01, `H changes sign on this torus: ${JSON.stringify(px)}`);
  await page.check('#glyphs');
  await page.check('#wireframe');
  await page.selectOption('#shading', 'flat');
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  assert.notEqual((await h.canvasPixels(page)).hash, px.hash);
  await h.screenshot(page, 'torus-glyphs-wireframe');
  await page.uncheck('#wireframe');
  await page.selectOption('#shading', 'smooth');
  // An oblique view (the one in docs/viewer.md).
  await page.evaluate(() => {
    const { view } = window.beltramiViewer;
    const d = view.camera.position.distanceTo(view.controls.target);
    view.camera.position.set(0, -0.55 * d, 0.72 * d);
    view.controls.update();
  });
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  await h.screenshot(page, 'torus-glyphs');
  await page.uncheck('#glyphs');
  await page.click('#reset-view');
});

test('a glTF with its .bin opens (multipart)', async () => {
  const [gltf, bin] = h.octahedronGltf('octa.bin');
  const files = [h.inputFile('octa.gltf', gltf), h.inputFile('octa.bin', bin)];
  const seen = [];
  const listener = (r) => r.method() === 'POST' && seen.push(r.headers()['content-type'] ?? '');
  page.on('request', listener);
  await h.openFiles(page, files);
  page.off('request', listener);
  assert.ok(seen.length >= 2 && seen.every((t) => t.startsWith('multipart/form-data')), seen.join(', '));
  const state = await page.evaluate(() => ({
    vertices: window.beltramiViewer.state.before.model.vertexCount,
    euler: window.beltramiViewer.state.before.status.summary.euler_characteristic,
  }));
  assert.deepEqual(state, { vertices: 6, euler: 2 });
  assert.ok((await h.canvasPixels(page)).count > 1000);
  await h.screenshot(page, 'gltf-multipart');
});

test('an async job shows progress and can be cancelled', async () => {
  await h.openFiles(page, [h.generated('sphere7.obj', 'sphere', '--levels', '7')]);
  await page.fill('#smooth-steps', '1000');
  await page.click('#smooth');
  await page.waitForFunction(
    () => /running/.test(document.getElementById('job-label').textContent) && document.getElementById('progress').value > 0.34,
    null,
    { timeout: 60000 },
  );
  await h.screenshot(page, 'job-progress');
  await page.click('#cancel');
  await h.waitState(page, 'cancelled');
  assert.equal(await page.innerText('#job-label'), 'Cancelled');
  const smoothPost = viewer.requests.findLast((r) => r.method === 'POST' && r.url.includes('/v1/smooth'));
  assert.ok(smoothPost);
  const deleted = viewer.requests.findLast((r) => r.method === 'DELETE');
  assert.ok(deleted && /\/v1\/jobs\/[0-9a-f]{32}$/.test(deleted.url), JSON.stringify(deleted));
  let job;
  for (let i = 0; i < 100; i++) {
    job = await (await fetch(deleted.url)).json();
    if (job.status === 'cancelled') break;
    await new Promise((r) => setTimeout(r, 100));
  }
  assert.equal(job.status, 'cancelled');
  await page.fill('#smooth-steps', '5');
});

test('smoothing round trip: before and after differ, the curvature of the result is shown', async () => {
  const noisy = h.saddleObj(30).replace(/^v (\S+) (\S+) (\S+)$/gm, (_, x, y, z) => {
    const jitter = 0.02 * Math.sin(1e4 * Number(x) * Number(y) + Number(x));
    return `v ${x} ${y} ${Number(z) + jitter}`;
  });
  await h.openFiles(page, [h.inputFile('noisy-saddle.obj', noisy)]);
  const beforePixels = await h.canvasPixels(page);
  await page.fill('#smooth-steps', '3');
  await page.evaluate(() => (document.body.dataset.state = 'smoothing'));
  await page.click('#smooth');
  await h.waitState(page, 'ready');
  const state = await page.evaluate(() => ({
    after: !!window.beltramiViewer.state.after,
    quantities: [...document.querySelectorAll('#quantity option')].map((o) => o.value),
    shown: window.beltramiViewer.state.shown,
  }));
  assert.deepEqual(
    { after: state.after, shown: state.shown, displacement: state.quantities.includes('displacement') },
    { after: true, shown: 'after', displacement: true },
  );
  const afterPixels = await h.canvasPixels(page);
  assert.notEqual(afterPixels.hash, beforePixels.hash, 'the smoothed mesh looks different');
  await h.screenshot(page, 'smoothed-mean-curvature');
  await selectQuantity('displacement');
  const displacement = await h.canvasPixels(page);
  assert.notEqual(displacement.hash, afterPixels.hash);
  assert.match(await page.innerText('#colorbar-title'), /displacement .*\[L\]/);
  await h.screenshot(page, 'smoothed-displacement');
  await page.check('input[name=which][value=before]');
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  assert.equal(await page.evaluate(() => window.beltramiViewer.state.shown), 'before');
  await page.check('input[name=which][value=after]');
});

test('downloads are read by third-party readers', async (t) => {
  // The smoothed saddle of the previous test is open.
  const download = async (button, name) => {
    const [d] = await Promise.all([page.waitForEvent('download'), page.click(button)]);
    const file = path.join(h.outDir, 'downloads', name);
    await d.saveAs(file);
    return file;
  };
  const glb = await download('#download-glb', 'curvature.glb');
  // COLOR_0 baked for the quantity and range on screen: a job with color_by and color_range.
  const range = await page.evaluate(() => window.beltramiViewer.state.range);
  const baked = viewer.requests.findLast((r) => r.method === 'POST' && r.url.includes('color_by='));
  assert.ok(baked, 'the GLB download asked for the colouring shown');
  const query = new URL(baked.url).searchParams;
  assert.equal(query.get('color_by'), 'mean_curvature');
  assert.deepEqual(query.get('color_range').split(',').map(Number), range);
  const npz = await download('#download-npz', 'curvature.npz');
  const smoothed = await download('#download-smoothed', 'smoothed.obj');
  const png = await download('#download-png', 'screenshot.png');
  assert.equal(readFileSync(png).subarray(1, 4).toString(), 'PNG');
  assert.match(readFileSync(smoothed, 'utf8'), /^v /m);

  const validator = path.join(h.repo, 'tools/gltf-validator');
  if (existsSync(path.join(validator, 'node_modules/gltf-validator'))) {
    const r = h.run('node', [path.join(validator, 'validate.mjs'), '--quiet', glb]);
    assert.equal(r.status, 0, r.output);
  } else {
    t.diagnostic('glTF validator not installed (npm ci in tools/gltf-validator): GLB not validated');
  }
  const python = h.run('python3', [
    '-c',
    `import sys, numpy, trimesh
a = numpy.load(sys.argv[1])
assert a["mean_curvature"].shape == (900,), a["mean_curvature"].shape
m = trimesh.load(sys.argv[2], process=False)
assert len(m.vertices) == 900 and len(m.faces) == 2 * 29 * 29, (len(m.vertices), len(m.faces))
g = trimesh.load(sys.argv[3], force="mesh", process=False)
assert len(g.vertices) == 900, len(g.vertices)
print("ok")`,
    npz,
    smoothed,
    glb,
  ]);
  if (/No module named/.test(python.output) && !process.env.CI) {
    t.diagnostic(`numpy or trimesh missing: ${python.output.trim().split('\n').pop()}`);
  } else {
    assert.equal(python.status, 0, python.output);
  }
});

test('a broken file shows the problem title and detail', async () => {
  const broken = h.inputFile('broken.obj', 'v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n');
  await h.openFiles(page, [broken], { until: 'error' });
  assert.match(await page.innerText('#problem-title'), /index out of range/i);
  assert.match(await page.innerText('#problem-detail'), /\S/);
  assert.match(await page.innerText('#problem-members'), /line\s+4/);
  await h.screenshot(page, 'problem');
});

/** An 8-bit grey PNG of `w` x `h` from `pixel(x, y)` (0..255). */
function greyPng(w, h, pixel) {
  const crcTable = Array.from({ length: 256 }, (_, n) => {
    let c = n;
    for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
    return c >>> 0;
  });
  const crc = (bytes) => {
    let c = 0xffffffff;
    for (const b of bytes) c = crcTable[(c ^ b) & 0xff] ^ (c >>> 8);
    return (c ^ 0xffffffff) >>> 0;
  };
  const chunk = (type, data) => {
    const body = Buffer.concat([Buffer.from(type), data]);
    const out = Buffer.alloc(12 + data.length);
    out.writeUInt32BE(data.length, 0);
    body.copy(out, 4);
    out.writeUInt32BE(crc(body), 8 + data.length);
    return out;
  };
  const header = Buffer.alloc(13);
  header.writeUInt32BE(w, 0);
  header.writeUInt32BE(h, 4);
  header[8] = 8; // bit depth
  header[9] = 0; // grey
  const raw = Buffer.alloc((w + 1) * h);
  for (let y = 0; y < h; y++) for (let x = 0; x < w; x++) raw[y * (w + 1) + 1 + x] = pixel(x, y);
  return Buffer.concat([
    Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]),
    chunk('IHDR', header),
    chunk('IDAT', deflateSync(raw)),
    chunk('IEND', Buffer.alloc(0)),
  ]);
}

test('a dropped PNG is denoised and shown before and after', async () => {
  let seed = 7;
  const noise = () => ((seed = (seed * 1103515245 + 12345) >>> 0) % 61) - 30;
  const png = greyPng(64, 48, (x) => Math.max(0, Math.min(255, (x < 32 ? 60 : 190) + noise())));
  await h.openFiles(page, [h.inputFile('noisy.png', png)]);
  const images = await page.evaluate(() => {
    const read = (id) => {
      const img = document.getElementById(id);
      const c = document.createElement('canvas');
      [c.width, c.height] = [img.naturalWidth, img.naturalHeight];
      const ctx = c.getContext('2d');
      ctx.drawImage(img, 0, 0);
      return Array.from(ctx.getImageData(0, 0, c.width, c.height).data.filter((_, i) => i % 4 === 0));
    };
    return { before: read('field-before'), after: read('field-after') };
  });
  assert.equal(images.before.length, 64 * 48);
  assert.equal(images.after.length, 64 * 48);
  const roughness = (v) => v.reduce((a, x, i) => (i % 64 && i % 64 !== 32 ? a + Math.abs(x - v[i - 1]) : a), 0);
  assert.ok(roughness(images.after) < 0.8 * roughness(images.before), 'the denoised image is smoother');
  await h.screenshot(page, 'field-denoised');
});

test('every request went to the service itself', () => {
  viewer.checkOrigins();
  assert.ok(viewer.requests.some((r) => r.url.endsWith('/viewer/src/main.js')));
  assert.ok(viewer.requests.some((r) => r.url.endsWith('/viewer/vendor/three.js')));
  assert.ok(viewer.requests.some((r) => r.url.endsWith('/viewer/colormap_tables.js')));
  assert.deepEqual(viewer.errors, []);
});

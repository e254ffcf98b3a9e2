// The browser tests' harness: the real server (the release binary, started on a free port, or
// an already running one at BELTRAMI_VIEWER_URL), headless Chromium from Debian's package
// driven by playwright-core (WebGL by SwiftShader), a guard that fails on any request to
// another origin, pixel reads of the WebGL canvas, and the test meshes.
//
// Environment: BELTRAMI_BIN (default ../target/release/beltrami), CHROMIUM (default
// /usr/bin/chromium), BELTRAMI_VIEWER_URL (use that server instead of starting one).
// Screenshots and downloads go to ../target/viewer-tests/.

import { spawn, execFileSync } from 'node:child_process';
import { mkdirSync, writeFileSync } from 'node:fs';
import net from 'node:net';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

const here = path.dirname(fileURLToPath(import.meta.url));
export const repo = path.resolve(here, '../..');
export const outDir = path.join(repo, 'target/viewer-tests');
mkdirSync(outDir, { recursive: true });
export const binary = process.env.BELTRAMI_BIN ?? path.join(repo, 'target/release/beltrami');

function freePort() {
  return new Promise((resolve, reject) => {
    const s = net.createServer();
    s.listen(0, '127.0.0.1', () => {
      const { port } = s.address();
      s.close(() => resolve(port));
    });
    s.on('error', reject);
  });
}

/** The server under test: `{base, stop()}`. */
export async function startServer() {
  if (process.env.BELTRAMI_VIEWER_URL) return { base: process.env.BELTRAMI_VIEWER_URL, stop() {} };
  const port = await freePort();
  const base = `http://127.0.0.1:${port}`;
  const child = spawn(binary, ['serve', '--bind', `127.0.0.1:${port}`, '--workers', '2'], {
    stdio: ['ignore', 'ignore', 'inherit'],
    env: { ...process.env, RUST_LOG: 'warn' },
  });
  for (let i = 0; i < 200; i++) {
    try {
      if ((await fetch(`${base}/healthz`)).ok) break;
    } catch {
      await new Promise((r) => setTimeout(r, 50));
    }
  }
  return {
    base,
    stop: () =>
      new Promise((resolve) => {
        child.on('exit', resolve);
        child.kill('SIGTERM');
      }),
  };
}

/**
 * A page on `${base}/viewer` in headless Chromium. Every request is recorded in
 * `page.requests`; one to any other origin fails the test at `checkOrigins()`.
 */
export async function openViewer(base, { width = 1200, height = 800 } = {}) {
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium',
    args: ['--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--no-sandbox', '--ignore-gpu-blocklist'],
  });
  const context = await browser.newContext({ viewport: { width, height }, acceptDownloads: true });
  const page = await context.newPage();
  const origin = new URL(base).origin;
  const requests = [];
  const foreign = [];
  const errors = [];
  page.on('request', (r) => {
    const url = r.url();
    requests.push({ method: r.method(), url });
    if (!url.startsWith('blob:') && !url.startsWith('data:') && new URL(url).origin !== origin) foreign.push(url);
  });
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => m.type() === 'error' && errors.push(m.text()));
  await page.goto(`${base}/viewer`);
  await page.waitForFunction(() => window.beltramiViewer && document.body.dataset.state === 'idle');
  return {
    browser,
    page,
    requests,
    errors,
    checkOrigins() {
      if (foreign.length) throw new Error(`requests to other origins: ${foreign.join(', ')}`);
    },
    close: () => browser.close(),
  };
}

/** Opens files with the file button and waits until the page is ready (or shows a problem). */
export async function openFiles(page, files, { until = 'ready' } = {}) {
  await page.evaluate(() => (document.body.dataset.state = 'opening'));
  await page.setInputFiles('#file', files);
  await waitState(page, until);
}

/** Waits for `document.body.dataset.state` to become `state` (`ready`, `error`, ...). */
export async function waitState(page, state, timeout = 60000) {
  await page.waitForFunction(
    (s) => document.body.dataset.state === s || document.body.dataset.state === 'error',
    state,
    { timeout },
  );
  const got = await page.evaluate(() => document.body.dataset.state);
  if (got !== state) {
    const problem = await page.evaluate(() => document.getElementById('problem').innerText);
    throw new Error(`expected state ${state}, got ${got}: ${problem}`);
  }
  // Two animation frames: the view has rendered what the state change asked for.
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
}

/**
 * The WebGL canvas's pixels, summarised: `count` (pixels that are not background), and the
 * shares of them that are red-dominant (`warm`), blue-dominant (`cool`) and grey, the mean
 * chroma direction and its spread (`spread`, 0 for a uniformly coloured surface), and a hash.
 */
export async function canvasPixels(page) {
  return page.evaluate(() => {
    const gl = document.getElementById('canvas');
    const c = document.createElement('canvas');
    c.width = gl.width;
    c.height = gl.height;
    const ctx = c.getContext('2d');
    ctx.drawImage(gl, 0, 0);
    const data = ctx.getImageData(0, 0, c.width, c.height).data;
    let count = 0;
    let warm = 0;
    let cool = 0;
    let grey = 0;
    let hash = 0;
    const chroma = [];
    for (let i = 0; i < data.length; i += 4) {
      const [r, g, b] = [data[i], data[i + 1], data[i + 2]];
      hash = (hash * 31 + r * 7 + g * 3 + b) >>> 0;
      if (Math.abs(r - 0xf4) < 3 && Math.abs(g - 0xf4) < 3 && Math.abs(b - 0xf2) < 3) continue;
      count++;
      if (r > b + 60) warm++;
      else if (b > r + 60) cool++;
      else if (Math.max(r, g, b) - Math.min(r, g, b) < 12) grey++;
      const s = r + g + b || 1;
      if (count % 7 === 0) chroma.push([r / s, g / s, b / s]);
    }
    const mean = [0, 1, 2].map((k) => chroma.reduce((a, x) => a + x[k], 0) / (chroma.length || 1));
    const spread = Math.sqrt(
      chroma.reduce((a, x) => a + (x[0] - mean[0]) ** 2 + (x[1] - mean[1]) ** 2 + (x[2] - mean[2]) ** 2, 0) /
        (chroma.length || 1),
    );
    return { count, warm: warm / count, cool: cool / count, grey: grey / count, mean, spread, hash };
  });
}

/** A full-page screenshot under target/viewer-tests/. */
export async function screenshot(page, name) {
  const file = path.join(outDir, `${name}.png`);
  await page.screenshot({ path: file });
  return file;
}

/** Writes a test file under target/viewer-tests/inputs/ and returns its path. */
export function inputFile(name, bytes) {
  mkdirSync(path.join(outDir, 'inputs'), { recursive: true });
  const file = path.join(outDir, 'inputs', name);
  writeFileSync(file, bytes);
  return file;
}

/** `beltrami generate ...` into target/viewer-tests/inputs/NAME. */
export function generated(name, ...args) {
  const file = path.join(outDir, 'inputs', name);
  mkdirSync(path.dirname(file), { recursive: true });
  execFileSync(binary, ['generate', ...args, '-o', file]);
  return file;
}

/** The saddle z = x^2 - y^2 on an n x n grid over [-1, 1]^2, as OBJ. */
export function saddleObj(n = 40) {
  const lines = [];
  for (let j = 0; j < n; j++) {
    for (let i = 0; i < n; i++) {
      const [x, y] = [(2 * i) / (n - 1) - 1, (2 * j) / (n - 1) - 1];
      lines.push(`v ${x} ${y} ${0.5 * (x * x - y * y)}`);
    }
  }
  for (let j = 0; j + 1 < n; j++) {
    for (let i = 0; i + 1 < n; i++) {
      const a = j * n + i + 1;
      lines.push(`f ${a} ${a + 1} ${a + n + 1}`, `f ${a} ${a + n + 1} ${a + n}`);
    }
  }
  return lines.join('\n') + '\n';
}

/**
 * A glTF with its buffer in a separate `.bin` (an octahedron, one mesh): `[gltf, bin]` bytes.
 */
export function octahedronGltf(binName) {
  const positions = new Float32Array([1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1]);
  const indices = new Uint32Array([0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5]);
  const bin = Buffer.concat([Buffer.from(positions.buffer), Buffer.from(indices.buffer)]);
  const doc = {
    asset: { version: '2.0' },
    buffers: [{ byteLength: bin.length, uri: binName }],
    bufferViews: [
      { buffer: 0, byteOffset: 0, byteLength: 72 },
      { buffer: 0, byteOffset: 72, byteLength: 96 },
    ],
    accessors: [
      { bufferView: 0, componentType: 5126, count: 6, type: 'VEC3', min: [-1, -1, -1], max: [1, 1, 1] },
      { bufferView: 1, componentType: 5125, count: 24, type: 'SCALAR' },
    ],
    meshes: [{ primitives: [{ attributes: { POSITION: 0 }, indices: 1 }] }],
    nodes: [{ mesh: 0 }],
    scenes: [{ nodes: [0] }],
    scene: 0,
  };
  return [Buffer.from(JSON.stringify(doc)), bin];
}

/** Runs a command, returning `{status, output}` (never throws). */
export function run(command, args, options = {}) {
  try {
    const output = execFileSync(command, args, { encoding: 'utf8', stdio: ['ignore', 'pipe', 'pipe'], ...options });
    return { status: 0, output };
  } catch (e) {
    return { status: e.status ?? 1, output: `${e.stdout ?? ''}${e.stderr ?? ''}${e.message}` };
  }
}

// Measures the viewer on one mesh in headless Chromium (the browser tests' harness): the time
// from opening the file to the first frame of the coloured mesh, the phases before it, the
// time to change the quantity, and the frame time at rest and while the camera moves (a mesh
// above LOD_MIN_VERTICES drawn with its coarse index buffer, src/lod.js).
//
//   node tools/measure.mjs MESH [--frames 30]      (from viewer/; BELTRAMI_BIN, CHROMIUM,
//                                                   BELTRAMI_VIEWER_URL as for the tests)
//
// Prints one JSON object. With SwiftShader (the tests' WebGL) the frame time is the CPU's
// rasterisation, not a GPU's.

import * as h from '../tests/harness.mjs';

const args = process.argv.slice(2);
const mesh = args[0];
const frames = Number(args[args.indexOf('--frames') + 1] || 30) || 30;
if (!mesh) {
  console.error('usage: node tools/measure.mjs MESH [--frames N]');
  process.exit(2);
}

const server = await h.startServer();
const viewer = await h.openViewer(server.base);
const { page } = viewer;
try {
  const t0 = Date.now();
  await h.openFiles(page, [mesh], { until: 'ready' });
  await page.waitForFunction(() => window.beltramiViewer.state.stats.loadToFirstFrameMs !== null, null, {
    timeout: 600000,
  });
  const wall = Date.now() - t0;
  const stats = await page.evaluate(() => window.beltramiViewer.state.stats);
  const quantity = await page.evaluate(async () => {
    const t = performance.now();
    const select = document.getElementById('quantity');
    select.value = 'gaussian_curvature';
    select.dispatchEvent(new Event('change'));
    window.beltramiViewer.view.render();
    window.beltramiViewer.view.renderer.getContext().finish();
    return performance.now() - t;
  });
  const frameTimes = await page.evaluate((n) => window.beltramiViewer.view.measureFrames(n), frames);
  const movingFrameTimes = await page.evaluate(
    (n) => window.beltramiViewer.view.measureFrames(n, { moving: true }),
    frames,
  );
  const coarse = await page.evaluate(() => {
    const v = window.beltramiViewer.view;
    const triangles = v.model.meshes.reduce((t, m) => t + (m.geometry.userData.coarseIndex?.count ?? 0) / 3, 0);
    return { coarse_triangles: triangles, coarse_index_ms: Math.round(v.coarseMs ?? 0) };
  });
  await h.screenshot(page, 'measure');
  console.log(
    JSON.stringify(
      {
        mesh,
        vertices: stats.vertexCount,
        load_to_first_frame_ms: Math.round(stats.loadToFirstFrameMs),
        wall_ms_including_playwright: wall,
        phases: stats.timing,
        quantity_change_ms: Math.round(quantity),
        frame_time: frameTimes,
        frame_time_moving: movingFrameTimes,
        ...coarse,
        canvas: await page.evaluate(() => [document.getElementById('canvas').width, document.getElementById('canvas').height]),
      },
      null,
      1,
    ),
  );
} finally {
  await viewer.close();
  await server.stop();
}

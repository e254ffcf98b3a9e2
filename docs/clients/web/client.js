// Beltrami from a web page: fetch a mesh's curvature, then show its GLB plot with three.js.
// The server answers CORS (Access-Control-Allow-Origin: *), so any page may call it.
// The test suite runs this very file in headless Chromium against the release server
// (tests/clients, through check.mjs).
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';

const sleep = (seconds) => new Promise((done) => setTimeout(done, seconds * 1000));

// POSTs `body` and returns the result's Response. A request that outlives the server's wait
// (or sends `Prefer: respond-async`) gets 202 and a job at Location: poll it, waiting
// Retry-After seconds, then fetch its result with the same Accept.
export async function post(url, body, headers) {
  const response = await fetch(url, { method: 'POST', body, headers });
  if (response.status !== 202) return checked(response);
  const job = new URL(response.headers.get('Location'), url);
  let wait = Number(response.headers.get('Retry-After') ?? 1);
  for (;;) {
    await sleep(wait);
    const poll = await checked(await fetch(job));
    const { status, error } = await poll.json();
    if (status === 'succeeded') break;
    if (status === 'failed' || status === 'cancelled') throw new Error(`job ${status}: ${error}`);
    wait = Number(poll.headers.get('Retry-After') ?? wait);
  }
  return checked(await fetch(`${job}/result`, { headers: { Accept: headers.Accept ?? '*/*' } }));
}

async function checked(response) {
  if (!response.ok) throw new Error(`${response.status}: ${await response.text()}`);
  return response;
}

// The curvature as JSON: {vertex_count, mean_curvature: [...], vertex_status: [...], summary}.
export async function curvatureJson(base, mesh, contentType) {
  const headers = { 'Content-Type': contentType, Accept: 'application/json' };
  return (await post(`${base}/v1/curvature`, mesh, headers)).json();
}

// The GLB plot, loaded by three.js. GLTFLoader lower-cases custom attribute names: the GLB's
// _MEAN_CURVATURE is geometry.attributes._mean_curvature (COLOR_0 becomes `color`).
export async function loadPlot(base, mesh, contentType, colorBy = 'mean_curvature') {
  const headers = { 'Content-Type': contentType, Accept: 'model/gltf-binary' };
  const response = await post(`${base}/v1/curvature?color_by=${colorBy}`, mesh, headers);
  return new GLTFLoader().parseAsync(await response.arrayBuffer(), '');
}

// Renders a loaded plot onto `canvas`, framed, with a viewer's usual lights (an unlit plot
// material ignores them, so the pixels are the colormap's).
export function renderPlot(canvas, gltf, background = 0x000000) {
  const renderer = new THREE.WebGLRenderer({ canvas, preserveDrawingBuffer: true });
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(background);
  scene.add(new THREE.AmbientLight(0xffffff, 0.5), new THREE.DirectionalLight(0xffffff, 2));
  scene.add(gltf.scene);
  const box = new THREE.Box3().setFromObject(gltf.scene);
  const center = box.getCenter(new THREE.Vector3());
  const radius = box.getSize(new THREE.Vector3()).length() / 2;
  const camera = new THREE.PerspectiveCamera(45, canvas.width / canvas.height, radius / 100, radius * 10);
  camera.position.copy(center).add(new THREE.Vector3(0, -1.2, 1.6).multiplyScalar(radius));
  camera.lookAt(center);
  renderer.render(scene, camera);
  return renderer;
}

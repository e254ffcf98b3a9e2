// The 3D view: a three.js renderer, orbit controls, the models (one per curvature GLB: the
// input, and after smoothing the smoothed mesh) and their GPU colouring, the wireframe overlay,
// the principal-direction glyphs and vertex picking.
//
// A model is the service's curvature GLB read by three.js's GLTFLoader, materials and images
// stripped first (the page colours every surface itself). The per-vertex values arrive as the
// GLB's `_NAME` attributes (f32; undefined ones 0 with a `_NAME_VALID` u8 companion); they are
// taken out of the geometry (three.js would upload every attribute to the GPU) into
// `mesh.userData.fields`, and only the shown quantity is bound, as the `value` and `valid`
// attributes the shader maps through the colour map texture. Changing the quantity rebinds one
// attribute; changing the map or the range changes a uniform or the texture: no request.
//
// Large meshes stay interactive by a level of detail (lod.js): while the camera moves (orbit,
// pan, zoom), a mesh of more than LOD_MIN_VERTICES vertices is drawn with a coarser index buffer
// over its own vertices (so every attribute and the colouring are the same arrays), made when the
// page is idle after the first frame, and the full mesh again once the camera stops.

import * as THREE from '../vendor/three.js';
import { GLTFLoader, OrbitControls } from '../vendor/three.js';
import { colormapTexels, UNDEFINED_SRGB } from './colormaps.js';
import { clusterIndex, LOD_MIN_VERTICES, LOD_TARGET_VERTICES } from './lod.js';

const VERTEX_SHADER = /* glsl */ `
attribute float value;
attribute float valid;
varying float vValue;
varying float vValid;
varying vec3 vNormal;
varying vec3 vViewPosition;
void main() {
  vValue = value;
  vValid = valid;
  vec4 mv = modelViewMatrix * vec4(position, 1.0);
  vViewPosition = mv.xyz;
  vNormal = normalize(normalMatrix * normal);
  gl_Position = projectionMatrix * mv;
}`;

// Colours are sRGB throughout (the texture holds sRGB bytes, the canvas shows them as they
// are); a head light keeps hue and only scales brightness, so that pixels can be read back
// against the map.
const FRAGMENT_SHADER = /* glsl */ `
uniform sampler2D colormap;
uniform float lo;
uniform float hi;
uniform float flatShading;
uniform vec3 undefinedColor;
varying float vValue;
varying float vValid;
varying vec3 vNormal;
varying vec3 vViewPosition;
void main() {
  vec3 n = flatShading > 0.5
    ? normalize(cross(dFdx(vViewPosition), dFdy(vViewPosition)))
    : normalize(vNormal);
  float span = hi - lo;
  float t = span == 0.0 ? 0.5 : clamp((vValue - lo) / span, 0.0, 1.0);
  vec3 mapped = texture2D(colormap, vec2(t * (255.0 / 256.0) + 0.5 / 256.0, 0.5)).rgb;
  vec3 base = vValid < 0.5 ? undefinedColor : mapped;
  float light = 0.45 + 0.55 * abs(dot(n, normalize(-vViewPosition)));
  gl_FragColor = vec4(base * light, 1.0);
}`;

/** The GLB with its materials, textures and images removed (the page colours it itself). */
function stripMaterials(glb) {
  const view = new DataView(glb);
  const jsonLength = view.getUint32(12, true);
  const doc = JSON.parse(new TextDecoder().decode(new Uint8Array(glb, 20, jsonLength)));
  for (const key of ['materials', 'textures', 'images', 'samplers', 'animations', 'skins']) {
    delete doc[key];
  }
  delete doc.extensionsRequired;
  for (const mesh of doc.meshes ?? []) {
    for (const p of mesh.primitives) delete p.material;
  }
  for (const node of doc.nodes ?? []) delete node.skin;
  let json = new TextEncoder().encode(JSON.stringify(doc));
  const padded = (json.length + 3) & ~3;
  const rest = new Uint8Array(glb, 20 + jsonLength);
  const out = new Uint8Array(20 + padded + rest.length);
  const outView = new DataView(out.buffer);
  outView.setUint32(0, 0x46546c67, true);
  outView.setUint32(4, 2, true);
  outView.setUint32(8, out.length, true);
  outView.setUint32(12, padded, true);
  outView.setUint32(16, 0x4e4f534a, true);
  out.set(json, 20);
  out.fill(0x20, 20 + json.length, 20 + padded);
  out.set(rest, 20 + padded);
  json = null;
  return out.buffer;
}

/**
 * A model: the scene of one curvature GLB, its meshes (each with `userData.fields`,
 * `userData.valid`, `userData.vertexOffset`: where its vertices start in the service's
 * concatenated vertex order), its bounds.
 */
export class Model {
  constructor(root, meshes) {
    this.root = root;
    this.meshes = meshes;
    this.box = new THREE.Box3().setFromObject(root);
    this.vertexCount = meshes.reduce((n, m) => n + m.geometry.attributes.position.count, 0);
  }
}

/**
 * An attribute's values, `itemSize` per vertex, without stride: the service pads its u8
 * `_VALID` attributes to a 4-byte stride, which three.js reads as interleaved.
 */
function compact(attribute) {
  if (!attribute.isInterleavedBufferAttribute) return attribute.array;
  const { count, itemSize } = attribute;
  const out = new attribute.array.constructor(count * itemSize);
  for (let i = 0; i < count; i++) {
    for (let c = 0; c < itemSize; c++) out[i * itemSize + c] = attribute.getComponent(i, c);
  }
  return out;
}

/**
 * Loads a curvature GLB into a [`Model`]. `meshes` is the JSON result's `meshes` list (for a
 * glTF input: where each mesh's primitives start in the service's concatenated vertex order;
 * primitives sharing an accessor share a start), absent for other inputs (one primitive).
 */
export async function loadModel(glb, meshes = null) {
  const loader = new GLTFLoader();
  const gltf = await loader.parseAsync(stripMaterials(glb), '');
  const found = [];
  gltf.scene.traverse((o) => {
    if (!o.isMesh) return;
    const a = gltf.parser.associations.get(o) ?? { meshes: 0, primitives: 0 };
    const entry = meshes?.find((m) => m.mesh === a.meshes);
    const offset = entry?.primitives?.find((p) => p.primitive === (a.primitives ?? 0))?.first_vertex ?? 0;
    const g = o.geometry;
    // Primitives with the same accessors share one geometry: its fields are taken out once.
    if (!g.userData.fields) {
      const fields = {};
      const valid = {};
      for (const name of Object.keys(g.attributes)) {
        if (!name.startsWith('_')) continue;
        const key = name.slice(1);
        if (key.endsWith('_valid')) valid[key.slice(0, -6)] = compact(g.attributes[name]);
        else fields[key] = compact(g.attributes[name]);
        g.deleteAttribute(name);
      }
      g.deleteAttribute('color');
      if (!g.attributes.normal) g.computeVertexNormals();
      g.userData = {
        fields,
        valid,
        ones: new Uint8Array(g.attributes.position.count).fill(1),
        fullIndex: g.index,
        coarseIndex: null, // made at the first camera move (see View.render)
      };
    }
    o.userData = {
      ...g.userData,
      vertexOffset: offset,
      gltfMesh: a.meshes,
      gltfPrimitive: a.primitives ?? 0,
    };
    found.push(o);
  });
  return new Model(gltf.scene, found);
}

/** The view: renderer, camera, controls, the shared material, overlays and picking. */
export class View {
  constructor(canvas) {
    this.canvas = canvas;
    this.renderer = new THREE.WebGLRenderer({
      canvas,
      antialias: true,
      preserveDrawingBuffer: true, // screenshots and pixel reads see the last frame
    });
    this.renderer.setPixelRatio(Math.min(2, window.devicePixelRatio || 1));
    this.renderer.setClearColor(0xf4f4f2, 1);
    this.scene = new THREE.Scene();
    this.camera = new THREE.PerspectiveCamera(40, 1, 0.01, 1000);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.enableDamping = false;
    this.controls.addEventListener('change', () => this.requestRender());
    // While the camera moves, large meshes are drawn coarse; the full mesh once it stops.
    this.moving = false;
    this.lod = { minVertices: LOD_MIN_VERTICES, targetVertices: LOD_TARGET_VERTICES };
    this.controls.addEventListener('start', () => (this.moving = true));
    this.controls.addEventListener('end', () => {
      this.moving = false;
      this.requestRender();
    });
    this.colormapTexture = new THREE.DataTexture(colormapTexels('coolwarm'), 256, 1);
    this.colormapTexture.magFilter = THREE.LinearFilter;
    this.colormapTexture.minFilter = THREE.LinearFilter;
    this.colormapTexture.needsUpdate = true;
    this.material = new THREE.ShaderMaterial({
      vertexShader: VERTEX_SHADER,
      fragmentShader: FRAGMENT_SHADER,
      uniforms: {
        colormap: { value: this.colormapTexture },
        lo: { value: 0 },
        hi: { value: 1 },
        flatShading: { value: 0 },
        undefinedColor: { value: new THREE.Vector3(...UNDEFINED_SRGB) },
      },
      side: THREE.DoubleSide,
      polygonOffset: true,
      polygonOffsetFactor: 1,
      polygonOffsetUnits: 1,
    });
    this.wireMaterial = new THREE.MeshBasicMaterial({
      color: 0x111111,
      wireframe: true,
      transparent: true,
      opacity: 0.35,
    });
    this.glyphMaterial = new THREE.LineBasicMaterial({ vertexColors: true });
    this.marker = new THREE.Mesh(
      new THREE.SphereGeometry(1, 12, 8),
      new THREE.MeshBasicMaterial({ color: 0xff00ff }),
    );
    this.marker.visible = false;
    this.scene.add(this.marker);
    this.model = null;
    this.overlays = [];
    this.pending = false;
    this.frameCount = 0;
    this.onFrame = null;
    new ResizeObserver(() => this.resize()).observe(canvas);
    this.resize();
  }

  resize() {
    const { clientWidth: w, clientHeight: h } = this.canvas;
    if (w === 0 || h === 0) return;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.requestRender();
  }

  /** Renders at the next animation frame (the view renders only when something changed). */
  requestRender() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => {
      this.pending = false;
      this.render();
    });
  }

  render() {
    this.useCoarse(this.moving);
    this.renderer.render(this.scene, this.camera);
    this.frameCount++;
    this.onFrame?.(this.frameCount);
  }

  /**
   * Draws every large mesh of the model with its coarse index buffer (`coarse`) or its full one.
   * The coarse buffer is made on first use; the full one is what picking and downloads see.
   */
  useCoarse(coarse) {
    if (coarse) this.prepareCoarse();
    for (const m of this.model?.meshes ?? []) {
      const g = m.geometry;
      const wanted = (coarse && g.userData.coarseIndex) || g.userData.fullIndex;
      if (wanted && g.index !== wanted) g.setIndex(wanted);
    }
  }

  /** Makes the coarse index buffer of every large mesh of the model that has none yet. */
  prepareCoarse() {
    for (const m of this.model?.meshes ?? []) {
      const g = m.geometry;
      const { fullIndex } = g.userData;
      if (!fullIndex || g.userData.coarseIndex || g.attributes.position.count <= this.lod.minVertices) continue;
      const started = performance.now();
      const index = clusterIndex(g.attributes.position.array, fullIndex.array, this.lod.targetVertices);
      g.userData.coarseIndex = new THREE.BufferAttribute(index, 1);
      this.coarseMs = (this.coarseMs ?? 0) + (performance.now() - started);
    }
  }

  /** Shows `model` (hiding the one shown before), with the material and overlays. */
  show(model, { fit = false } = {}) {
    if (this.model) this.scene.remove(this.model.root);
    this.model = model;
    if (!model) {
      this.requestRender();
      return;
    }
    for (const m of model.meshes) m.material = this.material;
    this.scene.add(model.root);
    if (fit) this.resetView();
    this.requestRender();
    // The coarse index buffers are made after the first frame, not at the first drag.
    const idle = window.requestIdleCallback ?? ((f) => setTimeout(f, 0));
    idle(() => this.model === model && this.prepareCoarse());
  }

  /** Camera back to the model's bounding sphere, looking along -z. */
  resetView() {
    if (!this.model) return;
    const sphere = this.model.box.getBoundingSphere(new THREE.Sphere());
    const r = sphere.radius || 1;
    const d = r / Math.sin(THREE.MathUtils.degToRad(this.camera.fov / 2));
    this.camera.near = d / 100;
    this.camera.far = d * 100;
    this.camera.position.copy(sphere.center).add(new THREE.Vector3(0, 0, d * 1.05));
    this.camera.up.set(0, 1, 0);
    this.controls.target.copy(sphere.center);
    this.camera.updateProjectionMatrix();
    this.controls.update();
    this.marker.scale.setScalar(r / 120);
    this.requestRender();
  }

  /**
   * Binds quantity values to every mesh: `valuesOf(mesh)` gives the mesh's Float32Array (or
   * null: the mesh shows grey) and `validOf(mesh)` its u8 validity (or null: all valid).
   */
  bindValues(valuesOf, validOf) {
    for (const m of this.model?.meshes ?? []) {
      const n = m.geometry.attributes.position.count;
      const values = valuesOf(m);
      const valid = values ? (validOf(m) ?? m.userData.ones) : new Uint8Array(n);
      m.geometry.setAttribute('value', new THREE.BufferAttribute(values ?? new Float32Array(n), 1));
      m.geometry.setAttribute('valid', new THREE.BufferAttribute(valid, 1));
    }
    this.requestRender();
  }

  setRange(lo, hi) {
    this.material.uniforms.lo.value = lo;
    this.material.uniforms.hi.value = hi;
    this.requestRender();
  }

  setColormap(name) {
    this.colormapTexture.image.data.set(colormapTexels(name));
    this.colormapTexture.needsUpdate = true;
    this.requestRender();
  }

  setFlat(flat) {
    this.material.uniforms.flatShading.value = flat ? 1 : 0;
    this.requestRender();
  }

  /** Rebuilds the overlays: wireframe and principal-direction glyphs (`glyphLength` in L). */
  setOverlays({ wireframe, glyphs, glyphLength }) {
    for (const o of this.overlays) {
      o.parent?.remove(o);
      o.geometry !== undefined && o.isLineSegments && o.geometry.dispose();
    }
    this.overlays = [];
    for (const m of this.model?.meshes ?? []) {
      if (wireframe) {
        const wire = new THREE.Mesh(m.geometry, this.wireMaterial);
        wire.raycast = () => {};
        m.add(wire);
        this.overlays.push(wire);
      }
      if (glyphs) {
        const lines = glyphLines(m, glyphLength, this.glyphMaterial);
        if (lines) {
          m.add(lines);
          this.overlays.push(lines);
        }
      }
    }
    this.requestRender();
  }

  /** The vertex under the canvas point (x, y in CSS pixels): `{mesh, index, point}` or null. */
  pick(x, y) {
    if (!this.model) return null;
    const rect = this.canvas.getBoundingClientRect();
    const ndc = new THREE.Vector2(((x - rect.left) / rect.width) * 2 - 1, -((y - rect.top) / rect.height) * 2 + 1);
    this.useCoarse(false);
    const raycaster = new THREE.Raycaster();
    raycaster.setFromCamera(ndc, this.camera);
    const hit = raycaster.intersectObjects(this.model.meshes, false)[0];
    if (!hit || !hit.face) return null;
    const mesh = hit.object;
    const position = mesh.geometry.attributes.position;
    const local = mesh.worldToLocal(hit.point.clone());
    let best = -1;
    let bestDistance = Infinity;
    for (const v of [hit.face.a, hit.face.b, hit.face.c]) {
      const d = new THREE.Vector3().fromBufferAttribute(position, v).distanceToSquared(local);
      if (d < bestDistance) [best, bestDistance] = [v, d];
    }
    const point = new THREE.Vector3().fromBufferAttribute(position, best);
    return { mesh, index: best, point };
  }

  /** Shows the marker at a picked vertex (or hides it with null). */
  mark(picked) {
    this.marker.visible = !!picked;
    if (picked) this.marker.position.copy(picked.mesh.localToWorld(picked.point.clone()));
    this.requestRender();
  }

  /** A PNG of the current view. */
  screenshot() {
    this.render();
    return new Promise((resolve) => this.canvas.toBlob(resolve, 'image/png'));
  }

  /**
   * Frame time: renders `frames` frames while orbiting, each waited for by a one-pixel read
   * (which blocks until the GPU is done); the mean and the largest in milliseconds. `moving`:
   * as while the user drags (large meshes coarse), else as when the camera rests.
   */
  measureFrames(frames = 60, { moving = false } = {}) {
    this.useCoarse(moving);
    const gl = this.renderer.getContext();
    const pixel = new Uint8Array(4);
    const times = [];
    for (let i = 0; i < frames; i++) {
      const t0 = performance.now();
      this.camera.position.applyAxisAngle(new THREE.Vector3(0, 1, 0), 0.02);
      this.camera.lookAt(this.controls.target);
      this.renderer.render(this.scene, this.camera);
      gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);
      times.push(performance.now() - t0);
    }
    this.useCoarse(this.moving);
    const mean = times.reduce((a, b) => a + b, 0) / times.length;
    return { frames, mean_ms: mean, max_ms: Math.max(...times), median_ms: times.sort((a, b) => a - b)[frames >> 1] };
  }
}

/** Short line glyphs along both principal directions (k1 dark, k2 light), at most ~40,000. */
function glyphLines(mesh, length, material) {
  const e1 = mesh.userData.fields.principal_direction_1;
  const e2 = mesh.userData.fields.principal_direction_2;
  if (!e1 || !e2) return null;
  const ok1 = mesh.userData.valid.principal_direction_1;
  const ok2 = mesh.userData.valid.principal_direction_2;
  const position = mesh.geometry.attributes.position.array;
  const n = position.length / 3;
  const stride = Math.max(1, Math.ceil(n / 40000));
  const points = [];
  const colors = [];
  const half = length / 2;
  for (let v = 0; v < n; v += stride) {
    for (const [e, ok, c] of [
      [e1, ok1, 0.1],
      [e2, ok2, 0.95],
    ]) {
      if (ok && !ok[v]) continue;
      const [x, y, z] = [e[3 * v], e[3 * v + 1], e[3 * v + 2]];
      if (!(x * x + y * y + z * z > 0.25)) continue;
      const [px, py, pz] = [position[3 * v], position[3 * v + 1], position[3 * v + 2]];
      points.push(px - half * x, py - half * y, pz - half * z, px + half * x, py + half * y, pz + half * z);
      colors.push(c, c, c, c, c, c);
    }
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.Float32BufferAttribute(points, 3));
  g.setAttribute('color', new THREE.Float32BufferAttribute(colors, 3));
  const lines = new THREE.LineSegments(g, material);
  lines.raycast = () => {};
  return lines;
}

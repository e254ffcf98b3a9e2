// A textured GLB of an OBJ mesh, for the render check: TEXCOORD_0 from each vertex's angles
// around z and its height, and a 4 x 4 checker PNG of two colours far from any colormap
// (green and magenta) as the base colour texture. A plot that shows its texture fails.
import { deflateSync } from 'node:zlib';

/** The `v` and `f` records of an OBJ (triangles; `f a/b/c` keeps the position index). */
export function parseObj(text) {
  const positions = [];
  const indices = [];
  for (const line of text.split('\n')) {
    const [tag, ...rest] = line.trim().split(/\s+/);
    if (tag === 'v') positions.push(rest.slice(0, 3).map(Number));
    if (tag === 'f') indices.push(...rest.map((r) => Number(r.split('/')[0]) - 1));
  }
  return { positions, indices };
}

const CRC_TABLE = Array.from({ length: 256 }, (_, n) => {
  let c = n;
  for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
  return c >>> 0;
});

function crc32(bytes) {
  let c = 0xffffffff;
  for (const b of bytes) c = CRC_TABLE[(c ^ b) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}

function pngChunk(type, data) {
  const out = Buffer.alloc(12 + data.length);
  out.writeUInt32BE(data.length, 0);
  out.write(type, 4, 'latin1');
  data.copy(out, 8);
  out.writeUInt32BE(crc32(out.subarray(4, 8 + data.length)), 8 + data.length);
  return out;
}

/** A 4 x 4 RGB checker of green and magenta. */
export function checkerPng() {
  const size = 4;
  const rows = [];
  for (let y = 0; y < size; y++) {
    const row = [0];
    for (let x = 0; x < size; x++) row.push(...((x + y) % 2 ? [255, 0, 255] : [0, 255, 0]));
    rows.push(...row);
  }
  const header = Buffer.alloc(13);
  header.writeUInt32BE(size, 0);
  header.writeUInt32BE(size, 4);
  header.set([8, 2, 0, 0, 0], 8);
  return Buffer.concat([
    Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]),
    pngChunk('IHDR', header),
    pngChunk('IDAT', deflateSync(Buffer.from(rows))),
    pngChunk('IEND', Buffer.alloc(0)),
  ]);
}

const pad4 = (buffer, fill = 0) =>
  Buffer.concat([buffer, Buffer.alloc((4 - (buffer.length % 4)) % 4, fill)]);

/** The GLB: one mesh (POSITION, TEXCOORD_0, u32 indices), one textured material. */
export function texturedGlb(objText) {
  const { positions, indices } = parseObj(objText);
  const pos = Buffer.from(new Float32Array(positions.flat()).buffer);
  const uv = Buffer.from(
    new Float32Array(
      positions.flatMap(([x, y, z]) => [(Math.atan2(y, x) / Math.PI + 1) * 2, z * 2 + 0.5]),
    ).buffer,
  );
  const idx = Buffer.from(new Uint32Array(indices).buffer);
  const png = pad4(checkerPng());
  const views = [pos, uv, idx, png];
  let offset = 0;
  const bufferViews = views.map((v) => {
    const view = { buffer: 0, byteOffset: offset, byteLength: v.length };
    offset += v.length;
    return view;
  });
  const min = [0, 1, 2].map((k) => Math.min(...positions.map((p) => p[k])));
  const max = [0, 1, 2].map((k) => Math.max(...positions.map((p) => p[k])));
  const doc = {
    asset: { version: '2.0', generator: 'beltrami tests/clients' },
    scene: 0,
    scenes: [{ nodes: [0] }],
    nodes: [{ mesh: 0 }],
    meshes: [{ name: 'textured', primitives: [{ attributes: { POSITION: 0, TEXCOORD_0: 1 }, indices: 2, material: 0 }] }],
    materials: [{ pbrMetallicRoughness: { baseColorTexture: { index: 0 }, metallicFactor: 0 } }],
    textures: [{ source: 0, sampler: 0 }],
    samplers: [{ magFilter: 9728, minFilter: 9728 }],
    images: [{ bufferView: 3, mimeType: 'image/png' }],
    buffers: [{ byteLength: offset }],
    bufferViews,
    accessors: [
      { bufferView: 0, componentType: 5126, count: positions.length, type: 'VEC3', min, max },
      { bufferView: 1, componentType: 5126, count: positions.length, type: 'VEC2' },
      { bufferView: 2, componentType: 5125, count: indices.length, type: 'SCALAR' },
    ],
  };
  const json = pad4(Buffer.from(JSON.stringify(doc)), 0x20);
  const bin = Buffer.concat(views);
  const chunk = (type, data) => {
    const head = Buffer.alloc(8);
    head.writeUInt32LE(data.length, 0);
    head.writeUInt32LE(type, 4);
    return Buffer.concat([head, data]);
  };
  const body = Buffer.concat([chunk(0x4e4f534a, json), chunk(0x004e4942, bin)]);
  const header = Buffer.alloc(12);
  header.writeUInt32LE(0x46546c67, 0);
  header.writeUInt32LE(2, 4);
  header.writeUInt32LE(12 + body.length, 8);
  return Buffer.concat([header, body]);
}

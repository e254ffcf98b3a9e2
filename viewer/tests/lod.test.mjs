// Unit tests of the level of detail (src/lod.js), in Node: no browser, no server.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { clusterIndex } from '../src/lod.js';

/** A closed UV sphere of radius 1: `rings` x `segments` quads as triangles, plus the poles. */
function uvSphere(rings, segments) {
  const positions = [0, 0, 1];
  for (let i = 1; i < rings; i++) {
    const theta = (Math.PI * i) / rings;
    for (let j = 0; j < segments; j++) {
      const phi = (2 * Math.PI * j) / segments;
      positions.push(Math.sin(theta) * Math.cos(phi), Math.sin(theta) * Math.sin(phi), Math.cos(theta));
    }
  }
  positions.push(0, 0, -1);
  const south = positions.length / 3 - 1;
  const at = (i, j) => 1 + (i - 1) * segments + (j % segments);
  const index = [];
  for (let j = 0; j < segments; j++) index.push(0, at(1, j), at(1, j + 1));
  for (let i = 1; i < rings - 1; i++) {
    for (let j = 0; j < segments; j++) {
      index.push(at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j), at(i + 1, j + 1), at(i, j + 1));
    }
  }
  for (let j = 0; j < segments; j++) index.push(at(rings - 1, j), south, at(rings - 1, j + 1));
  return { positions: Float32Array.from(positions), index: Uint32Array.from(index) };
}

function area(positions, index) {
  let total = 0;
  for (let t = 0; t < index.length; t += 3) {
    const [a, b, c] = [index[t], index[t + 1], index[t + 2]].map((v) => [0, 1, 2].map((k) => positions[3 * v + k]));
    const u = [0, 1, 2].map((k) => b[k] - a[k]);
    const w = [0, 1, 2].map((k) => c[k] - a[k]);
    const cross = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]];
    total += Math.hypot(...cross) / 2;
  }
  return total;
}

test('the coarse index keeps about the target vertex count and the surface', () => {
  const { positions, index } = uvSphere(400, 800); // 319,202 vertices, 638,400 triangles
  const n = positions.length / 3;
  for (const target of [5000, 50000]) {
    const coarse = clusterIndex(positions, index, target);
    assert.equal(coarse.length % 3, 0);
    const used = new Set(coarse);
    assert.ok(used.size > target / 3 && used.size < target * 3, `${used.size} vertices for ${target}`);
    assert.ok(coarse.length < index.length / 4, `${coarse.length / 3} triangles`);
    for (let t = 0; t < coarse.length; t += 3) {
      const [a, b, c] = [coarse[t], coarse[t + 1], coarse[t + 2]];
      assert.ok(a < n && b < n && c < n, `triangle ${t / 3} names a vertex the mesh has`);
      assert.ok(a !== b && b !== c && a !== c, `triangle ${t / 3} is not degenerate`);
    }
    // The coarse surface covers the sphere (area 4 pi) within a few per cent; it has no
    // holes to speak of and no triangle twice.
    const ratio = area(positions, coarse) / (4 * Math.PI);
    assert.ok(ratio > 0.9 && ratio < 1.1, `area ratio ${ratio} for ${target}`);
    const keys = new Set();
    for (let t = 0; t < coarse.length; t += 3) {
      const key = [coarse[t], coarse[t + 1], coarse[t + 2]].sort((x, y) => x - y).join(',');
      assert.ok(!keys.has(key), `triangle ${key} twice`);
      keys.add(key);
    }
  }
});

test('the coarse index is deterministic and a small mesh stays whole', () => {
  const { positions, index } = uvSphere(20, 40);
  const a = clusterIndex(positions, index, 1e6);
  assert.deepEqual(a, clusterIndex(positions, index, 1e6));
  // With more cells than vertices every vertex is its own cell: every triangle is kept.
  assert.equal(a.length, index.length);
});

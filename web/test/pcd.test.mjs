import assert from 'node:assert/strict';
import { test } from 'node:test';

import { bounds, densityGrid, parsePcd, PcdError } from '../src/pcd.js';

function binaryPcd(points, { viewpoint = '0 0 0 1 0 0 0', truncate = 0 } = {}) {
  const header = `# test\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH ${points.length}\nHEIGHT 1\nVIEWPOINT ${viewpoint}\nPOINTS ${points.length}\nDATA binary\n`;
  const head = new TextEncoder().encode(header);
  const body = new DataView(new ArrayBuffer(points.length * 16));
  points.forEach((p, i) => p.forEach((v, k) => body.setFloat32(16 * i + 4 * k, v, true)));
  const out = new Uint8Array(head.length + body.byteLength - truncate);
  out.set(head);
  out.set(new Uint8Array(body.buffer).subarray(0, body.byteLength - truncate), head.length);
  return out.buffer;
}

test('reads binary PCD as the server writes it', () => {
  const cloud = parsePcd(binaryPcd([[1, 2, 3, 10], [19.5, 0.25, -1, 200]], { viewpoint: '40 20 0 1 0 0 0' }));
  assert.equal(cloud.count, 2);
  assert.deepEqual(Array.from(cloud.positions), [1, 2, 3, 19.5, 0.25, -1]);
  assert.deepEqual(Array.from(cloud.intensity), [10, 200]);
  assert.deepEqual(cloud.viewpoint, [40, 20, 0]);
});

test('reads ascii PCD and an empty cloud', () => {
  const text = 'VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n1 2 3\n4 5 6\n';
  const cloud = parsePcd(new TextEncoder().encode(text).buffer);
  assert.deepEqual(Array.from(cloud.positions), [1, 2, 3, 4, 5, 6]);
  assert.equal(cloud.intensity, null);
  assert.equal(parsePcd(binaryPcd([])).count, 0);
});

test('refuses truncated, headerless and compressed files', () => {
  assert.throws(() => parsePcd(binaryPcd([[1, 2, 3, 4]], { truncate: 3 })), PcdError);
  assert.throws(() => parsePcd(new TextEncoder().encode('garbage').buffer), PcdError);
  const compressed = 'VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary_compressed\n';
  assert.throws(() => parsePcd(new TextEncoder().encode(compressed).buffer), /not supported/);
});

test('bounds and the top-down density grid', () => {
  const positions = new Float32Array([0.5, 0.5, 0, 0.6, 0.4, 1, 19.9, 19.9, 2, 25, 5, 0]);
  assert.deepEqual(bounds(positions), { min: [0.5, Math.fround(0.4), 0], max: [25, Math.fround(19.9), 2] });
  assert.equal(bounds(new Float32Array()), null);
  const grid = densityGrid(positions, 0, 0, 20, 4, 4);
  // Two points in the south-west cell (bottom-left row of the image), one in the north-east, one outside.
  assert.equal(grid.counts[3 * 4 + 0], 2);
  assert.equal(grid.counts[0 * 4 + 3], 1);
  assert.equal(grid.max, 2);
  assert.equal(grid.counts.reduce((a, b) => a + b, 0), 3);
});

import assert from 'node:assert/strict';
import { test } from 'node:test';

import { TileIndex, ViewTransform } from '../src/tile_index.js';

function overview(tiles, size = 20) {
  return {
    tile_size_m: size,
    count: tiles.length,
    ix: tiles.map((t) => t[0]),
    iy: tiles.map((t) => t[1]),
    version: tiles.map(() => 1),
    revision: tiles.map((_, i) => i + 1),
    point_count: tiles.map(() => 100),
    score: tiles.map((t) => t[2] ?? null),
    flagged: tiles.map((t) => (t[3] ? 1 : 0)),
    proposed: tiles.map(() => 0),
  };
}

test('a whole-map overview replaces the index and gives the extent', () => {
  const index = new TileIndex();
  index.merge(overview([[0, 0, 0.9], [2, 1, 0.1, true], [-1, 3]]));
  assert.equal(index.size, 3);
  assert.deepEqual(index.extent, { min_x: -20, min_y: 0, max_x: 60, max_y: 80 });
  assert.equal(index.at(45, 30).flagged, true);
  assert.equal(index.at(-5, 70).score, null);
  assert.equal(index.at(100, 100), undefined);
  const stats = index.stats();
  assert.equal(stats.flagged, 1);
  assert.equal(stats.scored, 2);
  assert.ok(Math.abs(stats.meanScore - 0.5) < 1e-12);
  index.merge(overview([]));
  assert.equal(index.size, 0);
  assert.equal(index.extent, null);
});

test('a box refresh replaces only the tiles of the box', () => {
  const index = new TileIndex();
  index.merge(overview([[0, 0, 0.9], [5, 5, 0.8], [6, 5, 0.7]]));
  // The box holds (5,5) and (6,5); the refresh says (6,5) is gone and (5,5) changed.
  index.merge(overview([[5, 5, 0.2, true]]), { min_x: 100, min_y: 100, max_x: 140, max_y: 120 });
  assert.equal(index.size, 2);
  assert.equal(index.get(5, 5).score, 0.2);
  assert.equal(index.get(6, 5), undefined);
  assert.equal(index.get(0, 0).score, 0.9);
});

test('the view transform round-trips, fits and zooms about the cursor', () => {
  const v = new ViewTransform();
  v.resize(800, 600);
  v.fit({ min_x: 0, min_y: 0, max_x: 80, max_y: 60 }, 0);
  assert.equal(v.scale, 10);
  assert.deepEqual(v.toScreen(0, 60), [0, 0]);
  assert.deepEqual(v.toScreen(80, 0), [800, 600]);
  const [mx, my] = v.toMap(123, 456);
  const [px, py] = v.toScreen(mx, my);
  assert.ok(Math.abs(px - 123) < 1e-9 && Math.abs(py - 456) < 1e-9);
  const before = v.toMap(200, 100);
  v.zoomAt(2.5, 200, 100);
  const after = v.toMap(200, 100);
  assert.ok(Math.abs(before[0] - after[0]) < 1e-9 && Math.abs(before[1] - after[1]) < 1e-9);
  v.panBy(50, 0);
  assert.ok(Math.abs(v.toMap(250, 100)[0] - after[0]) < 1e-9);
  const box = v.visibleBox();
  assert.ok(box.min_x < box.max_x && box.min_y < box.max_y);
});

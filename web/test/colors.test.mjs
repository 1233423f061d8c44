import assert from 'node:assert/strict';
import { test } from 'node:test';

import { bucketRgb, kBuckets, kUnscoredRgb, kValidityStops, validityBucket, validityRgb } from '../src/colors.js';

test('the ramp hits its stops and stays inside them', () => {
  for (const [s, rgb] of kValidityStops) assert.deepEqual(validityRgb(s), rgb);
  assert.deepEqual(validityRgb(-3), kValidityStops[0][1]);
  assert.deepEqual(validityRgb(7), kValidityStops[kValidityStops.length - 1][1]);
});

test('bad reads red, good reads blue', () => {
  const [r0, , b0] = validityRgb(0);
  const [r1, , b1] = validityRgb(1);
  assert.ok(r0 > b0 && b1 > r1);
});

test('never-scored tiles are grey, not a score', () => {
  assert.deepEqual(validityRgb(null), kUnscoredRgb);
  assert.deepEqual(validityRgb(undefined), kUnscoredRgb);
  assert.equal(validityBucket(null), -1);
  assert.deepEqual(bucketRgb(-1), kUnscoredRgb);
});

test('buckets cover [0, 1] with 1.0 in the last one', () => {
  assert.equal(validityBucket(0), 0);
  assert.equal(validityBucket(1), kBuckets - 1);
  assert.equal(validityBucket(0.5), kBuckets / 2);
  for (let s = 0; s <= 1; s += 0.01) {
    const b = validityBucket(s);
    assert.ok(b >= 0 && b < kBuckets);
  }
});

import assert from 'node:assert/strict';
import { test } from 'node:test';

import { formatCount, formatScore, percent, timeAgo } from '../src/format.js';

test('time ago in the units an operator reads', () => {
  const now = 1_700_000_000_000;
  assert.equal(timeAgo(now - 5_000, now), '5 s ago');
  assert.equal(timeAgo(now - 5 * 60_000, now), '5 min ago');
  assert.equal(timeAgo(now - 3 * 3_600_000, now), '3 h ago');
  assert.equal(timeAgo(now - 2 * 86_400_000, now), '2 d ago');
  assert.equal(timeAgo(now + 10_000, now), 'just now');
  assert.equal(timeAgo(0, now), '—');
});

test('scores, counts and ratios', () => {
  assert.equal(formatScore(null), 'not scored');
  assert.equal(formatScore(0.456), '0.46');
  assert.equal(formatCount(1234), '1,234');
  assert.equal(formatCount(45_000), '45 k');
  assert.equal(formatCount(2_500_000), '2.5 M');
  assert.equal(percent(0.314), '31 %');
});

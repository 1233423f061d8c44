// Validity colour scale: a red-to-blue diverging ramp (after ColorBrewer's
// RdYlBu, which stays readable for red-green colour blindness), so "bad"
// reads as red and "fine" as blue, with a light yellow in the middle.
// Pure functions: the page, its legend and the browser test share them.

export const kValidityStops = [
  [0.0, [178, 24, 43]],
  [0.3, [239, 138, 98]],
  [0.55, [253, 219, 135]],
  [0.8, [145, 191, 219]],
  [1.0, [44, 123, 182]],
];

export const kUnscoredRgb = [200, 204, 210];
export const kFlagMarkRgb = [20, 20, 24];

// [r, g, b] (0..255) for a score in [0, 1]; null/undefined: never scored.
export function validityRgb(score) {
  if (score === null || score === undefined || !Number.isFinite(score)) return kUnscoredRgb.slice();
  const s = Math.min(1, Math.max(0, score));
  for (let i = 1; i < kValidityStops.length; ++i) {
    const [s1, c1] = kValidityStops[i];
    if (s <= s1) {
      const [s0, c0] = kValidityStops[i - 1];
      const t = (s - s0) / (s1 - s0);
      return c0.map((v, k) => Math.round(v + (c1[k] - v) * t));
    }
  }
  return kValidityStops[kValidityStops.length - 1][1].slice();
}

export function rgbCss([r, g, b]) {
  return `rgb(${r}, ${g}, ${b})`;
}

// Scores are drawn in 5 % buckets: one fillStyle per bucket keeps a frame of
// thousands of tiles to a few dozen style changes.
export const kBuckets = 20;
export function validityBucket(score) {
  if (score === null || score === undefined || !Number.isFinite(score)) return -1;
  return Math.min(kBuckets - 1, Math.max(0, Math.floor(score * kBuckets)));
}
export function bucketRgb(bucket) {
  return bucket < 0 ? kUnscoredRgb.slice() : validityRgb((bucket + 0.5) / kBuckets);
}

// Height ramp for point views (turbo-like, perceptually ordered): t in [0, 1].
const kHeightStops = [
  [0.0, [48, 18, 59]],
  [0.25, [70, 134, 251]],
  [0.5, [27, 229, 181]],
  [0.75, [250, 186, 57]],
  [1.0, [122, 4, 3]],
];
export function heightRgb(t) {
  const s = Math.min(1, Math.max(0, Number.isFinite(t) ? t : 0));
  for (let i = 1; i < kHeightStops.length; ++i) {
    const [s1, c1] = kHeightStops[i];
    if (s <= s1) {
      const [s0, c0] = kHeightStops[i - 1];
      const u = (s - s0) / (s1 - s0);
      return c0.map((v, k) => Math.round(v + (c1[k] - v) * u));
    }
  }
  return kHeightStops[kHeightStops.length - 1][1].slice();
}

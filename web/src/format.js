// Small text helpers for the page (pure: unit-tested under node).

// "3 min ago", "2 h ago", "5 d ago"; a date beyond a month.
export function timeAgo(unixMs, nowMs = Date.now()) {
  if (!Number.isFinite(unixMs) || unixMs <= 0) return '—';
  const s = Math.round((nowMs - unixMs) / 1000);
  if (s < 0) return 'just now';
  if (s < 60) return `${s} s ago`;
  if (s < 3600) return `${Math.floor(s / 60)} min ago`;
  if (s < 86400) return `${Math.floor(s / 3600)} h ago`;
  if (s < 30 * 86400) return `${Math.floor(s / 86400)} d ago`;
  return new Date(unixMs).toISOString().slice(0, 10);
}

export function isoTime(unixMs) {
  if (!Number.isFinite(unixMs) || unixMs <= 0) return '';
  return new Date(unixMs).toISOString().replace('T', ' ').slice(0, 19) + ' UTC';
}

export function tileLabel(ix, iy) {
  return `(${ix}, ${iy})`;
}

export function formatScore(score) {
  return score === null || score === undefined ? 'not scored' : score.toFixed(2);
}

export function formatCount(n) {
  if (!Number.isFinite(n)) return '—';
  if (n >= 1e6) return `${(n / 1e6).toFixed(1)} M`;
  if (n >= 1e4) return `${(n / 1e3).toFixed(0)} k`;
  return n.toLocaleString('en-US');
}

export function percent(x) {
  return Number.isFinite(x) ? `${Math.round(x * 100)} %` : '—';
}

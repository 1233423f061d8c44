// fleetmap operator dashboard: wires the API client, the tile map, the side
// lists and the tile panel, and refreshes them every few seconds.
import './style.css';

import { Api, ApiError, mapPath, tilePath } from './api.js';
import { kFlagMarkRgb, kUnscoredRgb, kValidityStops, rgbCss } from './colors.js';
import { formatCount, formatScore } from './format.js';
import { el, renderCommits, renderProposals, renderReports } from './lists.js';
import { TileIndex } from './tile_index.js';
import { TileMap } from './tile_map.js';
import { TilePanel } from './tile_panel.js';

const kRefreshMs = 10000;
const kRecentCommits = 50;
const kRecentReports = 50;
const kReportPage = 1000;
const kMaxReportPages = 20;

const $ = (sel) => document.querySelector(sel);

const state = {
  api: new Api(),
  who: null,
  map: null,
  info: null,
  index: new TileIndex(),
  commits: [],
  reports: [],
  reportsAfter: 0,
  proposals: [],
  refreshTimer: null,
  loading: false,
  queued: null,
};

let bannerTimer = null;
function setBanner(text, kind = 'error') {
  const banner = $('#banner');
  banner.textContent = text || '';
  banner.className = `banner ${kind}`;
  banner.hidden = !text;
  // Confirmations fade; errors stay until the next successful load.
  clearTimeout(bannerTimer);
  if (text && kind === 'ok') bannerTimer = setTimeout(() => setBanner(''), 8000);
}

function setPhase(phase) {
  document.body.dataset.state = phase;
}

function canOperate() {
  return state.who && (state.who.role === 'operator' || state.who.role === 'admin');
}

function renderIdentity() {
  const who = $('#identity');
  if (!state.who) who.textContent = 'not signed in';
  else if (state.who.name === null) who.textContent = 'anonymous (open reads)';
  else who.textContent = `${state.who.name} · ${state.who.role}`;
  who.classList.toggle('operator', Boolean(canOperate()));
  $('#token').value = '';
  $('#token').placeholder = state.api.token ? 'token set (paste to replace)' : 'paste an API token';
  $('#sign-out').hidden = !state.api.token;
}

function renderLegend() {
  const ramp = $('#legend-ramp');
  const stops = kValidityStops.map(([s, c]) => `${rgbCss(c)} ${s * 100}%`).join(', ');
  ramp.style.background = `linear-gradient(to right, ${stops})`;
  $('#legend-unscored').style.background = rgbCss(kUnscoredRgb);
  $('#legend-flagged').style.borderColor = rgbCss(kFlagMarkRgb);
}

function renderStats() {
  const s = state.index.stats();
  $('#stat-tiles').textContent = formatCount(s.tiles);
  $('#stat-flagged').textContent = formatCount(s.flagged);
  $('#stat-proposed').textContent = formatCount(state.proposals.length);
  $('#stat-score').textContent = s.meanScore === null ? '—' : formatScore(s.meanScore);
  $('#stat-revision').textContent = state.info ? `r${state.info.current_revision}` : '—';
  $('#map-empty').hidden = s.tiles > 0;
}

async function selectTile(ix, iy) {
  const t = state.index.get(ix, iy);
  tileMap.select(t || { ix, iy });
  await panel.open(state.map, state.index.tileSize_m, ix, iy);
}

const tileMap = new TileMap($('#map-canvas'), $('#map-tooltip'), state.index, {
  onSelect: (t) => selectTile(t.ix, t.iy),
  onViewChange: (box) => refreshBox(box),
});

const panel = new TilePanel($('#tile-panel'), state.api, {
  onChanged: (what) => {
    if (what.closed) tileMap.select(null);
    else refresh();
  },
});

async function loadReports(initial) {
  const base = `${mapPath(state.map)}/reports`;
  if (initial) {
    state.reports = [];
    state.reportsAfter = 0;
  }
  // The API pages reports oldest first; walk forward and keep the newest.
  for (let page = 0; page < kMaxReportPages; ++page) {
    const r = await state.api.json(`${base}?after_id=${state.reportsAfter}&limit=${kReportPage}`);
    state.reports.push(...r.reports);
    state.reportsAfter = r.next_after_id;
    if (state.reports.length > kRecentReports) state.reports = state.reports.slice(-kRecentReports);
    if (!r.has_more) break;
  }
}

async function loadCommits() {
  const since = Math.max(0, state.info.current_revision - kRecentCommits);
  const r = await state.api.json(`${mapPath(state.map)}/changes?since=${since}&limit=${kRecentCommits}`);
  state.commits = r.changes.slice().reverse();
}

function renderLists() {
  const onTile = (ix, iy) => selectTile(ix, iy);
  renderCommits($('#commits'), state.commits, { onTile });
  renderReports($('#reports'), [...state.reports].reverse(), { onTile });
  renderProposals($('#proposals'), state.proposals, {
    onTile,
    canReview: canOperate(),
    approve: async (v) => {
      await state.api.post(`${tilePath(state.map, v.ix, v.iy)}/versions/${v.version}/publish`);
      setBanner(`Published v${v.version} of tile (${v.ix}, ${v.iy}).`, 'ok');
      await refresh();
    },
    reject: async (v, reason) => {
      await state.api.post(`${tilePath(state.map, v.ix, v.iy)}/versions/${v.version}/reject`, { reason: reason || 'rejected from the dashboard' });
      setBanner(`Rejected v${v.version} of tile (${v.ix}, ${v.iy}).`, 'ok');
      await refresh();
    },
  });
  $('#commits-count').textContent = String(state.commits.length);
  $('#reports-count').textContent = String(state.reports.length);
  $('#proposals-count').textContent = String(state.proposals.length);
}

// Everything about the current map; `initial` also fits the view.
// A refresh asked for while one runs is queued, not dropped (a map switch
// during an automatic refresh must still load the new map).
async function refresh(initial = false) {
  if (!state.map) return;
  if (state.loading) {
    state.queued = { initial: initial || Boolean(state.queued?.initial) };
    return;
  }
  state.loading = true;
  const map = state.map;
  try {
    const m = mapPath(map);
    const [info, overview, proposed] = await Promise.all([
      state.api.json(m),
      state.api.json(`${m}/overview`),
      state.api.json(`${m}/proposed`),
    ]);
    if (map !== state.map) return;  // switched meanwhile: the queued refresh loads the new one
    state.info = info;
    state.index.merge(overview);
    state.proposals = proposed.versions;
    await Promise.all([loadCommits(), loadReports(initial)]);
    renderStats();
    renderLists();
    if (initial) tileMap.fit();
    else tileMap.redraw();
    if ($('#banner').classList.contains('error')) setBanner('');
    setPhase('ready');
  } catch (e) {
    showFailure(e);
  } finally {
    state.loading = false;
    if (state.queued) {
      const { initial: again } = state.queued;
      state.queued = null;
      refresh(again);
    }
  }
}

// After a pan or zoom into part of a large map: refresh only what is visible.
async function refreshBox(box) {
  if (!state.map || state.index.size < 2000) return;
  try {
    const q = `min_x=${box.min_x}&min_y=${box.min_y}&max_x=${box.max_x}&max_y=${box.max_y}`;
    state.index.merge(await state.api.json(`${mapPath(state.map)}/overview?${q}`), box);
    renderStats();
    tileMap.redraw();
  } catch (e) {
    showFailure(e);
  }
}

function showFailure(e) {
  if (e instanceof ApiError && e.status === 401) {
    setBanner(`${e.display}. Paste a reader (or operator) token above to see the map.`);
    setPhase('auth');
    return;
  }
  if (e instanceof ApiError && e.status === 0) setBanner(`Cannot reach the map server: ${e.message}. Showing the last data loaded.`);
  else if (e instanceof ApiError) setBanner(`The server answered with an error: ${e.display}`);
  else setBanner(`Something went wrong in the page: ${e.message}`);
  setPhase('error');
}

async function connect() {
  setPhase('loading');
  try {
    state.who = await state.api.json('/auth/whoami');
  } catch (e) {
    state.who = null;
    renderIdentity();
    return showFailure(e);
  }
  renderIdentity();
  try {
    const { maps } = await state.api.json('/maps');
    const select = $('#map-select');
    select.replaceChildren(...maps.map((m) => el('option', { value: m.name, text: m.name })));
    if (maps.length === 0) {
      setBanner('The store has no maps yet: import one with `fleetmap import`.', 'info');
      setPhase('ready');
      return;
    }
    const wanted = new URLSearchParams(location.hash.slice(1)).get('map');
    state.map = maps.some((m) => m.name === wanted) ? wanted : maps[0].name;
    select.value = state.map;
    await refresh(true);
  } catch (e) {
    showFailure(e);
  }
  clearInterval(state.refreshTimer);
  state.refreshTimer = setInterval(() => {
    if (document.visibilityState === 'visible' && $('#auto-refresh').checked) refresh();
  }, kRefreshMs);
}

function wire() {
  $('#token-form').addEventListener('submit', (e) => {
    e.preventDefault();
    const token = $('#token').value.trim();
    if (!token) return;
    state.api.setToken(token);
    setBanner('');
    connect();
  });
  $('#sign-out').addEventListener('click', () => {
    state.api.setToken('');
    connect();
  });
  $('#map-select').addEventListener('change', (e) => {
    state.map = e.target.value;
    location.hash = `map=${encodeURIComponent(state.map)}`;
    panel.close();
    tileMap.fitted = false;
    refresh(true);
  });
  $('#fit').addEventListener('click', () => tileMap.fit());
  $('#zoom-in').addEventListener('click', () => tileMap.zoom(1.5));
  $('#zoom-out').addEventListener('click', () => tileMap.zoom(1 / 1.5));
  $('#refresh').addEventListener('click', () => refresh());
}

// A small handle for the browser test (tests/web): where a tile is drawn.
window.fleetmapDashboard = {
  tileRect: (ix, iy) => tileMap.tileRect(ix, iy),
  drawnTiles: () => tileMap.drawnTiles,
};

renderLegend();
wire();
connect();

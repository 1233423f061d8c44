// The operator dashboard in a real headless Chromium (Debian's chromium,
// driven by playwright-core) against a real `fleetmap serve` over a small map
// made here: 4 x 3 tiles imported from a generated PCD with `fleetmap import`,
// tokens from `fleetmap token add`, then validity verdicts, mismatch reports,
// a manual commit and a proposed repair through the HTTP API. It checks what
// an operator would look at: the tiles drawn in the right colours, the flagged
// tile crossed out, commits and reports listed, a tile's history with its
// authors and its points drawn, an approval that a reader token may not do
// (error shown) and an operator token does (the version becomes the head),
// and a clear message when the server goes away. A screenshot is saved.
//
// Environment (set by tests/web/CMakeLists.txt):
//   FLEETMAP_BIN                the fleetmap executable
//   FLEETMAP_WEB_NODE_MODULES   node_modules with playwright-core
//   FLEETMAP_WEB_OUT            where the screenshots go
//   FLEETMAP_CHROMIUM           browser (default /usr/bin/chromium)
// Exit 77 (ctest SKIP_RETURN_CODE) only when the browser is not installed.
import { spawn, execFileSync } from 'node:child_process';
import { existsSync, mkdirSync, mkdtempSync, rmSync, writeFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import { tmpdir } from 'node:os';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';

const here = dirname(fileURLToPath(import.meta.url));
const colors = await import(pathToFileURL(resolve(here, '../../web/src/colors.js')).href);

const kTimeoutMs = 170000;
const chromiumPath = process.env.FLEETMAP_CHROMIUM || '/usr/bin/chromium';
const fleetmap = process.env.FLEETMAP_BIN;
const nodeModules = process.env.FLEETMAP_WEB_NODE_MODULES;
const outDir = process.env.FLEETMAP_WEB_OUT || tmpdir();

if (!existsSync(chromiumPath)) {
  console.log(`SKIP: no browser at ${chromiumPath} (install Debian's chromium: tools/setup.sh does)`);
  process.exit(77);
}
if (!fleetmap || !existsSync(fleetmap)) throw new Error(`FLEETMAP_BIN '${fleetmap}' does not exist`);
const { chromium } = createRequire(join(nodeModules, 'noop.js'))('playwright-core');

const work = mkdtempSync(join(tmpdir(), 'fleetmap_web_'));
let server = null;
let context = null;
let passed = 0;

function ok(condition, what, detail = '') {
  if (!condition) throw new Error(`FAILED: ${what}${detail ? ` (${detail})` : ''}`);
  ++passed;
  console.log(`ok ${passed} - ${what}`);
}

async function cleanup() {
  try {
    if (context) await context.close();
  } catch {
    // The browser may already be gone.
  }
  if (server && server.exitCode === null) {
    server.kill('SIGTERM');
    await new Promise((done) => {
      const force = setTimeout(() => {
        server.kill('SIGKILL');
        done();
      }, 5000);
      server.once('exit', () => {
        clearTimeout(force);
        done();
      });
    });
  }
  rmSync(work, { recursive: true, force: true });
}

// Whatever happens, the server and the browser go away and the test ends.
const watchdog = setTimeout(async () => {
  console.error(`FAILED: the test did not finish within ${kTimeoutMs / 1000} s`);
  await cleanup();
  process.exit(1);
}, kTimeoutMs);

// A survey of 4 x 3 tiles (80 x 60 m, 20 m tiles): ground on a 1 m grid,
// a building block over tiles (1,1)-(2,1) and a row of poles.
function writeSurvey(path) {
  const lines = [];
  for (let x = 0.5; x < 80; x += 1) {
    for (let y = 0.5; y < 60; y += 1) lines.push(`${x} ${y} ${(0.02 * Math.sin(x) * Math.cos(y)).toFixed(3)} 20`);
  }
  for (let z = 0.25; z < 9; z += 0.5) {
    for (let t = 0; t <= 24; t += 0.5) {
      lines.push(`${28 + t} 26 ${z} 80`, `${28 + t} 34 ${z} 80`);
      if (t <= 8) lines.push(`28 ${26 + t} ${z} 80`, `52 ${26 + t} ${z} 80`);
    }
  }
  for (let px = 5; px < 80; px += 10) for (let z = 0; z < 5; z += 0.25) lines.push(`${px} 55 ${z} 200`);
  const header = [
    '# fleetmap dashboard test survey',
    'VERSION 0.7', 'FIELDS x y z intensity', 'SIZE 4 4 4 4', 'TYPE F F F F', 'COUNT 1 1 1 1',
    `WIDTH ${lines.length}`, 'HEIGHT 1', 'VIEWPOINT 0 0 0 1 0 0 0', `POINTS ${lines.length}`, 'DATA ascii',
  ];
  writeFileSync(path, `${header.join('\n')}\n${lines.join('\n')}\n`);
}

// A wide map of 60 x 50 tiles with a few points each: thousands of tiles to draw.
function writeWideSurvey(path) {
  const lines = [];
  for (let ix = 0; ix < 60; ++ix) {
    for (let iy = 0; iy < 50; ++iy) lines.push(`${ix * 20 + 5} ${iy * 20 + 5} 0 10`, `${ix * 20 + 15} ${iy * 20 + 15} 1 10`);
  }
  const header = ['VERSION 0.7', 'FIELDS x y z intensity', 'SIZE 4 4 4 4', 'TYPE F F F F', 'COUNT 1 1 1 1',
    `WIDTH ${lines.length}`, 'HEIGHT 1', `POINTS ${lines.length}`, 'DATA ascii'];
  writeFileSync(path, `${header.join('\n')}\n${lines.join('\n')}\n`);
}

function writeEmptySurvey(path) {
  writeFileSync(path, 'VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 0\nHEIGHT 1\nPOINTS 0\nDATA ascii\n');
}

function run(...args) {
  return execFileSync(fleetmap, args, { encoding: 'utf8', timeout: 30000 });
}

function token(db, name, role) {
  return JSON.parse(run('token', 'add', name, '--role', role, '--db', db, '--json')).secret;
}

async function startServer(db) {
  server = spawn(fleetmap, ['serve', '--db', db, '--listen', '127.0.0.1:0', '--access-log', 'off', '--threads', '8'], {
    stdio: ['ignore', 'ignore', 'pipe'],
  });
  let log = '';
  return new Promise((done, fail) => {
    const timer = setTimeout(() => fail(new Error(`server did not start: ${log}`)), 15000);
    server.stderr.on('data', (chunk) => {
      log += chunk;
      const m = /listening on (http:\/\/127\.0\.0\.1:\d+)/.exec(log);
      if (m) {
        clearTimeout(timer);
        done(m[1]);
      }
    });
    server.once('exit', (code) => fail(new Error(`server exited with ${code}: ${log}`)));
  });
}

async function api(base, secret, method, path, body, type = 'application/json') {
  const res = await fetch(`${base}/api/v1${path}`, {
    method,
    headers: { Authorization: `Bearer ${secret}`, ...(body !== undefined ? { 'Content-Type': type } : {}) },
    body: body === undefined ? undefined : type === 'application/json' ? JSON.stringify(body) : body,
  });
  if (!res.ok) throw new Error(`${method} ${path}: ${res.status} ${await res.text()}`);
  return type === 'application/json' || method !== 'GET' ? res.json() : Buffer.from(await res.arrayBuffer());
}

async function blob(base, secret, ix, iy) {
  const res = await fetch(`${base}/api/v1/maps/demo/tiles/${ix}/${iy}/blob`, { headers: { Authorization: `Bearer ${secret}` } });
  if (!res.ok) throw new Error(`blob ${ix},${iy}: ${res.status}`);
  return Buffer.from(await res.arrayBuffer());
}

// Colour of one canvas pixel at CSS coordinates (the page uses deviceScaleFactor 1).
function pixel(page, selector, x, y) {
  return page.evaluate(
    ([sel, px, py]) => Array.from(document.querySelector(sel).getContext('2d').getImageData(Math.round(px), Math.round(py), 1, 1).data.slice(0, 3)),
    [selector, x, y],
  );
}

function near(a, b, tolerance = 3) {
  return a.every((v, i) => Math.abs(v - b[i]) <= tolerance);
}

async function tileCentre(page, ix, iy) {
  const r = await page.evaluate(([x, y]) => window.fleetmapDashboard.tileRect(x, y), [ix, iy]);
  return [r.x + r.w / 2, r.y + r.h / 2, r];
}

async function main() {
  // The map, its tokens, and its history.
  const db = join(work, 'map.db');
  const pcd = join(work, 'survey.pcd');
  writeSurvey(pcd);
  run('import', '--db', db, '--map', 'demo', '--origin', '31.0251,121.4335,10', '--author', 'survey-team',
    '--message', 'initial survey', pcd);
  writeWideSurvey(join(work, 'wide.pcd'));
  run('import', '--db', db, '--map', 'wide', '--origin', '31.0251,121.4335,10', join(work, 'wide.pcd'));
  writeEmptySurvey(join(work, 'empty.pcd'));
  run('import', '--db', db, '--map', 'empty', '--origin', '31.0251,121.4335,10', join(work, 'empty.pcd'));
  const operator = token(db, 'alice', 'operator');
  const reader = token(db, 'viewer', 'reader');
  const robot = token(db, 'robot-7', 'robot');
  const base = await startServer(db);
  console.log(`# server at ${base}`);

  await api(base, robot, 'POST', '/maps/demo/reports', {
    reports: [
      { report_uid: 'r-1', ix: 1, iy: 1, robot_id: 'robot-7', observed_unix_ms: Date.now() - 60000, inlier_ratio: 0.31, unexplained_ratio: 0.4, free_space_violation_ratio: 0.25, pose_disagreement_m: 0.8 },
      { report_uid: 'r-2', ix: 1, iy: 1, robot_id: 'robot-9', observed_unix_ms: Date.now() - 30000, inlier_ratio: 0.35, unexplained_ratio: 0.38, free_space_violation_ratio: 0.2, pose_disagreement_m: 0.7 },
      { report_uid: 'r-3', ix: 0, iy: 0, robot_id: 'robot-7', observed_unix_ms: Date.now() - 10000, inlier_ratio: 0.97, unexplained_ratio: 0.01, free_space_violation_ratio: 0.0, pose_disagreement_m: 0.05 },
    ],
  });
  // A manual commit on (3, 2) by alice, and a proposed repair of (2, 1).
  await api(base, operator, 'POST', '/maps/demo/tiles/3/2/versions?based_on_version=1&source=manual&message=removed%20parked%20trucks',
    await blob(base, operator, 3, 2), 'application/octet-stream');
  await api(base, operator, 'POST', '/maps/demo/tiles/2/1/versions?based_on_version=1&state=proposed&source=repair&message=rebuilt%20from%20LOAM',
    await blob(base, operator, 2, 1), 'application/octet-stream');
  await api(base, operator, 'POST', '/maps/demo/tiles/0/2/versions?based_on_version=1&state=proposed&source=repair&message=rebuilt%20from%20LOAM',
    await blob(base, operator, 0, 2), 'application/octet-stream');

  // Operator verdicts last: the server re-fuses validity from reports and on
  // publication, and a verdict stands until newer evidence arrives.
  const verdicts = [[0, 0, 1.0, false], [1, 0, 0.5, false], [2, 0, 0.1, false], [1, 1, 0.1, true]];
  for (const [ix, iy, score, flagged] of verdicts) {
    await api(base, operator, 'PUT', `/maps/demo/tiles/${ix}/${iy}/validity`, { score, flagged, reason: 'test verdict' });
  }
  const profile = join(work, 'chromium-profile');
  mkdirSync(profile);
  context = await chromium.launchPersistentContext(profile, {
    executablePath: chromiumPath,
    headless: true,
    viewport: { width: 1440, height: 1100 },
    deviceScaleFactor: 1,
    timeout: 30000,
    args: [
      '--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync',
      // WebGL on the CPU, so the three.js view renders without a GPU.
      '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
    ],
  });
  const page = context.pages()[0] || (await context.newPage());
  page.setDefaultTimeout(15000);
  const consoleErrors = [];
  page.on('console', (m) => m.type() === 'error' && consoleErrors.push(m.text()));
  page.on('pageerror', (e) => consoleErrors.push(e.message));
  const offsite = [];
  page.on('request', (r) => !r.url().startsWith(base) && !r.url().startsWith('data:') && offsite.push(r.url()));

  // Without a token the page says what it needs.
  await page.goto(base + '/');
  await page.waitForSelector('body[data-state="auth"]');
  ok((await page.textContent('#banner')).includes('token'), 'without a token the page asks for one');

  // A reader sees the map.
  await page.fill('#token', reader);
  await page.click('#token-form button[type=submit]');
  await page.waitForSelector('body[data-state="ready"]');
  await page.waitForFunction(() => document.querySelector('#map-canvas').dataset.drawnTiles === '12');
  ok((await page.textContent('#stat-tiles')) === '12', 'the header counts 12 tiles');
  ok((await page.textContent('#stat-flagged')) === '1', 'the header counts 1 flagged tile');
  ok((await page.textContent('#identity')).includes('viewer'), 'the page shows who is signed in');

  for (const [ix, iy, score] of verdicts.filter((v) => !v[3])) {
    const [x, y] = await tileCentre(page, ix, iy);
    const got = await pixel(page, '#map-canvas', x, y);
    const want = colors.bucketRgb(colors.validityBucket(score));
    ok(near(got, want), `tile (${ix}, ${iy}) with validity ${score} is drawn rgb(${want})`, `got rgb(${got})`);
  }
  const [ux, uy] = await tileCentre(page, 3, 0);
  ok(near(await pixel(page, '#map-canvas', ux, uy), colors.kUnscoredRgb), 'an unscored tile is drawn grey');
  // The flagged tile carries the dark cross on its diagonal; an unflagged tile of the same score does not.
  const [, , flaggedRect] = await tileCentre(page, 1, 1);
  const [, , plainRect] = await tileCentre(page, 2, 0);
  const onDiagonal = (r) => [r.x + r.w * 0.3, r.y + r.h * 0.3];
  ok(near(await pixel(page, '#map-canvas', ...onDiagonal(flaggedRect)), colors.kFlagMarkRgb, 40), 'the flagged tile is crossed out');
  ok(!near(await pixel(page, '#map-canvas', ...onDiagonal(plainRect)), colors.kFlagMarkRgb, 40), 'an unflagged tile is not crossed out');
  // The fit leaves a margin of at least 24 px around the map.
  const [, , westRect] = await tileCentre(page, 0, 1);
  const outside = await pixel(page, '#map-canvas', westRect.x - 12, westRect.y + westRect.h / 2);
  ok(near(outside, [244, 246, 248]), 'outside the map nothing is drawn', `got rgb(${outside})`);
  ok((await page.textContent('.legend')).includes('flagged for repair'), 'the legend explains the marks');

  // Commits and reports are listed.
  const commits = await page.$$eval('#commits li.commit', (items) => items.map((li) => li.textContent));
  ok(commits.length === 13, 'the 13 commits are listed', `${commits.length}`);
  ok(commits[0].includes('alice') && commits[0].includes('manual') && commits[0].includes('removed parked trucks'), 'the newest commit shows author, source and message', commits[0]);
  ok(commits.some((c) => c.includes('survey-team') && c.includes('survey')), 'survey commits show their author');
  const reports = await page.$$eval('#reports li.report', (items) => items.map((li) => li.textContent));
  ok(reports.length === 3 && reports[0].includes('robot-7') && reports[1].includes('robot-9'), 'the reports are listed newest first', reports.join(' | '));
  ok(reports[1].includes('inliers 35 %'), 'a report shows its inlier ratio', reports[1]);

  // Clicking a tile opens its history and draws its points.
  const [cx, cy] = await tileCentre(page, 3, 2);
  const canvasBox = await page.locator('#map-canvas').boundingBox();
  await page.mouse.click(canvasBox.x + cx, canvasBox.y + cy);
  await page.waitForSelector('#tile-panel:not([hidden])');
  await page.waitForFunction(() => Number(document.querySelector('#points-density').dataset.points || 0) > 0);
  ok((await page.textContent('#tile-title')).includes('(3, 2)'), 'clicking a tile opens it');
  const history = await page.$$eval('#history-body tr', (rows) => rows.map((r) => r.textContent));
  ok(history.length === 2, 'the tile has two versions in its history', `${history.length}`);
  ok(history[0].includes('alice') && history[0].includes('removed parked trucks'), 'the newest version names alice', history[0]);
  ok(history[1].includes('survey-team'), 'the first version names the survey team', history[1]);
  const densityLit = await page.evaluate(() => {
    const c = document.querySelector('#points-density');
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let lit = 0;
    for (let i = 0; i < d.length; i += 4) if (d[i] !== 15 || d[i + 1] !== 23 || d[i + 2] !== 42) ++lit;
    return lit;
  });
  ok(densityLit > 2000, 'the top-down density image shows the points', `${densityLit} lit pixels`);
  const webgl = await page.evaluate(() => {
    const c = document.querySelector('#points-3d canvas');
    if (!c) return -1;
    const probe = document.createElement('canvas');
    probe.width = c.width;
    probe.height = c.height;
    const ctx = probe.getContext('2d');
    ctx.drawImage(c, 0, 0);
    const d = ctx.getImageData(0, 0, probe.width, probe.height).data;
    let lit = 0;
    for (let i = 0; i < d.length; i += 4) if (Math.abs(d[i] - 15) + Math.abs(d[i + 1] - 23) + Math.abs(d[i + 2] - 42) > 30) ++lit;
    return lit;
  });
  if (webgl < 0) console.log('# no WebGL in this browser: the 3D view is replaced by a message, the density image stays');
  else ok(webgl > 500, 'the 3D view renders the points', `${webgl} lit pixels`);
  mkdirSync(outDir, { recursive: true });
  await page.screenshot({ path: join(outDir, 'dashboard.png'), fullPage: true });
  console.log(`# screenshot: ${join(outDir, 'dashboard.png')}`);

  // A reader may not approve: the server's refusal is shown on the proposal.
  const proposal = '#proposals li.proposal[data-ix="2"][data-iy="1"]';
  await page.waitForSelector(proposal);
  await page.click(`${proposal} button.approve`);
  await page.waitForSelector(`${proposal} .error:not([hidden])`);
  const refusal = await page.textContent(`${proposal} .error`);
  ok(refusal.includes('403') && refusal.includes('PERMISSION_DENIED'), 'a reader token gets a visible refusal', refusal);

  // An operator approves: the proposal leaves the list and becomes the head.
  await page.fill('#token', operator);
  await page.click('#token-form button[type=submit]');
  await page.waitForFunction(() => document.querySelector('#identity').textContent.includes('alice'));
  await page.waitForSelector(proposal);
  await page.click(`${proposal} button.approve`);
  await page.waitForSelector(proposal, { state: 'detached' });
  const head = await api(base, reader, 'GET', '/maps/demo/tiles/2/1');
  ok(head.version === 2 && head.state === 'published', 'approving makes the proposed version the published head', `v${head.version} ${head.state}`);
  await page.waitForFunction(() => document.querySelector('#commits li.commit').textContent.includes('(2, 1)'));
  ok((await page.textContent('#commits li.commit')).includes('repair'), 'the approved repair tops the commit list');
  ok((await page.textContent('#banner')).includes('Published v2'), 'the page confirms the approval');

  // The other proposal is rejected with a reason: it leaves the list, the head stays.
  const other = '#proposals li.proposal[data-ix="0"][data-iy="2"]';
  await page.fill(`${other} input.reason`, 'seams do not match the neighbours');
  await page.click(`${other} button.reject`);
  await page.waitForSelector('#proposals li.empty');
  const rejected = await api(base, reader, 'GET', '/maps/demo/tiles/0/2/versions/2');
  const kept = await api(base, reader, 'GET', '/maps/demo/tiles/0/2');
  ok(rejected.state === 'rejected' && kept.version === 1, 'rejecting leaves the head and marks the version rejected', `${rejected.state}, head v${kept.version}`);

  ok(offsite.length === 0, 'the page loads nothing from elsewhere', offsite.join(', '));
  // The browser logs the refusals this test provokes (401 without a token, 403 for the reader): those only.
  const unexpected = consoleErrors.filter((e) => !/^Failed to load resource: .* (401|403) /.test(e));
  ok(unexpected.length === 0, 'no script errors in the console', unexpected.join(' | '));

  // An empty map says so.
  await page.selectOption('#map-select', 'empty');
  await page.waitForSelector('#map-empty:not([hidden])');
  ok((await page.textContent('#stat-tiles')) === '0', 'an empty map shows 0 tiles and says it has none');
  ok((await page.textContent('#commits')).includes('No commits yet'), 'an empty map has no commits listed');

  // Thousands of tiles: all drawn in one frame from one overview, and a zoom
  // into part of the map refreshes only the visible box.
  await page.selectOption('#map-select', 'wide');
  await page.waitForFunction(() => document.querySelector('#map-canvas').dataset.drawnTiles === '3000');
  const drawMs = Number(await page.getAttribute('#map-canvas', 'data-draw-ms'));
  ok(drawMs < 250, 'a 3000-tile map is drawn in one frame', `${drawMs.toFixed(1)} ms`);
  const boxQuery = page.waitForResponse((r) => r.url().includes('/maps/wide/overview?min_x=') && r.status() === 200);
  for (let i = 0; i < 4; ++i) await page.click('#zoom-in');
  await boxQuery;
  const visible = Number(await page.getAttribute('#map-canvas', 'data-drawn-tiles'));
  ok(visible > 0 && visible < 3000, 'zoomed in, only the visible tiles are drawn and fetched by box', `${visible} drawn`);
  await page.screenshot({ path: join(outDir, 'dashboard_wide.png') });
  await page.selectOption('#map-select', 'demo');
  await page.waitForFunction(() => document.querySelector('#map-canvas').dataset.drawnTiles === '12');

  // The server goes away: the page says so instead of showing stale data silently.
  server.kill('SIGTERM');
  await new Promise((done) => server.once('exit', done));
  await page.click('#refresh');
  await page.waitForSelector('body[data-state="error"]');
  ok((await page.textContent('#banner')).includes('Cannot reach the map server'), 'a stopped server is reported on the page');
  await page.screenshot({ path: join(outDir, 'dashboard_server_down.png') });
}

let failed = false;
try {
  await main();
} catch (e) {
  failed = true;
  console.error(e.stack || String(e));
} finally {
  clearTimeout(watchdog);
  await cleanup();
}
console.log(`${passed} passed, ${failed ? 1 : 0} failed`);
process.exit(failed ? 1 : 0);

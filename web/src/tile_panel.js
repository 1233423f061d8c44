// The selected tile: its head and validity, its points (3D + top-down
// density), every version with who made it, its mismatch reports, and the
// operator's validity verdict. Any version in the history can be viewed,
// so a proposed repair can be compared with the head before approving it.
import { tilePath } from './api.js';
import { formatScore, isoTime, percent, timeAgo } from './format.js';
import { el } from './lists.js';
import { parsePcd } from './pcd.js';
import { drawDensity, PointView3d } from './point_view.js';

export class TilePanel {
  constructor(root, api, { onChanged }) {
    this.root = root;
    this.api = api;
    this.onChanged = onChanged;
    this.map = null;
    this.tile = null;
    this.view3d = null;
    this.request = 0;
    this.q = (sel) => root.querySelector(sel);
    this.q('#tile-close').addEventListener('click', () => this.close());
    this.q('#mark-valid').addEventListener('click', () => this.setValidity(1.0, false, 'checked by an operator'));
    this.q('#mark-flagged').addEventListener('click', () => this.setValidity(0.0, true, 'flagged by an operator'));
  }

  close() {
    this.root.hidden = true;
    this.tile = null;
    this.onChanged?.({ closed: true });
  }

  ensure3d() {
    if (this.view3d) return;
    this.view3d = new PointView3d(this.q('#points-3d'));
    if (!this.view3d.available) {
      this.q('#points-3d').replaceChildren(el('p', { class: 'muted center', text: `3D view unavailable (WebGL: ${this.view3d.error}); the density image shows the points.` }));
    }
  }

  async open(map, tileSize_m, ix, iy) {
    this.map = map;
    this.tileSize_m = tileSize_m;
    this.tile = { ix, iy };
    this.root.hidden = false;
    const req = ++this.request;
    this.q('#tile-title').textContent = `Tile (${ix}, ${iy})`;
    this.q('#tile-error').hidden = true;
    this.q('#tile-summary').replaceChildren(el('span', { class: 'muted', text: 'loading…' }));
    this.q('#history-body').replaceChildren();
    this.q('#tile-reports').replaceChildren();
    this.ensure3d();
    try {
      const base = tilePath(map, ix, iy);
      const [head, history, reports] = await Promise.all([
        this.api.json(base),
        this.api.json(`${base}/history`),
        this.api.json(`/maps/${encodeURIComponent(map)}/reports?ix=${ix}&iy=${iy}&limit=200`),
      ]);
      if (req !== this.request) return;
      this.renderSummary(head);
      this.renderHistory(history.versions, head.version);
      this.renderReports(reports.reports);
      await this.showVersion(head.version, 'head');
    } catch (e) {
      if (req !== this.request) return;
      this.showError(e);
    }
  }

  showError(e) {
    const box = this.q('#tile-error');
    box.textContent = e.display || e.message;
    box.hidden = false;
  }

  renderSummary(head) {
    const v = head.validity;
    const items = [
      ['head', `v${head.version} (r${head.revision ?? '—'})`],
      ['points', head.point_count.toLocaleString('en-US')],
      ['validity', v ? formatScore(v.score) : 'not scored'],
      ['flagged', v && v.flagged ? 'yes' : 'no'],
      ['last change', `${head.author} · ${timeAgo(head.created_unix_ms)}`],
    ];
    this.q('#tile-summary').replaceChildren(
      ...items.map(([k, val]) => el('div', { class: `kv${k === 'flagged' && val === 'yes' ? ' alarm' : ''}` }, el('span', { class: 'k', text: k }), el('span', { class: 'v', text: val }))),
    );
  }

  renderHistory(versions, headVersion) {
    const body = this.q('#history-body');
    body.replaceChildren();
    for (const v of [...versions].reverse()) {
      const viewButton = el('button', { type: 'button', class: 'link', text: 'view', onclick: () => this.showVersion(v.version, v.state) });
      body.append(
        el(
          'tr',
          { class: `state-${v.state}${v.version === headVersion ? ' head' : ''}`, dataset: { version: v.version } },
          el('td', { text: `v${v.version}${v.version === headVersion ? ' (head)' : ''}` }),
          el('td', {}, el('span', { class: `badge state-${v.state}`, text: v.state })),
          el('td', { class: 'author', text: v.author }),
          el('td', { text: v.source }),
          el('td', { text: timeAgo(v.created_unix_ms), title: isoTime(v.created_unix_ms) }),
          el('td', { class: 'num', text: v.point_count.toLocaleString('en-US') }),
          el('td', { class: 'message', text: v.message || '' }),
          el('td', {}, viewButton),
        ),
      );
    }
  }

  renderReports(reports) {
    const list = this.q('#tile-reports');
    list.replaceChildren();
    if (reports.length === 0) {
      list.append(el('li', { class: 'empty', text: 'No mismatch reports for this tile.' }));
      return;
    }
    for (const r of reports.slice(-20).reverse()) {
      list.append(el('li', {}, el('span', { class: 'robot', text: r.robot_id }),
        el('span', { text: ` inliers ${percent(r.inlier_ratio)} · free-space ${percent(r.free_space_violation_ratio)} · ${timeAgo(r.observed_unix_ms || r.received_unix_ms)}` })));
    }
  }

  async showVersion(version, label) {
    const { ix, iy } = this.tile;
    const req = this.request;
    this.q('#points-caption').textContent = `v${version} (${label}) · loading points…`;
    this.root.querySelectorAll('#history-body tr').forEach((tr) => tr.classList.toggle('viewing', Number(tr.dataset.version) === version));
    try {
      const buffer = await this.api.arrayBuffer(`${tilePath(this.map, ix, iy)}/versions/${version}/blob?format=pcd&frame=tile`);
      if (req !== this.request) return;
      const cloud = parsePcd(buffer);
      const density = this.q('#points-density');
      drawDensity(density, cloud, this.tileSize_m);
      density.dataset.points = String(cloud.count);
      if (this.view3d?.available) this.view3d.show(cloud, this.tileSize_m);
      this.q('#points-caption').textContent = `v${version} (${label}) · ${cloud.count.toLocaleString('en-US')} points · colour: height (3D), density (top-down)`;
    } catch (e) {
      if (req !== this.request) return;
      this.q('#points-caption').textContent = `v${version}: points unavailable`;
      this.showError(e);
    }
  }

  async setValidity(score, flagged, reason) {
    if (!this.tile) return;
    const { ix, iy } = this.tile;
    this.q('#tile-error').hidden = true;
    try {
      await this.api.put(`${tilePath(this.map, ix, iy)}/validity`, { score, flagged, reason });
      this.onChanged?.({ validity: true });
      await this.open(this.map, this.tileSize_m, ix, iy);
    } catch (e) {
      this.showError(e);
    }
  }
}

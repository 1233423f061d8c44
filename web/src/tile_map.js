// The map from above: every known tile as a square on a 2D canvas, coloured
// by validity (colors.js), flagged tiles crossed out, tiles with a proposed
// version dotted, the selected tile outlined. Drawing is one pass over the
// visible tiles grouped by colour bucket, so thousands of tiles redraw in a
// frame; redraws are coalesced with requestAnimationFrame.
import { bucketRgb, kBuckets, kFlagMarkRgb, rgbCss, validityBucket } from './colors.js';
import { formatScore, tileLabel } from './format.js';
import { ViewTransform } from './tile_index.js';

const kBackground = '#f4f6f8';

export class TileMap {
  // index: TileIndex; onSelect(tile); onViewChange(box) after pan/zoom settles.
  constructor(canvas, tooltip, index, { onSelect, onViewChange }) {
    this.canvas = canvas;
    this.tooltip = tooltip;
    this.index = index;
    this.onSelect = onSelect;
    this.onViewChange = onViewChange;
    this.view = new ViewTransform();
    this.selected = null;
    this.pending = false;
    this.drawnTiles = 0;
    this.fitted = false;
    this.viewTimer = null;
    this.attach();
    new ResizeObserver(() => this.resize()).observe(canvas.parentElement);
    this.resize();
  }

  resize() {
    const rect = this.canvas.parentElement.getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    this.canvas.width = Math.max(1, Math.round(rect.width * dpr));
    this.canvas.height = Math.max(1, Math.round(rect.height * dpr));
    this.canvas.style.width = `${rect.width}px`;
    this.canvas.style.height = `${rect.height}px`;
    this.view.resize(rect.width, rect.height);
    if (!this.fitted && this.index.extent) this.fit();
    this.redraw();
  }

  fit() {
    this.view.fit(this.index.extent);
    this.fitted = this.index.extent !== null;
    this.redraw();
  }

  select(tile) {
    this.selected = tile ? { ix: tile.ix, iy: tile.iy } : null;
    this.redraw();
  }

  redraw() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => {
      this.pending = false;
      this.draw();
    });
  }

  // CSS-pixel rectangle of a tile on the canvas (also used by the browser test).
  tileRect(ix, iy) {
    const s = this.index.tileSize_m;
    const [x0, y0] = this.view.toScreen(ix * s, (iy + 1) * s);
    const size = s * this.view.scale;
    return { x: x0, y: y0, w: size, h: size };
  }

  draw() {
    const started = performance.now();
    const ctx = this.canvas.getContext('2d');
    const dpr = window.devicePixelRatio || 1;
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = kBackground;
    ctx.fillRect(0, 0, this.view.width, this.view.height);
    const tiles = this.index.list;
    const size = this.index.tileSize_m * this.view.scale;
    // A hairline gap between tiles once they are big enough to tell apart.
    const gap = size >= 6 ? 1 : 0;
    const buckets = Array.from({ length: kBuckets + 1 }, () => []);
    const marks = [];
    let drawn = 0;
    for (const t of tiles) {
      const r = this.tileRect(t.ix, t.iy);
      if (r.x > this.view.width || r.y > this.view.height || r.x + r.w < 0 || r.y + r.h < 0) continue;
      buckets[validityBucket(t.score) + 1].push(r);
      if (t.flagged || t.proposed) marks.push([t, r]);
      ++drawn;
    }
    buckets.forEach((rects, b) => {
      if (rects.length === 0) return;
      ctx.fillStyle = rgbCss(bucketRgb(b - 1));
      for (const r of rects) ctx.fillRect(r.x + gap / 2, r.y + gap / 2, Math.max(1, r.w - gap), Math.max(1, r.h - gap));
    });
    for (const [t, r] of marks) this.drawMarks(ctx, t, r);
    if (this.selected) {
      const r = this.tileRect(this.selected.ix, this.selected.iy);
      ctx.lineWidth = 3;
      ctx.strokeStyle = '#ffffff';
      ctx.strokeRect(r.x - 1.5, r.y - 1.5, r.w + 3, r.h + 3);
      ctx.lineWidth = 2;
      ctx.strokeStyle = '#0b1f33';
      ctx.strokeRect(r.x - 1.5, r.y - 1.5, r.w + 3, r.h + 3);
    }
    this.drawScaleBar(ctx);
    this.drawnTiles = drawn;
    this.canvas.dataset.drawnTiles = String(drawn);
    this.canvas.dataset.drawMs = (performance.now() - started).toFixed(2);
  }

  drawMarks(ctx, t, r) {
    if (t.flagged) {
      // A dark X with a border: visible on every colour of the ramp.
      const inset = Math.max(1, r.w * 0.12);
      ctx.strokeStyle = rgbCss(kFlagMarkRgb);
      ctx.lineWidth = Math.max(1, Math.min(3, r.w / 8));
      ctx.beginPath();
      ctx.moveTo(r.x + inset, r.y + inset);
      ctx.lineTo(r.x + r.w - inset, r.y + r.h - inset);
      ctx.moveTo(r.x + r.w - inset, r.y + inset);
      ctx.lineTo(r.x + inset, r.y + r.h - inset);
      ctx.stroke();
      if (r.w >= 6) ctx.strokeRect(r.x + 1, r.y + 1, r.w - 2, r.h - 2);
    }
    if (t.proposed && r.w >= 6) {
      // A blue dot with a white rim in the top-right corner: "a version awaits review".
      const rad = Math.max(2.5, Math.min(9, r.w / 9));
      ctx.beginPath();
      ctx.arc(r.x + r.w - rad - 3, r.y + rad + 3, rad, 0, 2 * Math.PI);
      ctx.fillStyle = '#1d4ed8';
      ctx.fill();
      ctx.lineWidth = 2;
      ctx.strokeStyle = '#ffffff';
      ctx.stroke();
    }
  }

  drawScaleBar(ctx) {
    // A round length near 100 px.
    const target_m = 100 / this.view.scale;
    const pow = Math.pow(10, Math.floor(Math.log10(target_m)));
    const length_m = [1, 2, 5, 10].map((k) => k * pow).find((l) => l >= target_m * 0.6) || pow;
    const px = length_m * this.view.scale;
    const x = this.view.width - px - 16, y = this.view.height - 16;
    ctx.fillStyle = 'rgba(255,255,255,0.85)';
    ctx.fillRect(x - 6, y - 18, px + 12, 24);
    ctx.strokeStyle = '#334155';
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.moveTo(x, y - 4);
    ctx.lineTo(x, y);
    ctx.lineTo(x + px, y);
    ctx.lineTo(x + px, y - 4);
    ctx.stroke();
    ctx.fillStyle = '#334155';
    ctx.font = '11px system-ui, sans-serif';
    ctx.textAlign = 'center';
    ctx.fillText(length_m >= 1000 ? `${length_m / 1000} km` : `${length_m} m`, x + px / 2, y - 6);
  }

  tileAtEvent(e) {
    const rect = this.canvas.getBoundingClientRect();
    const [x, y] = this.view.toMap(e.clientX - rect.left, e.clientY - rect.top);
    return this.index.at(x, y);
  }

  viewChanged() {
    this.redraw();
    clearTimeout(this.viewTimer);
    this.viewTimer = setTimeout(() => this.onViewChange(this.view.visibleBox()), 300);
  }

  attach() {
    const c = this.canvas;
    let drag = null;
    c.addEventListener('pointerdown', (e) => {
      drag = { x: e.clientX, y: e.clientY, moved: false };
      c.setPointerCapture(e.pointerId);
    });
    c.addEventListener('pointermove', (e) => {
      if (drag) {
        const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
        if (drag.moved || Math.abs(dx) + Math.abs(dy) > 3) {
          drag.moved = true;
          this.view.panBy(dx, dy);
          drag.x = e.clientX;
          drag.y = e.clientY;
          this.viewChanged();
        }
        this.tooltip.hidden = true;
        return;
      }
      this.showTooltip(e);
    });
    c.addEventListener('pointerup', (e) => {
      if (drag && !drag.moved) {
        const t = this.tileAtEvent(e);
        if (t) this.onSelect(t);
      }
      drag = null;
    });
    c.addEventListener('pointerleave', () => {
      this.tooltip.hidden = true;
    });
    c.addEventListener(
      'wheel',
      (e) => {
        e.preventDefault();
        const rect = c.getBoundingClientRect();
        this.view.zoomAt(Math.exp(-e.deltaY * 0.0015), e.clientX - rect.left, e.clientY - rect.top);
        this.viewChanged();
      },
      { passive: false },
    );
  }

  zoom(factor) {
    this.view.zoomAt(factor, this.view.width / 2, this.view.height / 2);
    this.viewChanged();
  }

  showTooltip(e) {
    const t = this.tileAtEvent(e);
    if (!t) {
      this.tooltip.hidden = true;
      this.canvas.style.cursor = 'grab';
      return;
    }
    this.canvas.style.cursor = 'pointer';
    const parts = [`tile ${tileLabel(t.ix, t.iy)}`, `v${t.version}`, `validity ${formatScore(t.score)}`];
    if (t.flagged) parts.push('flagged');
    if (t.proposed) parts.push('proposal pending');
    this.tooltip.textContent = parts.join(' · ');
    const rect = this.canvas.getBoundingClientRect();
    this.tooltip.style.left = `${e.clientX - rect.left + 14}px`;
    this.tooltip.style.top = `${e.clientY - rect.top + 14}px`;
    this.tooltip.hidden = false;
  }
}

// The tiles the page knows, from GET /maps/{map}/overview (columns), kept in
// typed arrays so thousands of tiles cost a few hundred kilobytes and one pass
// to draw. Merging a box refresh replaces what that box covered.

export class TileIndex {
  constructor(tileSize_m = 20) {
    this.tileSize_m = tileSize_m;
    this.clear();
  }

  clear() {
    this.byKey = new Map();  // "ix,iy" -> tile record
    this.list = [];
    this.extent = null;
  }

  static key(ix, iy) {
    return `${ix},${iy}`;
  }

  get size() {
    return this.list.length;
  }

  get(ix, iy) {
    return this.byKey.get(TileIndex.key(ix, iy));
  }

  // Replaces every tile (whole-map overview), or only those inside `box`
  // (a box refresh: tiles that vanished from the box are dropped).
  merge(overview, box = null) {
    this.tileSize_m = overview.tile_size_m;
    const n = overview.count;
    if (box === null) {
      this.byKey.clear();
    } else {
      for (const [k, t] of this.byKey) {
        if (this.inBox(t, box)) this.byKey.delete(k);
      }
    }
    for (let i = 0; i < n; ++i) {
      const t = {
        ix: overview.ix[i],
        iy: overview.iy[i],
        version: overview.version[i],
        revision: overview.revision[i],
        pointCount: overview.point_count[i],
        score: overview.score[i],
        flagged: overview.flagged[i] === 1,
        proposed: overview.proposed[i] === 1,
      };
      this.byKey.set(TileIndex.key(t.ix, t.iy), t);
    }
    this.list = Array.from(this.byKey.values());
    this.extent = this.computeExtent();
  }

  inBox(t, box) {
    const s = this.tileSize_m;
    return t.ix * s < box.max_x && (t.ix + 1) * s > box.min_x && t.iy * s < box.max_y && (t.iy + 1) * s > box.min_y;
  }

  computeExtent() {
    if (this.list.length === 0) return null;
    let a = Infinity, b = Infinity, c = -Infinity, d = -Infinity;
    for (const t of this.list) {
      if (t.ix < a) a = t.ix;
      if (t.iy < b) b = t.iy;
      if (t.ix > c) c = t.ix;
      if (t.iy > d) d = t.iy;
    }
    const s = this.tileSize_m;
    return { min_x: a * s, min_y: b * s, max_x: (c + 1) * s, max_y: (d + 1) * s };
  }

  // The tile under a map-frame point, if any.
  at(x_m, y_m) {
    return this.get(Math.floor(x_m / this.tileSize_m), Math.floor(y_m / this.tileSize_m));
  }

  stats() {
    let flagged = 0, proposed = 0, scored = 0, sum = 0;
    for (const t of this.list) {
      if (t.flagged) ++flagged;
      if (t.proposed) ++proposed;
      if (t.score !== null && t.score !== undefined) {
        ++scored;
        sum += t.score;
      }
    }
    return { tiles: this.list.length, flagged, proposed, scored, meanScore: scored ? sum / scored : null };
  }
}

// A view transform: map-frame metres <-> canvas CSS pixels (y up in the map,
// down on screen). Pure, so it is unit-tested.
export class ViewTransform {
  constructor() {
    this.scale = 1;  // px per metre
    this.cx = 0;     // map point at the canvas centre
    this.cy = 0;
    this.width = 1;
    this.height = 1;
  }

  resize(width, height) {
    this.width = Math.max(1, width);
    this.height = Math.max(1, height);
  }

  fit(extent, margin_px = 24) {
    if (!extent) {
      this.scale = 2;
      this.cx = 0;
      this.cy = 0;
      return;
    }
    const w = Math.max(1e-6, extent.max_x - extent.min_x);
    const h = Math.max(1e-6, extent.max_y - extent.min_y);
    this.scale = Math.min((this.width - 2 * margin_px) / w, (this.height - 2 * margin_px) / h);
    this.scale = Math.max(1e-4, this.scale);
    this.cx = (extent.min_x + extent.max_x) / 2;
    this.cy = (extent.min_y + extent.max_y) / 2;
  }

  toScreen(x_m, y_m) {
    return [(x_m - this.cx) * this.scale + this.width / 2, this.height / 2 - (y_m - this.cy) * this.scale];
  }

  toMap(px, py) {
    return [(px - this.width / 2) / this.scale + this.cx, this.cy - (py - this.height / 2) / this.scale];
  }

  // Zoom by `factor` keeping the map point under (px, py) fixed.
  zoomAt(factor, px, py) {
    const [mx, my] = this.toMap(px, py);
    this.scale = Math.min(500, Math.max(1e-4, this.scale * factor));
    const [nx, ny] = this.toMap(px, py);
    this.cx += mx - nx;
    this.cy += my - ny;
  }

  panBy(dx_px, dy_px) {
    this.cx -= dx_px / this.scale;
    this.cy += dy_px / this.scale;
  }

  visibleBox() {
    const [x0, y1] = this.toMap(0, 0);
    const [x1, y0] = this.toMap(this.width, this.height);
    return { min_x: x0, min_y: y0, max_x: x1, max_y: y1 };
  }
}

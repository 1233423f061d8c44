// A tile's points, two ways: a 3D view (three.js, orbit to inspect walls and
// poles) and a top-down density image on a 2D canvas, which works everywhere
// (no WebGL needed) and is what an operator compares between versions.
// Points arrive in the tile frame (PCD ?frame=tile), so float32 stays exact.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

import { heightRgb } from './colors.js';
import { bounds, densityGrid } from './pcd.js';

// Colours by height over the 2nd..98th percentile, so a few outliers (a
// crane, a bird) do not flatten the ramp.
function heightRange(positions) {
  const n = positions.length / 3;
  if (n === 0) return [0, 1];
  const step = Math.max(1, Math.floor(n / 4096));
  const zs = [];
  for (let i = 0; i < n; i += step) zs.push(positions[3 * i + 2]);
  zs.sort((a, b) => a - b);
  const lo = zs[Math.floor(zs.length * 0.02)];
  const hi = zs[Math.min(zs.length - 1, Math.floor(zs.length * 0.98))];
  return hi - lo < 0.1 ? [lo - 0.05, lo + 0.05] : [lo, hi];
}

// Cells per side of the density image: about one point per cell on a
// uniform tile (a histogram's bin matched to its sample count), a power of two
// from 32 to 256, drawn scaled up to the canvas with hard pixel edges.
export function densityResolution(pointCount) {
  const side = Math.sqrt(Math.max(1, pointCount)) * 1.2;
  return Math.min(256, Math.max(32, 2 ** Math.round(Math.log2(side))));
}

export function drawDensity(canvas, cloud, tileSize_m) {
  const cells = densityResolution(cloud.count);
  const grid = densityGrid(cloud.positions, 0, 0, tileSize_m, cells, cells);
  const image = new ImageData(cells, cells);
  // Log scale: a wall has 100x the points of the ground beside it.
  const logMax = Math.log1p(grid.max || 1);
  for (let i = 0; i < grid.counts.length; ++i) {
    const c = grid.counts[i];
    const o = 4 * i;
    const [r, g, b] = c === 0 ? [15, 23, 42] : heightRgb(0.15 + 0.85 * (Math.log1p(c) / logMax));
    image.data[o] = r;
    image.data[o + 1] = g;
    image.data[o + 2] = b;
    image.data[o + 3] = 255;
  }
  const scratch = document.createElement('canvas');
  scratch.width = cells;
  scratch.height = cells;
  scratch.getContext('2d').putImageData(image, 0, 0);
  const ctx = canvas.getContext('2d');
  ctx.imageSmoothingEnabled = false;
  ctx.drawImage(scratch, 0, 0, canvas.width, canvas.height);
  return grid;
}

export class PointView3d {
  constructor(container) {
    this.container = container;
    this.renderer = null;
    this.error = null;
    try {
      // preserveDrawingBuffer: the browser test and screenshots read the pixels back.
      this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    } catch (e) {
      this.error = e.message || String(e);
      return;
    }
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    this.renderer.setClearColor(0x0f172a, 1);
    container.appendChild(this.renderer.domElement);
    this.scene = new THREE.Scene();
    this.camera = new THREE.PerspectiveCamera(50, 1, 0.1, 2000);
    this.camera.up.set(0, 0, 1);  // map frame: z up
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.enableDamping = false;
    this.controls.addEventListener('change', () => this.render());
    this.points = null;
    new ResizeObserver(() => this.resize()).observe(container);
    this.resize();
  }

  get available() {
    return this.renderer !== null;
  }

  resize() {
    if (!this.renderer) return;
    const w = Math.max(1, this.container.clientWidth), h = Math.max(1, this.container.clientHeight);
    this.renderer.setSize(w, h, true);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.render();
  }

  show(cloud, tileSize_m) {
    if (!this.renderer) return;
    if (this.points) {
      this.scene.remove(this.points);
      this.points.geometry.dispose();
      this.points.material.dispose();
      this.points = null;
    }
    const n = cloud.count;
    const [zlo, zhi] = heightRange(cloud.positions);
    const colors = new Float32Array(n * 3);
    for (let i = 0; i < n; ++i) {
      // The ramp's darkest end would vanish on the dark background: start a quarter in.
      const [r, g, b] = heightRgb(0.25 + 0.75 * ((cloud.positions[3 * i + 2] - zlo) / (zhi - zlo)));
      colors[3 * i] = r / 255;
      colors[3 * i + 1] = g / 255;
      colors[3 * i + 2] = b / 255;
    }
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.BufferAttribute(cloud.positions, 3));
    geometry.setAttribute('color', new THREE.BufferAttribute(colors, 3));
    const material = new THREE.PointsMaterial({ size: 2.5, sizeAttenuation: false, vertexColors: true });
    this.points = new THREE.Points(geometry, material);
    this.scene.add(this.points);
    const b = bounds(cloud.positions) || { min: [0, 0, 0], max: [tileSize_m, tileSize_m, 1] };
    const centre = new THREE.Vector3((b.min[0] + b.max[0]) / 2, (b.min[1] + b.max[1]) / 2, (b.min[2] + b.max[2]) / 2);
    const radius = Math.max(tileSize_m / 2, 0.5 * Math.hypot(b.max[0] - b.min[0], b.max[1] - b.min[1], b.max[2] - b.min[2]));
    this.controls.target.copy(centre);
    this.camera.position.set(centre.x - radius * 0.9, centre.y - radius * 1.25, centre.z + radius * 0.9);
    this.camera.near = radius / 100;
    this.camera.far = radius * 20;
    this.camera.updateProjectionMatrix();
    this.controls.update();
    this.render();
  }

  render() {
    if (this.renderer) this.renderer.render(this.scene, this.camera);
  }
}

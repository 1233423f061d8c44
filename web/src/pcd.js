// A reader for the PCD files fleetmap serves (api/pcd_writer.cpp: PCD 0.7,
// DATA binary, float32 fields) and, for completeness, DATA ascii. It returns
// positions as a Float32Array (x y z interleaved) plus intensity when present.
// binary_compressed (LZF) is refused with a clear error: the server never sends it.

export class PcdError extends Error {}

const kDecoder = new TextDecoder('ascii');

function readScalar(view, at, type, size) {
  if (type === 'F') return size === 8 ? view.getFloat64(at, true) : view.getFloat32(at, true);
  if (type === 'U') return size === 1 ? view.getUint8(at) : size === 2 ? view.getUint16(at, true) : view.getUint32(at, true);
  return size === 1 ? view.getInt8(at) : size === 2 ? view.getInt16(at, true) : view.getInt32(at, true);
}

// `buffer`: an ArrayBuffer holding the whole file.
export function parsePcd(buffer) {
  const bytes = new Uint8Array(buffer);
  // The header is ASCII lines up to and including the DATA line.
  let headerEnd = -1;
  let lineStart = 0;
  const header = {};
  for (let i = 0; i < bytes.length && i < 65536; ++i) {
    if (bytes[i] !== 0x0a) continue;
    const line = kDecoder.decode(bytes.subarray(lineStart, i)).trim();
    lineStart = i + 1;
    if (line === '' || line.startsWith('#')) continue;
    const [key, ...values] = line.split(/\s+/);
    header[key.toUpperCase()] = values;
    if (key.toUpperCase() === 'DATA') {
      headerEnd = i + 1;
      break;
    }
  }
  if (headerEnd < 0) throw new PcdError('PCD header has no DATA line');
  const fields = header.FIELDS;
  const sizes = (header.SIZE || []).map(Number);
  const types = header.TYPE || [];
  const counts = (header.COUNT || fields.map(() => '1')).map(Number);
  const points = Number((header.POINTS || [])[0] ?? Number(header.WIDTH?.[0]) * Number(header.HEIGHT?.[0] ?? 1));
  if (!fields || sizes.length !== fields.length || types.length !== fields.length) {
    throw new PcdError('PCD header: FIELDS, SIZE and TYPE disagree');
  }
  if (!Number.isInteger(points) || points < 0) throw new PcdError('PCD header: bad POINTS');
  const data = header.DATA[0];
  const offsets = {};
  let stride = 0;
  fields.forEach((name, i) => {
    offsets[name] = { offset: stride, size: sizes[i], type: types[i], index: i };
    stride += sizes[i] * counts[i];
  });
  for (const axis of ['x', 'y', 'z']) {
    const f = offsets[axis];
    if (!f) throw new PcdError(`PCD has no '${axis}' field`);
    if (f.type !== 'F' || (f.size !== 4 && f.size !== 8)) throw new PcdError(`PCD field '${axis}' is not float`);
  }
  const positions = new Float32Array(points * 3);
  const intensityField = offsets.intensity;
  const intensity = intensityField ? new Float32Array(points) : null;

  if (data === 'binary') {
    if (bytes.length - headerEnd < points * stride) throw new PcdError('PCD binary data is truncated');
    const view = new DataView(bytes.buffer, bytes.byteOffset + headerEnd);
    const read = (f, base) => readScalar(view, base + f.offset, f.type, f.size);
    const fx = offsets.x, fy = offsets.y, fz = offsets.z;
    for (let p = 0; p < points; ++p) {
      const base = p * stride;
      positions[3 * p] = read(fx, base);
      positions[3 * p + 1] = read(fy, base);
      positions[3 * p + 2] = read(fz, base);
      if (intensity) intensity[p] = read(intensityField, base);
    }
  } else if (data === 'ascii') {
    const lines = kDecoder.decode(bytes.subarray(headerEnd)).split('\n');
    let p = 0;
    for (const line of lines) {
      if (p >= points) break;
      const t = line.trim();
      if (t === '') continue;
      const v = t.split(/\s+/).map(Number);
      positions[3 * p] = v[offsets.x.index];
      positions[3 * p + 1] = v[offsets.y.index];
      positions[3 * p + 2] = v[offsets.z.index];
      if (intensity) intensity[p] = v[intensityField.index];
      ++p;
    }
    if (p < points) throw new PcdError('PCD ascii data is truncated');
  } else {
    throw new PcdError(`PCD DATA '${data}' is not supported (binary or ascii only)`);
  }
  const viewpoint = (header.VIEWPOINT || []).map(Number);
  return { count: points, positions, intensity, viewpoint: viewpoint.length >= 3 ? viewpoint.slice(0, 3) : [0, 0, 0] };
}

// Axis-aligned bounds of interleaved xyz positions; null when empty.
export function bounds(positions) {
  if (positions.length < 3) return null;
  const min = [Infinity, Infinity, Infinity];
  const max = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < positions.length; i += 3) {
    for (let k = 0; k < 3; ++k) {
      const v = positions[i + k];
      if (v < min[k]) min[k] = v;
      if (v > max[k]) max[k] = v;
    }
  }
  return { min, max };
}

// Top-down density: points per cell of a width x height grid over [x0, x0+size) x [y0, y0+size).
// Row 0 is north (the top of an image).
export function densityGrid(positions, x0, y0, size_m, width, height) {
  const counts = new Uint32Array(width * height);
  let max = 0;
  for (let i = 0; i < positions.length; i += 3) {
    const cx = Math.floor(((positions[i] - x0) / size_m) * width);
    const cy = height - 1 - Math.floor(((positions[i + 1] - y0) / size_m) * height);
    if (cx < 0 || cy < 0 || cx >= width || cy >= height) continue;
    const c = ++counts[cy * width + cx];
    if (c > max) max = c;
  }
  return { counts, max, width, height };
}

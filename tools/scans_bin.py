#!/usr/bin/python3
"""Read a dataset's lidar sweeps (scans.bin + scans.idx, docs/dataset-format.md)
into numpy, placed in the map frame by the ground truth: for the tools that ask
what the robot saw of a region (tools/latency_tail_census.py --stages).

zstd through ctypes (libzstd.so.1), as the system python has no zstandard.
"""
import bisect
import csv
import ctypes
import json
import math
import os
import struct

import numpy as np

_zstd = ctypes.CDLL("libzstd.so.1")
_zstd.ZSTD_getFrameContentSize.restype = ctypes.c_ulonglong
_zstd.ZSTD_getFrameContentSize.argtypes = [ctypes.c_char_p, ctypes.c_size_t]
_zstd.ZSTD_decompress.restype = ctypes.c_size_t
_zstd.ZSTD_decompress.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_char_p, ctypes.c_size_t]


def _unzstd(blob, size):
    out = ctypes.create_string_buffer(size)
    n = _zstd.ZSTD_decompress(out, size, blob, len(blob))
    if n != size:
        raise IOError("zstd: %d of %d bytes" % (n, size))
    return out.raw


class Scans:
    """Index of one dataset's sweeps; points(i) decodes sweep i in the lidar frame."""

    def __init__(self, dataset):
        self.dataset = dataset
        with open(os.path.join(dataset, "scans.idx"), "rb") as f:
            magic, _, _, count = struct.unpack("<8sIIQ", f.read(24))
            assert magic == b"FMSCIDX1", magic
            raw = f.read(24 * count)
        self.offset, self.nbytes, self.count, self.stamp = [], [], [], []
        for k in range(count):
            o, b, c, s = struct.unpack_from("<QIId", raw, 24 * k)
            self.offset.append(o)
            self.nbytes.append(b)
            self.count.append(c)
            self.stamp.append(s)
        self.f = open(os.path.join(dataset, "scans.bin"), "rb")
        head = self.f.read(32)
        magic, _, self.rings, self.range_step, self.el_step = struct.unpack("<8sIIdd", head)
        assert magic == b"FMSCANS1", magic
        self.elev = np.radians(np.array(struct.unpack("<%dd" % self.rings, self.f.read(8 * self.rings))))
        with open(os.path.join(dataset, "metadata.json")) as f:
            t = json.load(f)["extrinsics"]["lidar_to_base"]["translation_m"]
        self.lidar_in_base = np.array(t)  # rotation is identity in the simulator's rig
        self.truth_t, self.truth = [], []
        with open(os.path.join(dataset, "ground_truth.csv")) as f:
            r = csv.reader(f)
            next(r)
            for row in r:
                self.truth_t.append(float(row[0]))
                self.truth.append([float(v) for v in row[1:8]])

    def __len__(self):
        return len(self.stamp)

    def points(self, i):
        """Sweep i: (N, 3) lidar-frame points."""
        self.f.seek(self.offset[i])
        rec = self.f.read(self.nbytes[i])
        _, _, _, n, R, flags, _, _, payload = struct.unpack_from("<4sIdIHHffI", rec, 0)
        per_ring = np.frombuffer(rec, dtype="<u4", count=R, offset=40)
        blob = rec[40 + 4 * R:40 + 4 * R + payload]
        if flags & 1:
            blob = _unzstd(blob, 8 * n)
        p = np.frombuffer(blob, dtype="<u8", count=n)
        r = (p & 0xFFFF).astype(np.float64) * self.range_step
        az = ((p >> 16) & 0xFFFF).astype(np.float64) * (2 * math.pi / 65536.0)
        res = ((p >> 32) & 0xFF).astype(np.int64)
        res = np.where(res > 127, res - 256, res).astype(np.float64)
        ring = np.repeat(np.arange(R), per_ring)
        el = self.elev[ring] + np.radians(res * self.el_step)
        ce = np.cos(el)
        return np.stack([r * ce * np.cos(az), r * ce * np.sin(az), r * np.sin(el)], axis=1)

    def pose(self, t):
        """Ground-truth base pose at t: (position (3,), rotation (3, 3)); position linear, orientation nearest."""
        k = min(max(bisect.bisect_left(self.truth_t, t), 0), len(self.truth_t) - 1)
        x, y, z, qx, qy, qz, qw = self.truth[k]
        pos = np.array([x, y, z])
        if k > 0:
            a, b = self.truth_t[k - 1], self.truth_t[k]
            w = min(max((t - a) / (b - a), 0.0), 1.0) if b > a else 1.0
            pos = np.array(self.truth[k - 1][:3]) + w * (pos - np.array(self.truth[k - 1][:3]))
        n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
        rot = np.array([[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
                        [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
                        [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)]])
        return pos, rot

    def map_points(self, i):
        """Sweep i in the map frame at the ground truth of its mid time (as eval-detection places it),
        and the sensor's position."""
        pos, rot = self.pose(self.stamp[i] + 0.05)
        sensor = pos + rot @ self.lidar_in_base
        return self.points(i) @ rot.T + sensor, sensor

#!/usr/bin/env python3
"""Writes the fuzz seed corpora (tests/fuzz/corpus/NAME/) from small slices of
the real files in ../shared/data, each under 64 KB, with a SOURCE file saying
where every seed came from. Run from the repository root:
    python3 tests/fuzz/make_seeds.py ../shared/data
"""
import os
import struct
import sys

data = sys.argv[1] if len(sys.argv) > 1 else "../shared/data"
out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus")


def write(name, file, payload, source):
    d = os.path.join(out, name)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, file), "wb") as f:
        f.write(payload)
    assert len(payload) < 64 * 1024, (file, len(payload))
    with open(os.path.join(d, "SOURCE"), "a") as f:
        f.write(f"{file}: {source}\n")


def pcd_header(fields, sizes, types, n, data_kind):
    return (f"# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS {' '.join(fields)}\n"
            f"SIZE {' '.join(map(str, sizes))}\nTYPE {' '.join(types)}\nCOUNT {' '.join('1' for _ in fields)}\n"
            f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data_kind}\n").encode()


def pcd_data(path):
    raw = open(path, "rb").read()
    end = raw.index(b"\nDATA ")
    end = raw.index(b"\n", end + 1) + 1
    return raw[:end], raw[end:]


def lzf_decompress(src, size):
    out = bytearray()
    i = 0
    while i < len(src) and len(out) < size:
        ctrl = src[i]
        i += 1
        if ctrl < 32:
            out += src[i:i + ctrl + 1]
            i += ctrl + 1
        else:
            length = ctrl >> 5
            if length == 7:
                length += src[i]
                i += 1
            ref = len(out) - ((ctrl & 0x1F) << 8) - src[i] - 1
            i += 1
            for _ in range(length + 2):
                out.append(out[ref])
                ref += 1
    return bytes(out)


def lzf_literal(src):
    """LZF with literal runs only: valid input for any LZF decoder."""
    out = bytearray()
    for i in range(0, len(src), 32):
        chunk = src[i:i + 32]
        out.append(len(chunk) - 1)
        out += chunk
    return bytes(out)


for name in ("pcd_reader", "ply_reader", "kitti_reader", "dataset_reader"):
    d = os.path.join(out, name)
    if os.path.isdir(d):
        for f in os.listdir(d):
            os.remove(os.path.join(d, f))

# --- PCD: hdl_map/map2.pcd (binary x y z intensity), room_scan1.pcd (binary_compressed x y z).
_, hdl = pcd_data(os.path.join(data, "hdl_map/map2.pcd"))
n = 2000
write("pcd_reader", "hdl_map_binary_2000.pcd",
      pcd_header(["x", "y", "z", "intensity"], [4] * 4, ["F"] * 4, n, "binary") + hdl[:16 * n],
      "hdl_map/map2.pcd (koide3/hdl_localization, BSD-2), its first 2000 points, header rewritten")
rows = [struct.unpack_from("<4f", hdl, 16 * i) for i in range(300)]
ascii_rows = "".join(f"{x:.4f} {y:.4f} {z:.4f} {v:.0f}\n" for x, y, z, v in rows).encode()
write("pcd_reader", "hdl_map_ascii_300.pcd",
      pcd_header(["x", "y", "z", "intensity"], [4] * 4, ["F"] * 4, 300, "ascii") + ascii_rows,
      "hdl_map/map2.pcd, its first 300 points written as ascii PCD")
_, room = pcd_data(os.path.join(data, "pcl_ndt_tutorial/room_scan1.pcd"))
compressed, uncompressed = struct.unpack_from("<II", room, 0)
payload = lzf_decompress(room[8:8 + compressed], uncompressed)
total = uncompressed // 12
n = 1200
columns = b"".join(payload[c * 4 * total:c * 4 * total + 4 * n] for c in range(3))
packed = lzf_literal(columns)
write("pcd_reader", "room_scan1_compressed_1200.pcd",
      pcd_header(["x", "y", "z"], [4] * 3, ["F"] * 3, n, "binary_compressed") +
      struct.pack("<II", len(packed), len(columns)) + packed,
      "pcl_ndt_tutorial/room_scan1.pcd (PointCloudLibrary/data, BSD-3), first 1200 points re-packed as "
      "binary_compressed (literal LZF runs)")

# --- PLY: the same hdl_map points as binary and ascii PLY.
pts = [struct.unpack_from("<4f", hdl, 16 * i) for i in range(1000)]
head = (b"ply\nformat binary_little_endian 1.0\ncomment slice of hdl_map/map2.pcd\nelement vertex 1000\n"
        b"property float x\nproperty float y\nproperty float z\nproperty float intensity\nend_header\n")
write("ply_reader", "hdl_map_binary_1000.ply", head + hdl[:16 * 1000],
      "hdl_map/map2.pcd, its first 1000 points as binary little-endian PLY")
head = (b"ply\nformat ascii 1.0\nelement vertex 200\nproperty float x\nproperty float y\nproperty float z\n"
        b"property float intensity\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n")
body = "".join(f"{x:.4f} {y:.4f} {z:.4f} {v:.0f}\n" for x, y, z, v in pts[:200]) + "3 0 1 2\n"
write("ply_reader", "hdl_map_ascii_200.ply", head + body.encode(),
      "hdl_map/map2.pcd, its first 200 points as ascii PLY with one face")

# --- KITTI: slices of two real HDL-64E scans.
scan0 = open(os.path.join(data, "kitti_format_scans/000000.bin"), "rb").read()
scan1 = open(os.path.join(data, "kitti_format_scans/000001.bin"), "rb").read()
write("kitti_reader", "000000_first_2000.bin", scan0[:16 * 2000],
      "kitti_format_scans/000000.bin (url-kaist/patchwork-plusplus, BSD-2), its first 2000 points")
mid = 16 * (len(scan1) // 32)
write("kitti_reader", "000001_middle_500.bin", scan1[mid:mid + 16 * 500],
      "kitti_format_scans/000001.bin, 500 points from its middle")

# --- Dataset reader: the first byte picks the file the rest replaces
# (tests/fuzz/dataset_reader_fuzz.cpp). ../shared/data holds no fleetmap
# dataset: these are written in the format of docs/dataset-format.md, the
# IMU/GNSS values taken along the hdl_map points' x/y.
imu = "stamp_s,gyro_x_radps,gyro_y_radps,gyro_z_radps,acc_x_mps2,acc_y_mps2,acc_z_mps2\n"
imu += "".join(f"{0.01 * k:.6f},0.001,-0.002,{0.01 * pts[k][0]:.6f},0.1,0,9.81\n" for k in range(40))
write("dataset_reader", "imu.csv", b"\x01" + imu.encode(), "imu.csv in the dataset format, gyro z from hdl_map x")
gnss = "stamp_s,lat_deg,lon_deg,alt_m,heading_rad,heading_valid,position_std_m,heading_std_rad\n"
gnss += "".join(f"{0.2 * k:.6f},{39.79 + 1e-6 * pts[k][0]:.10f},{116.5 + 1e-6 * pts[k][1]:.10f},30.5,0.3,1,0.25,0.015\n"
                for k in range(3))
write("dataset_reader", "gnss.csv", b"\x02" + gnss.encode(), "gnss.csv in the dataset format, offsets from hdl_map x/y")
meta = open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "dataset_metadata_seed.json"), "rb").read()
write("dataset_reader", "metadata.json", b"\x00" + meta, "metadata.json as the dataset writer writes it")

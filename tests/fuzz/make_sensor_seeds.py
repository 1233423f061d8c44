#!/usr/bin/env python3
"""Writes the seed corpora of the sensor decoders' fuzz targets
(tests/fuzz/corpus/velodyne_packet, corpus/nmea): synthesised packets and
sentences in the layouts of sensors/velodyne_packet.hpp and sensors/nmea.hpp,
with a SOURCE file per corpus. Run from the repository root:
    python3 tests/fuzz/make_sensor_seeds.py
"""
import math
import os
import struct
from functools import reduce

out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus")


def write(corpus, name, payload, source):
    d = os.path.join(out, corpus)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(payload)
    with open(os.path.join(d, "SOURCE"), "a") as f:
        f.write(f"{name}: {source}\n")


def data_packet(azimuth0, step, mode, product, timestamp, seed):
    blocks = b""
    for b in range(12):
        az = (azimuth0 + step * b) % 36000
        block = b"\xff\xee" + struct.pack("<H", az)
        for c in range(32):
            distance = 0 if (seed + b * 32 + c) % 11 == 0 else 500 + (seed * 7 + b * 31 + c * 13) % 20000
            block += struct.pack("<HB", distance, (c * 8 + b) % 256)
        blocks += block
    return blocks + struct.pack("<IBB", timestamp, mode, product)


def nmea(body):
    return f"${body}*{reduce(lambda a, ch: a ^ ord(ch), body, 0):02X}\r\n"


def position_packet(timestamp, sentence):
    p = bytearray(512)
    p[198:202] = struct.pack("<I", timestamp)
    p[202] = 2
    s = sentence.encode()
    p[206:206 + len(s)] = s
    return bytes(p)


for d in ("velodyne_packet", "nmea"):
    path = os.path.join(out, d, "SOURCE")
    if os.path.exists(path):
        os.remove(path)

rmc = nmea("GPRMC,221320.30,A,4807.0380000,N,01131.0000000,E,0.000,0.00,141123,,,A")
write("velodyne_packet", "vlp16_strongest.bin", data_packet(35980, 40, 0x37, 0x22, 1234567, 1),
      "synthesised VLP-16 strongest-return data packet crossing azimuth 0")
write("velodyne_packet", "vlp32c_dual.bin", data_packet(100, 20, 0x39, 0x28, 3599990000, 2),
      "synthesised VLP-32C dual-return data packet near the end of the hour")
write("velodyne_packet", "hdl32e_three.bin",
      b"".join(data_packet(17000 + 216 * k, 18, 0x37, 0x21, 500000 + 553 * k, 3 + k) for k in range(3)),
      "three consecutive synthesised HDL-32E data packets")
write("velodyne_packet", "position_rmc.bin", position_packet(1234000, rmc),
      "synthesised position packet with a $GPRMC, PPS locked")

write("nmea", "rmc.txt", rmc.encode(), "synthesised $GPRMC")
write("nmea", "gga.txt", nmea("GNGGA,092750.000,5321.6802,N,00630.3372,W,4,12,0.8,54.7,M,55.2,M,1.0,0000").encode(),
      "synthesised $GNGGA with RTK fix")
write("nmea", "hdt_ths.txt", (nmea("HEHDT,274.07,T") + nmea("INTHS,12.5,A")).encode(), "synthesised heading sentences")
write("nmea", "stream.txt",
      ("noise\x01" + rmc + "$GPHDT,11.0,T*00\r\n" + nmea("GPGSV,3,1,11,03,03,111,00") +
       nmea("GPRMC,235959.99,V,,,,,,,010100,,")).encode(),
      "a stream: garbage, a good RMC, a bad checksum, an unsupported and a void RMC")

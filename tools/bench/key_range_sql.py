#!/usr/bin/env python3
"""The two SQL forms of a key-range query on tile_heads (docs/scale.md):
a range scan on ix with iy filtered (before), and one seek per column
(after, storage/internal/key_range_query.hpp), timed on random 7 x 7 windows.

  key_range_sql.py STORE.db MAP_ID LO HI          # windows within ix, iy in [LO, HI]
  key_range_sql.py --synthetic N OUT.db FROM.db   # OUT: N x N heads copying FROM's first version row
"""
import random
import sqlite3
import statistics
import sys
import time

COLS = "v.ix, v.iy, v.version, v.author, v.message, v.content_hash"
JOIN_ON = "v.map_id = h.map_id AND v.ix = h.ix AND v.iy = h.iy AND v.version = h.version"
SCAN = (f"SELECT {COLS} FROM tile_heads h JOIN tile_versions v ON {JOIN_ON} WHERE h.map_id = ?1 "
        "AND h.ix BETWEEN ?2 AND ?3 AND h.iy BETWEEN ?4 AND ?5 ORDER BY h.ix, h.iy")
SEEK = ("WITH RECURSIVE cols(ix) AS (SELECT ?2 UNION ALL SELECT ix + 1 FROM cols WHERE ix < ?3) "
        f"SELECT {COLS} FROM cols CROSS JOIN tile_heads h CROSS JOIN tile_versions v ON {JOIN_ON} "
        "WHERE h.map_id = ?1 AND h.ix = cols.ix AND h.iy BETWEEN ?4 AND ?5 ORDER BY h.ix, h.iy")


def synthetic(n, out, source):
    src = sqlite3.connect(source)
    schema = [r[0] for r in src.execute(
        "SELECT sql FROM sqlite_master WHERE type = 'table' AND name IN ('tile_versions', 'tile_heads')")]
    db = sqlite3.connect(out)
    db.execute("PRAGMA journal_mode = OFF")
    db.execute("PRAGMA synchronous = OFF")
    for sql in sorted(schema, key=lambda s: "tile_heads" in s):
        db.execute(sql)
    cols = [r[1] for r in db.execute("PRAGMA table_info(tile_versions)")]
    sample = dict(zip(cols, src.execute("SELECT * FROM tile_versions LIMIT 1").fetchone()))

    def versions():
        for ix in range(n):
            for iy in range(n):
                row = dict(sample, map_id=1, ix=ix, iy=iy, version=1)
                yield tuple(row[c] for c in cols)

    db.executemany(f"INSERT INTO tile_versions VALUES ({','.join('?' * len(cols))})", versions())
    db.executemany("INSERT INTO tile_heads (map_id, ix, iy, version) VALUES (?, ?, ?, 1)",
                   ((1, ix, iy) for ix in range(n) for iy in range(n)))
    db.commit()


def compare(path, map_id, lo, hi, queries=2000):
    db = sqlite3.connect(path)
    random.seed(1)
    times = {"scan (before)": [], "seek per column (after)": []}
    for _ in range(queries):
        x, y = random.randint(lo, hi - 6), random.randint(lo, hi - 6)
        for name, sql in (("scan (before)", SCAN), ("seek per column (after)", SEEK)):
            t0 = time.perf_counter()
            rows = db.execute(sql, (map_id, x, x + 6, y, y + 6)).fetchall()
            times[name].append((time.perf_counter() - t0) * 1e3)
            assert len(rows) == 49, (name, len(rows))
    for name, v in times.items():
        v.sort()
        print(f"{name:26s} median {statistics.median(v):.3f} ms  p99 {v[int(0.99 * len(v))]:.3f} ms")


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "--synthetic":
        synthetic(int(sys.argv[2]), sys.argv[3], sys.argv[4])
    elif len(sys.argv) == 5:
        compare(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]))
    else:
        sys.exit(__doc__)

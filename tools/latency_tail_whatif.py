#!/usr/bin/env python3
"""What each mechanism of the latency tail costs the run p90s (issue 16).

Reads the CSVs of `tools/latency_tail_census.py --stages --csv` (one or more
runs), lists the tiles at or above --min-latency, groups them by what holds
them (the largest stage; for the test stage the damage kind, the tile's part
of the damage and the cue that condemned) and, per group, recomputes every
run's p90 as if the group's tiles had been flagged 1 s (--after) after their
first window on the damage (sighting + sighting stage + --after): the p90 a
mechanism that removed that wait would buy. p90 = nearest rank, as
eval-detection's latency_stats.

    tools/latency_tail_whatif.py DIR/*.csv [--min-latency 10] [--after 1]
"""
import argparse
import csv
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from eval_map_health_table import fmt as table_fmt  # noqa: E402

NUM = ("overlap_m2", "lat_s", "sight_s", "test_s", "fusion_s", "range_dmg_m", "range_cond_m", "range_win_m")


def p90(v):
    """Nearest-rank p90 (validity_detection_scoring.cpp latency_stats)."""
    v = sorted(v)
    if not v:
        return None
    return v[min(len(v), max(int(math.ceil(0.9 * len(v))), 1)) - 1]


def holder(r):
    """The stage that holds a tile, and for the test stage what kind of wait it is."""
    st = {"sighting": r["sight_s"] or 0.0, "test": r["test_s"] or 0.0, "fusion": r["fusion_s"] or 0.0}
    stage = max(st, key=st.get)
    if stage != "test":
        return stage
    ov = r["overlap_m2"]
    part = "< 100 m2" if ov < 100 else "100-200 m2" if ov < 200 else ">= 200 m2"
    return f"test: {r['kind']} {part}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("csvs", nargs="+")
    ap.add_argument("--min-latency", type=float, default=10.0)
    ap.add_argument("--after", type=float, default=1.0, help="s after the first window on the damage")
    ap.add_argument("--coarse", action="store_true", help="group the test stage's tiles by damage kind only")
    a = ap.parse_args()
    rows = []
    for p in a.csvs:
        with open(p) as f:
            for r in csv.DictReader(f):
                for k in NUM:
                    r[k] = None if r[k] == "" else float(r[k])
                rows.append(r)
    runs = {}
    for r in rows:
        runs.setdefault(r["run"], []).append(r)
    flagged = lambda rs: [r for r in rs if r["lat_s"] is not None]  # noqa: E731
    tail = sorted((r for r in rows if r["lat_s"] is not None and r["lat_s"] >= a.min_latency),
                  key=lambda r: (r["run"], -r["lat_s"]))
    fmt = lambda v: table_fmt(v, 1)  # noqa: E731
    print(f"| run | tile | kind | overlap m2 | latency s | sighting / test / fusion s | range at sighting / at "
          f"condemnation m | holds it | cue |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in tail:
        print(f"| {r['run']} | {r['tile']} | {r['kind']} | {fmt(r['overlap_m2'])} | {fmt(r['lat_s'])} | "
              f"{fmt(r['sight_s'])} / {fmt(r['test_s'])} / {fmt(r['fusion_s'])} | {fmt(r['range_dmg_m'])} / "
              f"{fmt(r['range_cond_m'])} | {holder(r)} | {r['cue']} |")
    groups = {}
    for r in tail:
        groups.setdefault(holder(r), set()).add((r["run"], r["tile"]))
    order = sorted(groups, key=lambda g: -len(groups[g]))

    def whatif(fix):
        out = {}
        for run, rs in runs.items():
            v = []
            for r in flagged(rs):
                lat = r["lat_s"]
                if (run, r["tile"]) in fix and r["sight_s"] is not None:
                    lat = min(lat, r["sight_s"] + a.after)
                v.append(lat)
            out[run] = p90(v)
        return out

    if a.coarse:  # one group per kind of wait: the stage, and for the test stage the damage kind
        groups = {}
        for r in tail:
            g = holder(r)
            groups.setdefault(f"test: {r['kind']}" if g.startswith("test:") else g, set()).add((r["run"], r["tile"]))
        order = sorted(groups, key=lambda g: -len(groups[g]))
    base = whatif(set())
    cols = [(g, whatif(groups[g])) for g in order] + [("all tail tiles", whatif(set().union(*groups.values())))]
    print(f"\nrun p90 (s) now, and if each group's tiles were flagged {a.after:g} s after their first window on the "
          f"damage (tail: latency >= {a.min_latency:g} s)\n")
    print("| run | p90 now | " + " | ".join(f"{g} ({len(groups[g]) if g in groups else len(tail)})" for g, _ in cols)
          + " |")
    print("|---|---|" + "---|" * len(cols))
    for run in sorted(runs):
        print(f"| {run} | {fmt(base[run])} | " + " | ".join(fmt(w[run]) for _, w in cols) + " |")
    vals = [b for b in base.values() if b is not None]
    med = lambda v: sorted(v)[len(v) // 2] if len(v) % 2 else sum(sorted(v)[len(v) // 2 - 1:len(v) // 2 + 1]) / 2  # noqa
    print(f"| median of runs | {fmt(med(vals))} | " + " | ".join(
        fmt(med([x for x in w.values() if x is not None])) for _, w in cols) + " |")
    print(f"| max of runs | {fmt(max(vals))} | " + " | ".join(
        fmt(max(x for x in w.values() if x is not None)) for _, w in cols) + " |")


if __name__ == "__main__":
    main()

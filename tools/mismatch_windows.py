#!/usr/bin/env python3
"""How the mismatch detector's symptoms spread over intact tiles' windows.

Reads the JSON lines of `fleetmap localize --detect-mismatch --mismatch-log
LOG.jsonl` (with `--ok-report-interval 0` every judged window is there, ok
ones too) and prints, over the windows of tiles that are not truly broken,
the p99, p99.9 and max of each symptom the detector thresholds
(localizer/tile_mismatch_monitor.hpp), and the highest sequential evidence
any such tile reached (it is condemned at 2). Give each log with the
`detection.json` that `fleetmap eval-detection --out DIR` wrote for the same
run, as LOG.jsonl,DIR/detection.json: its truly broken and borderline tiles
are left out. A log without one counts every tile (an intact map).

    tools/mismatch_windows.py s1.jsonl c1.jsonl,det_c1/detection.json
"""
import argparse
import json
import math
import sys

# Symptoms judged as shares need the window's points (TileMismatchSettings::min_points).
MIN_POINTS = 40


def share(d, field):
    return d[field] / d["points"] if d["points"] >= MIN_POINTS else None


SYMPTOMS = [
    ("blob cells", lambda d: d.get("blob_cells")),
    ("blob share", lambda d: share(d, "blob_points")),
    ("static clusters", lambda d: d.get("static_clusters")),
    ("static unsupported", lambda d: d["static_unsupported"]),
    ("static unsupported share", lambda d: share(d, "static_unsupported")),
    ("unexplained share", lambda d: share(d, "static_unexplained")),
    ("violation share", lambda d: d["violating_rays"] / d["rays"] if d["rays"] >= 15 else None),
]


def nearest_rank(sorted_values, q):
    return sorted_values[max(0, math.ceil(q * len(sorted_values)) - 1)]


def excluded_tiles(detection_path):
    with open(detection_path) as f:
        detection = json.load(f)
    return {tuple(t["key"]) for kind in ("true", "borderline") for t in detection.get(kind, [])}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("logs", nargs="+", metavar="LOG.jsonl[,detection.json]")
    args = parser.parse_args()

    values = {name: [] for name, _ in SYMPTOMS}
    worst = {}
    highest_evidence = {}  # (log, tile) -> (sequential evidence, stamp)
    windows = 0
    for arg in args.logs:
        log, _, detection = arg.partition(",")
        skip = excluded_tiles(detection) if detection else set()
        with open(log) as f:
            for line in f:
                r = json.loads(line)
                tile = (r["ix"], r["iy"])
                if tile in skip:
                    continue
                d = r["detail"]
                windows += 1
                for name, measure in SYMPTOMS:
                    v = measure(d)
                    if v is None:
                        continue
                    values[name].append(v)
                    if name not in worst or v > worst[name][0]:
                        worst[name] = (v, log, tile, d["stamp_s"])
                key = (log, tile)
                if d["sequential_evidence"] > highest_evidence.get(key, (-1.0,))[0]:
                    highest_evidence[key] = (d["sequential_evidence"], d["stamp_s"])
    if windows == 0:
        sys.exit("no windows of intact tiles in the logs")

    print(f"{windows} windows of intact tiles in {len(args.logs)} logs")
    print(f"{'symptom':26} {'windows':>8} {'p99':>8} {'p99.9':>8} {'max':>8}  where")
    for name, _ in SYMPTOMS:
        v = sorted(values[name])
        if not v:
            print(f"{name:26} {0:8d}  (not in these logs)")
            continue
        top, log, tile, stamp = worst[name]
        print(f"{name:26} {len(v):8d} {nearest_rank(v, 0.99):8.3f} {nearest_rank(v, 0.999):8.3f} {top:8.3f}  "
              f"{log} tile {tile[0]},{tile[1]} at {stamp:.1f} s")
    print("highest sequential evidence of an intact tile (condemned at 2):")
    for (log, tile), (evidence, stamp) in sorted(highest_evidence.items(), key=lambda kv: -kv[1][0])[:5]:
        print(f"  {evidence:5.2f}  {log} tile {tile[0]},{tile[1]} at {stamp:.1f} s")


if __name__ == "__main__":
    main()

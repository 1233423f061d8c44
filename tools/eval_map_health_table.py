#!/usr/bin/env python3
"""One row per map-health run of tools/eval_map_health.sh, and the spread per group.

Usage: eval_map_health_table.py NAME=RUN_DIR [NAME=RUN_DIR ...]

A run directory holds detection.json (fleetmap eval-detection --json),
localize.json and eval.json. False flags are flagged tiles that the
simulator's truth calls intact (not broken, not borderline); per km of the
route driven. Latency is from the first return on the damage (issue 6's
decision). Runs are grouped by the name before its last '-' (style and
scenario, e.g. 'suburban-intact-s2' is in 'suburban-intact').
"""
import json
import os
import statistics
import sys


def load(path):
    with open(path) as f:
        return json.load(f)


def row(name, run):
    det = load(os.path.join(run, "detection.json"))
    loc = load(os.path.join(run, "localize.json"))
    ev = {}
    try:
        ev = load(os.path.join(run, "eval.json"))["trajectories"][0]
    except (OSError, ValueError, KeyError, IndexError):
        pass
    km = (ev.get("path_length_m") or 0.0) / 1000.0
    truly = det.get("true_tiles")
    lat = det.get("latency", {}).get("damage_seen", {})
    return {
        "name": name,
        "km": km,
        "broken": len(truly) if isinstance(truly, list) else truly,
        "detected": det.get("detected"),
        "false_flags": det.get("false_flags"),
        "false_per_km": (det.get("false_flags", 0) / km) if km > 0 else float("nan"),
        "recall": det.get("recall"),
        "precision": det.get("precision"),
        "lat_median_s": lat.get("median_s"),
        "lat_p90_s": lat.get("p90_s"),
        "ate_m": ev.get("ate_rmse_m"),
        "max_m": ev.get("max_error_m"),
        "ms_per_scan": loc.get("mean_processing_ms"),
    }


def fmt(v, digits=2):
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def main(argv):
    rows = []
    for arg in argv:
        name, _, run = arg.partition("=")
        rows.append(row(name, run))
    cols = ["name", "km", "broken", "detected", "false_flags", "false_per_km", "recall", "precision",
            "lat_median_s", "lat_p90_s", "ate_m", "max_m", "ms_per_scan"]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        print("| " + " | ".join(fmt(r[c], 3 if c in ("ate_m", "max_m") else 2) for c in cols) + " |")
    groups = {}
    for r in rows:
        groups.setdefault(r["name"].rsplit("-", 1)[0], []).append(r)
    print()
    print("| group | runs | false flags per km (median, min-max) | recall (min) | precision (min) | latency median (median) | latency p90 (max) |")
    print("|---|---|---|---|---|---|---|")
    for g, rs in groups.items():
        def vals(key):
            return [r[key] for r in rs if isinstance(r[key], (int, float))]
        fpk = vals("false_per_km")
        print(f"| {g} | {len(rs)} | "
              f"{fmt(statistics.median(fpk)) if fpk else '-'} ({fmt(min(fpk)) if fpk else '-'}-{fmt(max(fpk)) if fpk else '-'}) | "
              f"{fmt(min(vals('recall'))) if vals('recall') else '-'} | "
              f"{fmt(min(vals('precision'))) if vals('precision') else '-'} | "
              f"{fmt(statistics.median(vals('lat_median_s'))) if vals('lat_median_s') else '-'} | "
              f"{fmt(max(vals('lat_p90_s'))) if vals('lat_p90_s') else '-'} |")


if __name__ == "__main__":
    main(sys.argv[1:])

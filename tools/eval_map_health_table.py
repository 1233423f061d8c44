#!/usr/bin/env python3
"""One row per map-health run of tools/eval_map_health.sh, and the spread per group.

Usage: eval_map_health_table.py [--cues] NAME=RUN_DIR [NAME=RUN_DIR ...]

--cues: instead of the table, the strongest cue behind each false flag.

A run directory holds detection.json (fleetmap eval-detection --json),
localize.json and eval.json. False flags are flagged tiles that the
simulator's truth calls intact (not broken, not borderline); per km of the
route driven. Latency is from the first return on the damage (issue 6's
decision). A repair acts on the flags of the moment, so the flags' history
is scored too: transient = intact tiles flagged for a while and unflagged by
the end (transient_max_s the longest while), withdrawn = truly broken tiles
whose first flag was withdrawn later, and lat_stay_* the latency of the
flag that stays (columns '-' for detection.json written before session 21). Runs are grouped by the name before its last '-' (style and
scenario, e.g. 'suburban-intact-s2' is in 'suburban-intact').
"""
import json
import os
import statistics
import sys


def load(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return {}


def row(name, run):
    det = load(os.path.join(run, "detection.json"))
    loc = load(os.path.join(run, "localize.json"))
    trajectories = load(os.path.join(run, "eval.json")).get("trajectories") or [{}]
    ev = trajectories[0]
    km = (ev.get("path_length_m") or 0.0) / 1000.0
    truly = det.get("true_tiles")
    lat = det.get("latency", {}).get("damage_seen", {})
    stay = det.get("latency", {}).get("damage_seen_stays", {})
    return {
        "name": name,
        "km": km,
        "broken": len(truly) if isinstance(truly, list) else truly,
        "detected": det.get("detected"),
        "false_flags": det.get("false_flags"),
        "false_per_km": (det.get("false_flags", 0) / km) if km > 0 else float("nan"),
        "recall": det.get("recall"),
        "precision": det.get("precision") if det.get("true_tiles") else None,  # no broken tile: undefined
        "lat_median_s": lat.get("median_s"),
        "lat_p90_s": lat.get("p90_s"),
        "transient": det.get("transient_false_flags"),
        "transient_max_s": det.get("transient_false_max_s"),
        "withdrawn": det.get("withdrawn_first_flags"),
        "lat_stay_median_s": stay.get("median_s"),
        "lat_stay_p90_s": stay.get("p90_s"),
        "ate_m": ev.get("ate_rmse_m"),
        "max_m": ev.get("max_error_m"),
        "ms_per_scan": loc.get("mean_processing_ms"),
    }


# The broken level of each cue (TileMismatchSettings defaults), to name the
# strongest one of a window.
CUE_LEVELS = {"unexplained": 0.25, "new structure": 90, "clusters": 12, "violations": 0.25,
              "blurred cells": 16, "blurred share": 0.3}


def strongest_cue(d):
    points = max(d.get("points", 0), 1)
    values = {"unexplained": d.get("static_unexplained", 0) / points,
              "new structure": d.get("static_unsupported", 0),
              "clusters": d.get("static_clusters", 0),
              "violations": d.get("violating_rays", 0) / max(d.get("rays", 0), 1),
              "blurred cells": d.get("blob_cells", 0),
              "blurred share": d.get("blurred_points", 0) / points}
    return max(values, key=lambda k: values[k] / CUE_LEVELS[k])


def false_flag_cues(run):
    """Per falsely flagged tile, the strongest cue of its strongest non-ok window (reports in map.db)."""
    import collections
    import sqlite3
    det = load(os.path.join(run, "detection.json"))
    counts = collections.Counter()
    db = sqlite3.connect(os.path.join(run, "map.db"))
    for key in det.get("false", []):
        rows = [json.loads(r[0]) for r in
                db.execute("SELECT detail_json FROM mismatch_reports WHERE ix = ? AND iy = ?", key)]
        bad = [d for d in rows if d.get("evidence") != "ok"]
        counts[strongest_cue(max(bad, key=lambda d: d.get("strength", 0))) if bad else "none"] += 1
    return dict(counts)


def fmt(v, digits=2):
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def main(argv):
    cues = "--cues" in argv
    argv = [a for a in argv if a != "--cues"]
    if cues:
        for arg in argv:
            name, _, run = arg.partition("=")
            print(f"{name}: {false_flag_cues(run)}")
        return
    rows = []
    for arg in argv:
        name, _, run = arg.partition("=")
        rows.append(row(name, run))
    cols = ["name", "km", "broken", "detected", "false_flags", "false_per_km", "recall", "precision",
            "lat_median_s", "lat_p90_s", "transient", "transient_max_s", "withdrawn", "lat_stay_median_s",
            "lat_stay_p90_s", "ate_m", "max_m", "ms_per_scan"]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        print("| " + " | ".join(fmt(r[c], 3 if c in ("ate_m", "max_m") else 2) for c in cols) + " |")
    groups = {}
    for r in rows:
        groups.setdefault(r["name"].rsplit("-", 1)[0], []).append(r)
    print()
    print("| group | runs | false flags per km (median, min-max) | recall (min) | precision (min) | "
          "latency median (median) | latency p90 (max) | transient false flags (sum) | "
          "withdrawn first flags (sum) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for g, rs in groups.items():
        def vals(key):
            return [r[key] for r in rs if isinstance(r[key], (int, float))]
        fpk = vals("false_per_km")
        print(f"| {g} | {len(rs)} | "
              f"{fmt(statistics.median(fpk)) if fpk else '-'} ({fmt(min(fpk)) if fpk else '-'}-{fmt(max(fpk)) if fpk else '-'}) | "
              f"{fmt(min(vals('recall'))) if vals('recall') else '-'} | "
              f"{fmt(min(vals('precision'))) if vals('precision') else '-'} | "
              f"{fmt(statistics.median(vals('lat_median_s'))) if vals('lat_median_s') else '-'} | "
              f"{fmt(max(vals('lat_p90_s'))) if vals('lat_p90_s') else '-'} | "
              f"{fmt(sum(vals('transient'))) if vals('transient') else '-'} | "
              f"{fmt(sum(vals('withdrawn'))) if vals('withdrawn') else '-'} |")


if __name__ == "__main__":
    main(sys.argv[1:])

#!/usr/bin/env python3
"""Census of the latency tail (issue 16): why broken tiles are flagged late.

For every truly broken tile of a run: its latency from the damage's first
sighting (`latency_damage_s` of `fleetmap eval-detection`), the damage kind
(the simulator's truth/regions.json), the range and incidence of the line of
sight to the damage when it was first sighted, the detector's windows on the
tile from then until it condemned it (rays and points per window, gaps when
the robot looked away), how long the validity fusion took after the
detector condemned, and which cue condemned it.

Each run is given as DATASET,LOG.jsonl,detection.json: the dataset (ground
truth path and truth/regions.json), the window log of `fleetmap localize
--detect-mismatch --report --mismatch-log LOG.jsonl --ok-report-interval 0`
and the eval-detection output for the same run.

    tools/latency_tail_census.py --tile-size 20 RUN... [--csv out.csv]

Prints one row per tile (slowest first) and a summary by cause.

    tools/latency_tail_census.py --check-strengths RUN_DIR...

checks the census's copy of the window test (symptom_strengths) against the
strength of every judged report in the runs' map.db (exit 1 on a mismatch).

    tools/latency_tail_census.py --stages RUN_DIR... [--csv out.csv]

splits each broken tile's latency into stages instead (issue 16, docs/results.md
"Session 21: where the latency goes"), from an eval_map_health.sh run directory
(dataset, detection.json, map.db with the reports; no window log needed):
sighting = first scan with >= 10 returns on the damage (seen_damage_s) -> first
detector window (window_s, on the detector's grid) whose scans put >= min_points
returns within max_range_m on the tile's part of the damage (decoded from
scans.bin at the ground truth, tools/scans_bin.py) -> first condemning report
-> the fusion's flag. Tables by tile, damage kind, range at sighting and style.
"""
import argparse
import bisect
import csv
import json
import math
import os
import statistics
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from eval_map_health_table import fmt as table_fmt  # noqa: E402

# Thresholds of the window test (TileMismatchSettings defaults).
S = dict(min_points=40, min_rays=15, suspect_unexplained=0.12, broken_unexplained=0.25, suspect_violation=0.10,
         broken_violation=0.25, min_violating_rays=10, violation_reference_rays=100, suspect_violation_floor=0.04,
         broken_violation_floor=0.1, suspect_new_structure_points=50, broken_new_structure_points=90,
         suspect_new_structure_clusters=6, broken_new_structure_clusters=12, suspect_static_unsupported_ratio=0.35,
         broken_static_unsupported_ratio=0.6, suspect_blob_ratio=0.15, broken_blob_ratio=0.3, suspect_blob_cells=8,
         broken_blob_cells=16, condemn_evidence=2.0)


def excess(v, suspect, broken):
    return (v - suspect) / max(broken - suspect, 1e-9)


def symptom_strengths(d):
    """Each symptom's strength in one window (strength_of, tile_mismatch_window.cpp)."""
    out = {}
    if d["points"] >= S["min_points"]:
        p = float(d["points"])
        out["unexplained"] = excess(d["static_unexplained"] / p, S["suspect_unexplained"], S["broken_unexplained"])
        out["unsupported_share"] = excess(d["static_unsupported"] / p, S["suspect_static_unsupported_ratio"],
                                          S["broken_static_unsupported_ratio"])
        out["blob_share"] = excess(d["blurred_points"] / p, S["suspect_blob_ratio"], S["broken_blob_ratio"])
    if d["rays"] >= S["min_rays"]:
        sus, brk = S["suspect_violation"], S["broken_violation"]
        if d["rays"] > S["violation_reference_rays"]:
            shrink = math.sqrt(S["violation_reference_rays"] / d["rays"])
            sus = min(sus, max(sus * shrink, S["suspect_violation_floor"]))
            brk = min(brk, max(brk * shrink, S["broken_violation_floor"]))
        v = excess(d["violating_rays"] / d["rays"], sus, brk)
        if d["violating_rays"] < S["min_violating_rays"]:
            v = min(v, 0.99)
        out["violation"] = v
    structure = excess(d["static_unsupported"], S["suspect_new_structure_points"], S["broken_new_structure_points"])
    # Far returns weighted by the surface they stand for (new_structure_range_weight), as strength_of: the report's
    # weighted count is the plain one where the weight does not apply; a few far returns alone stay under broken.
    weighted = d.get("static_unsupported_weighted", d["static_unsupported"])
    if weighted > d["static_unsupported"]:
        far = excess(weighted, S["suspect_new_structure_points"], S["broken_new_structure_points"])
        if d["static_unsupported"] < S["broken_new_structure_points"]:
            far = min(far, 0.99)
        structure = max(structure, far)
    out["structure"] = structure
    c = excess(d["static_clusters"], S["suspect_new_structure_clusters"], S["broken_new_structure_clusters"])
    out["clusters"] = c if c >= 0 else -1.0
    b = excess(d.get("blob_cells", 0), S["suspect_blob_cells"], S["broken_blob_cells"])
    out["blob_cells"] = b if b >= 0 else -1.0
    if "region_strength" in d:  # the sub-tile test (region_grid > 1), its strongest region
        out["region"] = d["region_strength"]
    return out


def load_path(dataset):
    t, xy = [], []
    with open(os.path.join(dataset, "ground_truth.csv")) as f:
        r = csv.reader(f)
        next(r)
        for i, row in enumerate(r):
            if i % 10:
                continue  # 10 Hz is plenty
            t.append(float(row[0]))
            xy.append((float(row[1]), float(row[2]), float(row[6]), float(row[7])))
    return t, xy


def pose_at(path, s):
    t, xy = path
    i = min(max(bisect.bisect_left(t, s), 0), len(t) - 1)
    return xy[i]


def clip(poly, box):
    """Sutherland-Hodgman of a convex polygon to an axis-aligned box."""
    x0, y0, x1, y1 = box
    edges = [(lambda p: p[0] >= x0, lambda a, b: (x0, a[1] + (b[1] - a[1]) * (x0 - a[0]) / (b[0] - a[0]))),
             (lambda p: p[0] <= x1, lambda a, b: (x1, a[1] + (b[1] - a[1]) * (x1 - a[0]) / (b[0] - a[0]))),
             (lambda p: p[1] >= y0, lambda a, b: (a[0] + (b[0] - a[0]) * (y0 - a[1]) / (b[1] - a[1]), y0)),
             (lambda p: p[1] <= y1, lambda a, b: (a[0] + (b[0] - a[0]) * (y1 - a[1]) / (b[1] - a[1]), y1))]
    out = list(poly)
    for inside, cut in edges:
        src, out = out, []
        for i, cur in enumerate(src):
            prev = src[i - 1]
            if inside(cur):
                if not inside(prev):
                    out.append(cut(prev, cur))
                out.append(cur)
            elif inside(prev):
                out.append(cut(prev, cur))
        if not out:
            return []
    return out


def dist_to_poly(p, poly):
    """2-D distance from p to a convex polygon (0 inside)."""
    n = len(poly)
    inside = True
    best = 1e300
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        ex, ey = b[0] - a[0], b[1] - a[1]
        cross = ex * (p[1] - a[1]) - ey * (p[0] - a[0])
        if cross < 0:
            inside = False
        L2 = ex * ex + ey * ey
        u = 0.0 if L2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * ex + (p[1] - a[1]) * ey) / L2))
        best = min(best, math.hypot(p[0] - a[0] - u * ex, p[1] - a[1] - u * ey))
    # corners are counter-clockwise in regions.json; accept either winding
    if inside:
        return 0.0
    sign = [ (poly[(i + 1) % n][0] - poly[i][0]) * (p[1] - poly[i][1]) -
             (poly[(i + 1) % n][1] - poly[i][1]) * (p[0] - poly[i][0]) for i in range(n)]
    if all(s <= 0 for s in sign):
        return 0.0
    return best


def nearest_point(p, poly):
    """Nearest point of the polygon's boundary to p (for the line of sight)."""
    best, q = 1e300, poly[0]
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        ex, ey = b[0] - a[0], b[1] - a[1]
        L2 = ex * ex + ey * ey
        u = 0.0 if L2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * ex + (p[1] - a[1]) * ey) / L2))
        c = (a[0] + u * ex, a[1] + u * ey)
        d = math.hypot(p[0] - c[0], p[1] - c[1])
        if d < best:
            best, q = d, c
    return q


def census_run(dataset, log, detection, tile_size, name):
    with open(detection) as f:
        det = json.load(f)
    with open(os.path.join(dataset, "truth", "regions.json")) as f:
        truth = json.load(f)
    regions = {}
    for group in ("corruptions", "changes"):
        for r in truth.get(group, []):
            regions[f"{group}/{r['id']} {r['kind']}"] = r
    path = load_path(dataset)
    broken = {tuple(t["key"]): t for t in det["true"]}
    windows = {k: [] for k in broken}
    with open(log) as f:
        for line in f:
            r = json.loads(line)
            k = (r["ix"], r["iy"])
            if k in windows:
                windows[k].append(r["detail"])
    rows = []
    for k, t in broken.items():
        reg = regions[t["regions"][0]]
        box = (k[0] * tile_size, k[1] * tile_size, (k[0] + 1) * tile_size, (k[1] + 1) * tile_size)
        poly = clip([tuple(c) for c in reg["corners_m"]], box) or [tuple(c) for c in reg["corners_m"]]
        t_dmg = t.get("seen_damage_s")
        lat = t.get("latency_damage_s")
        t_flag = t_dmg + lat if (t_dmg is not None and lat is not None) else None
        ws = sorted(windows[k], key=lambda d: d["stamp_s"])
        cond = next((d for d in ws if d["condemns"]), None)
        t_cond = cond["stamp_s"] if cond else None
        x, y, qz, qw = pose_at(path, t_dmg) if t_dmg is not None else (0, 0, 0, 1)
        rng = dist_to_poly((x, y), poly)
        # Incidence on a thin added structure: line of sight vs its face normal.
        inc = None
        if reg["kind"] == "change_added":
            hx, hy = reg["half_extent_m"]
            yaw = reg["yaw_rad"] + (math.pi / 2 if hx > hy else 0.0)  # normal across the thin side
            q = nearest_point((x, y), poly)
            los = math.atan2(q[1] - y, q[0] - x)
            inc = abs(math.degrees(math.atan2(math.sin(los - yaw), math.cos(los - yaw))))
            inc = min(inc, 180 - inc)
        # The detector's windows on the tile between sighting and condemnation.
        lo = t_dmg if t_dmg is not None else -1e9
        hi = t_cond if t_cond is not None else (t_flag if t_flag is not None else 1e9)
        run_up = [d for d in ws if lo - 0.5 <= d["stamp_s"] <= hi]
        pts = sorted(d["points"] for d in run_up)
        rays = sorted(d["rays"] for d in run_up)
        judged = sum(1 for d in run_up if d["points"] >= S["min_points"] or d["rays"] >= S["min_rays"])
        stamps = [lo] + [d["stamp_s"] for d in run_up] + [hi]
        gap = max((b - a for a, b in zip(stamps, stamps[1:])), default=0.0)
        ranges = [dist_to_poly(pose_at(path, d["stamp_s"])[:2], poly) for d in run_up]
        # Approach: when the route first came within 30 m / 20 m of the damage after its sighting.
        def reach(limit):
            if t_dmg is None:
                return None
            ts, xy = path
            i = bisect.bisect_left(ts, t_dmg)
            for j in range(i, len(ts)):
                if dist_to_poly(xy[j][:2], poly) <= limit:
                    return ts[j] - t_dmg
            return None
        to30, to20 = reach(30.0), reach(20.0)
        r_cond = dist_to_poly(pose_at(path, t_cond)[:2], poly) if t_cond is not None else None
        # Which cue: the test that fired, then the symptom that gave most positive evidence on the way.
        cue = "-"
        if cond:
            if cond.get("places_condemn"):
                cue = "places"
            elif cond.get("observations_condemn") and cond["sequential_evidence"] < 2.0:
                cue = "obs_llr"
            else:
                gain = {}
                for d in run_up:
                    st = symptom_strengths(d)
                    best = max(st, key=st.get)
                    if st[best] > 0:
                        gain[best] = gain.get(best, 0.0) + min(st[best], 2.0)
                cue = "cusum:" + (max(gain, key=gain.get) if gain else "?")
        rows.append(dict(
            run=name, tile=f"{k[0]},{k[1]}", kind=reg["kind"].replace("corrupt_", "").replace("change_", ""),
            overlap_m2=round(t["overlap_m2"]), changed_vox=t.get("changed_voxels"), lat_s=lat, t_dmg=t_dmg,
            t_cond=t_cond, det_delay_s=(t_cond - t_dmg) if (t_cond is not None and t_dmg is not None) else None,
            fusion_delay_s=(t_flag - t_cond) if (t_flag is not None and t_cond is not None) else None,
            range0_m=rng, min_range_m=min(ranges) if ranges else None, incidence_deg=inc,
            windows=len(run_up), judged=judged, med_points=pts[len(pts) // 2] if pts else 0,
            med_rays=rays[len(rays) // 2] if rays else 0, max_gap_s=gap, cue=cue, to30_s=to30, to20_s=to20,
            range_cond_m=r_cond))
    return rows


def fmt(v):
    return table_fmt(v, 1)


T0_MS = 1546300800000  # fleetmap sim's epoch (reports' observed_unix_ms at dataset time 0)
WINDOW_S, MAX_RANGE_M, MIN_POINTS = 0.5, 50.0, 40  # TileMismatchSettings defaults


def inside_convex(xy, poly):
    """Mask of the rows of xy (N, 2) inside a convex polygon (either winding)."""
    import numpy as np
    cr = []
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        cr.append((b[0] - a[0]) * (xy[:, 1] - a[1]) - (b[1] - a[1]) * (xy[:, 0] - a[0]))
    cr = np.array(cr)
    return np.all(cr >= 0, axis=0) | np.all(cr <= 0, axis=0)


def stages_run(run_dir, tile_size):
    """One run's broken tiles with the times of each stage (see --stages)."""
    import sqlite3
    import numpy as np
    from scans_bin import Scans
    dataset = os.path.join(run_dir, "dataset")
    with open(os.path.join(run_dir, "detection.json")) as f:
        det = json.load(f)
    with open(os.path.join(dataset, "truth", "regions.json")) as f:
        truth = json.load(f)
    regions = {}
    for group in ("corruptions", "changes", "vegetation_changes"):
        for r in truth.get(group, []):
            regions[f"{group}/{r['id']} {r['kind']}"] = r
    db = sqlite3.connect(os.path.join(run_dir, "map.db"))
    name = os.path.basename(os.path.normpath(run_dir))
    scans = Scans(dataset)
    end_s = scans.stamp[-1]
    tiles = []
    for t in det["true"]:
        k = tuple(t["key"])
        box = (k[0] * tile_size, k[1] * tile_size, (k[0] + 1) * tile_size, (k[1] + 1) * tile_size)
        polys, kinds = [], []
        for rid in t["regions"]:
            reg = regions[rid]
            p = clip([tuple(c) for c in reg["corners_m"]], box)
            if p:
                polys.append(p)
                kinds.append(reg["kind"].replace("corrupt_", "").replace("change_", ""))
        reps = [(o, json.loads(dj)) for o, dj in db.execute(
            "select observed_unix_ms, detail_json from mismatch_reports where ix=? and iy=? order by observed_unix_ms, id",
            k)]
        cond = next((d for _, d in reps if d.get("condemns")), None)
        t_dmg = t.get("seen_damage_s")
        lat = t.get("latency_damage_s")
        tiles.append(dict(
            run=name, src=os.path.basename(os.path.dirname(os.path.normpath(run_dir))), tile=f"{k[0]},{k[1]}", key=k, box=box, polys=polys, kind="+".join(sorted(set(kinds))),
            style=name.split("-")[0], t_dmg=t_dmg, t_flag=(t_dmg + lat) if (t_dmg is not None and lat is not None) else None,
            t_cond=cond["stamp_s"] if cond else None, cond=cond, reps=reps, t_win=None, win_points=0, best_window=0,
            window_points={}, overlap_m2=t["overlap_m2"], changed_vox=t.get("changed_voxels")))
    # Decode only the scans that can still matter: after a tile's sighting, before its condemnation (or the flag, or
    # the run's end), with the tile in reach.
    reach = MAX_RANGE_M + tile_size * 0.7072
    for i in range(len(scans)):
        s = scans.stamp[i]
        # From the start of the sighting's window: the detector's window sums the scans before the sighting too.
        live = [x for x in tiles if x["t_dmg"] is not None and x["t_win"] is None and x["polys"]
                and s >= math.floor(x["t_dmg"] / WINDOW_S + 1e-9) * WINDOW_S - 1e-6
                and s <= (x["t_cond"] if x["t_cond"] is not None else (x["t_flag"] if x["t_flag"] is not None else end_s))]
        if not live:
            continue
        pos, _ = scans.pose(s + 0.05)
        live = [x for x in live if math.hypot(pos[0] - (x["box"][0] + x["box"][2]) / 2,
                                               pos[1] - (x["box"][1] + x["box"][3]) / 2) <= reach]
        if not live:
            continue
        pts, sensor = scans.map_points(i)
        near = np.linalg.norm(pts - sensor, axis=1) <= MAX_RANGE_M
        w = int(math.floor(s / WINDOW_S))
        for x in live:
            b = x["box"]
            m = near & (pts[:, 0] >= b[0]) & (pts[:, 0] < b[2]) & (pts[:, 1] >= b[1]) & (pts[:, 1] < b[3])
            xy = pts[m][:, :2]
            on = np.zeros(len(xy), bool)
            for p in x["polys"]:
                on |= inside_convex(xy, p)
            n = int(on.sum())
            wp = x["window_points"]
            wp[w] = wp.get(w, 0) + n
            x["best_window"] = max(x["best_window"], wp[w])
            if wp[w] >= MIN_POINTS:
                x["t_win"] = s  # the window's last scan so far: its report's stamp_s
                x["win_points"] = wp[w]
    rows = []
    for x in tiles:
        rng = lambda t: min(dist_to_poly(tuple(scans.pose(t + 0.05)[0][:2]), p) for p in x["polys"]) if (t is not None and x["polys"]) else None
        t_dmg, t_win, t_cond, t_flag = x["t_dmg"], x["t_win"], x["t_cond"], x["t_flag"]
        # Stages on the clock that starts at the sighting: a condemnation before it (rays through displaced map
        # mass need no return on the damage) or before a full window on the damage ends those stages at once.
        t_c = max(t_cond, t_dmg) if (t_cond is not None and t_dmg is not None) else t_cond
        if t_flag is not None and t_c is not None:
            t_c = min(t_c, max(t_flag, t_dmg))
        # A window that filled before the sighting's scan (several scans of < 10 returns each) is there at the sighting.
        t_data = max(t_win, t_dmg) if t_win is not None else None
        if t_c is not None:
            t_data = min(t_data, t_c) if t_data is not None else t_c
        sym = next((d["stamp_s"] for _, d in x["reps"] if d["stamp_s"] >= (t_dmg or 0) - 0.5 and d.get("strength", -1) >= 0), None)
        cue = "-"
        c = x["cond"]
        if c:
            if c.get("places_condemn"):
                cue = "places"
            elif c.get("observations_condemn") and c.get("sequential_evidence", 0.0) < S["condemn_evidence"]:
                cue = "obs_llr"
            else:  # the CUSUM (alone or with the observation test in the same window)
                gain = {}
                # The CUSUM's run that condemned: the windows since it last stood at 0 (before the sighting, too,
                # when the tile was condemned early).
                upto = [d for _, d in x["reps"] if d["stamp_s"] <= c["stamp_s"]]
                start = max((d["stamp_s"] for d in upto if d.get("sequential_evidence", 1.0) <= 0.0), default=-1e9)
                for d in upto:
                    if d["stamp_s"] <= start:
                        continue
                    st = symptom_strengths(d)
                    if st:
                        best = max(st, key=st.get)
                        if st[best] > 0:
                            gain[best] = gain.get(best, 0.0) + min(st[best], 2.0)
                cue = "cusum:" + (max(gain, key=gain.get) if gain else "?")
        d = lambda a, b: (b - a) if (a is not None and b is not None) else None
        rows.append(dict(
            run=x["run"], src=x["src"], style=x["style"], tile=x["tile"], kind=x["kind"], overlap_m2=round(x["overlap_m2"]),
            changed_vox=x["changed_vox"], lat_s=d(t_dmg, t_flag), sight_s=d(t_dmg, t_data), test_s=d(t_data, t_c),
            fusion_s=d(t_c, max(t_flag, t_dmg) if t_flag is not None else None), early_s=(t_dmg - t_cond) if (t_cond is not None and t_dmg is not None and t_cond < t_dmg) else None, range_dmg_m=rng(t_dmg), range_win_m=rng(t_win), range_cond_m=rng(t_cond),
            win_points=x["win_points"] if t_win is not None else None, best_window=x["best_window"],
            sym_s=d(t_dmg, sym), cue=cue, t_dmg=t_dmg, t_win=t_win, t_cond=t_cond, t_flag=t_flag))
    return rows


STAGES = ("sight_s", "test_s", "fusion_s")


def stage_table(title, rows, key):
    """Median of each stage and the share of the total latency it holds, by key."""
    def med(v):  # as eval-detection's (the mean of the middle two)
        v = sorted(x for x in v if x is not None)
        return statistics.median(v) if v else None
    groups = {}
    for r in rows:
        groups.setdefault(key(r), []).append(r)
    print(f"\n| {title} | tiles | latency median | sighting -> window with {MIN_POINTS} pts on the damage (median) | "
          "-> condemned (median) | -> flagged (median) | share of the summed latency: sighting / test / fusion | "
          "tiles whose largest stage is sighting / test / fusion | range at sighting (median) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for g, rs in sorted(groups.items(), key=lambda kv: str(kv[0])):
        done = [r for r in rs if all(r[s] is not None for s in STAGES)]
        tot = sum(r[s] for r in done for s in STAGES) or 1e-9  # the clamped stages (a flag before the sighting is 0)
        share = " / ".join("%.0f%%" % (100 * sum(r[s] for r in done) / tot) for s in STAGES)
        most = [0, 0, 0]
        for r in done:
            if max(r[s] for s in STAGES) > 0:  # a tile flagged at its sighting (or before) has no largest stage
                most[max(range(3), key=lambda i: r[STAGES[i]])] += 1
        print(f"| {g} | {len(rs)} | {fmt(med(r['lat_s'] for r in rs))} | {fmt(med(r['sight_s'] for r in rs))} | "
              f"{fmt(med(r['test_s'] for r in rs))} | {fmt(med(r['fusion_s'] for r in rs))} | {share} | "
              f"{most[0]} / {most[1]} / {most[2]} | {fmt(med(r['range_dmg_m'] for r in rs))} |")


def main_stages(a):
    rows = []
    for d in a.runs:
        if d.endswith(".csv"):  # an earlier --csv of this mode: its rows again, without decoding the scans
            with open(d) as f:
                for r in csv.DictReader(f):
                    rows.append({k: (None if v == "" else v if k in ("run", "src", "style", "tile", "kind", "cue")
                                     else float(v)) for k, v in r.items()})
            continue
        rows += stages_run(d, a.tile_size)
    cols = ["run", "tile", "kind", "overlap_m2", "changed_vox", "lat_s", "sight_s", "test_s", "fusion_s", "range_dmg_m",
            "range_win_m", "range_cond_m", "win_points", "best_window", "sym_s", "early_s", "cue"]
    if a.csv:
        with open(a.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=cols + ["src", "style", "t_dmg", "t_win", "t_cond", "t_flag"])
            w.writeheader()
            w.writerows(rows)
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in sorted(rows, key=lambda r: -(r["lat_s"] if r["lat_s"] is not None else 1e9)):
        print("| " + " | ".join(fmt(r[c]) for c in cols) + " |")

    def rbin(r):
        v = r["range_dmg_m"]
        return "-" if v is None else ("< 30 m" if v < 30 else "30-40 m" if v < 40 else ">= 40 m")
    stage_table("all", rows, lambda r: "all")
    stage_table("runs from", rows, lambda r: r["src"])
    stage_table("kind", rows, lambda r: r["kind"])
    stage_table("runs from, kind", rows, lambda r: (r["src"], r["kind"]))

    def obin(r):  # the tile's part of the damage (m2 of its 400)
        v = r["overlap_m2"]
        return "< 100" if v < 100 else "100-200" if v < 200 else "200-300" if v < 300 else ">= 300"
    stage_table("kind, overlap (m2)", rows, lambda r: (r["kind"], obin(r)))
    stage_table("runs from, noise tiles by overlap (m2)", [r for r in rows if r["kind"] == "noise"],
                lambda r: (r["src"], obin(r)))
    stage_table("range at sighting", rows, rbin)
    stage_table("style", rows, lambda r: r["style"])
    stage_table("run", rows, lambda r: (r["src"], r["run"]) if len({x["src"] for x in rows}) > 1 else r["run"])


def check_strengths(run_dirs):
    """Replays symptom_strengths on every judged report of the runs' map.db against the strength the detector
    reported (strength_of): the cue attribution is only as good as this copy of the thresholds. Exit 1 on a mismatch."""
    import sqlite3
    judged = bad = 0
    for run_dir in run_dirs:
        db = sqlite3.connect(os.path.join(run_dir, "map.db"))
        for ix, iy, dj in db.execute("select ix, iy, detail_json from mismatch_reports"):
            d = json.loads(dj)
            if not d.get("window_judged"):
                continue
            judged += 1
            mine = max([-1.0] + list(symptom_strengths(d).values()))
            if abs(mine - d["strength"]) > 1e-6:
                bad += 1
                if bad <= 5:
                    print(f"{run_dir} ({ix},{iy}) {d['stamp_s']} s: census {mine:.4f}, detector {d['strength']:.4f}")
    print(f"{judged} judged reports, {bad} whose strength the census does not reproduce")
    return 1 if bad else 0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", metavar="DATASET,LOG.jsonl,detection.json (RUN_DIR with --stages)")
    ap.add_argument("--stages", action="store_true", help="split each tile's latency into stages (see above)")
    ap.add_argument("--tile-size", type=float, default=20.0)
    ap.add_argument("--csv")
    ap.add_argument("--check-strengths", action="store_true",
                    help="RUN_DIRs: check the census's symptom strengths against the reports' (exit 1 if any differ)")
    ap.add_argument("--tail", type=float, default=0.8, help="rows at or above this latency quantile are the tail")
    a = ap.parse_args()
    if a.check_strengths:
        return check_strengths(a.runs)
    if a.stages:
        return main_stages(a)
    rows = []
    for r in a.runs:
        ds, log, det = r.split(",")
        name = os.path.basename(os.path.dirname(os.path.abspath(det)))
        rows += census_run(ds, log, det, a.tile_size, name)
    rows.sort(key=lambda r: -(r["lat_s"] if r["lat_s"] is not None else 1e9))
    cols = ["run", "tile", "kind", "overlap_m2", "changed_vox", "lat_s", "det_delay_s", "fusion_delay_s", "range0_m",
            "min_range_m", "incidence_deg", "windows", "judged", "med_points", "med_rays", "max_gap_s", "to30_s", "to20_s", "range_cond_m", "cue"]
    if a.csv:
        with open(a.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=cols + ["t_dmg", "t_cond"])
            w.writeheader()
            w.writerows(rows)
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    lats = sorted(r["lat_s"] for r in rows if r["lat_s"] is not None)
    cut = lats[int(a.tail * len(lats))] if lats else 0
    for r in rows:
        if r["lat_s"] is not None and r["lat_s"] >= cut:
            print("| " + " | ".join(fmt(r[c]) for c in cols) + " |")
    tail = [r for r in rows if r["lat_s"] is not None and r["lat_s"] >= cut]
    print("\n| cause | tail tiles | latency median | range at sighting median | s to 30 m median | "
          "range at condemnation median | median rays a window |")
    print("|---|---|---|---|---|---|---|")
    groups = {}
    for r in tail:
        cause = "fusion after condemnation (>= 2 s)" if (r["fusion_delay_s"] or 0) >= 2.0 else f"{r['kind']}: {r['cue']}"
        groups.setdefault(cause, []).append(r)

    def med(v):
        v = sorted(x for x in v if x is not None)
        return v[len(v) // 2] if v else None

    for cause, g in sorted(groups.items(), key=lambda kv: -len(kv[1])):
        print(f"| {cause} | {len(g)} | {fmt(med(r['lat_s'] for r in g))} | {fmt(med(r['range0_m'] for r in g))} | "
              f"{fmt(med(r['to30_s'] for r in g))} | {fmt(med(r['range_cond_m'] for r in g))} | "
              f"{fmt(med(r['med_rays'] for r in g))} |")
    print(f"\n{len(rows)} broken tiles; tail (latency >= {cut:.1f} s, q{a.tail:.2f}): "
          f"{sum(1 for r in rows if r['lat_s'] is not None and r['lat_s'] >= cut)}")


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/python3
"""The paper's Table I over several seeds, with the spread across them.

For each seed: simulate (or reuse) a dataset, import its prior map, localize
it with every method `fleetmap localize --help` lists, score all
trajectories with `fleetmap eval`, draw the pictures (tools/plot_report.py).
Then writes, in OUT:

  table1.md    per-method median and min-max across seeds of mu/sigma of
               rot, x, y, ATE, max error, divergences, alarms (true/false/
               missed), and the wall time per 800 s run against real time;
               then every seed's own row
  table1.json  the same numbers, and every seed's eval summary
  seed_<k>/    trajectories, eval report, PNGs of that seed
  boxplots_all_seeds.png   the errors of every seed pooled, per method

  tools/table1.py --out DIR [--seeds 1,2,3] [--dataset SEED=DIR[:DB]]...
                  [--fleetmap BIN] [--duration S] [--methods a,b,...]

  --dataset 1=/work/data/sim800:/work/data/sim800.db reuses a dataset (and
  its imported map) for seed 1 instead of simulating it. Seeds without one
  are simulated with `fleetmap sim --seed K --world-seed K` (the default
  800 s run) into OUT/seed_<k>/dataset and imported into OUT/seed_<k>/map.db.

Runs one localization at a time with --threads 2 (the machine the targets
are stated for has two cores); times are wall time of the whole
`fleetmap localize` process, reading the dataset included.
"""
import argparse
import json
import os
import re
import resource
import statistics
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import plot_report  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_BIN = os.path.join(REPO, "build", "tools", "fleetmap")
PAPER_ORDER = ["gnss", "imu", "loam", "ndt+", "ndt++", "ndt++w"]
MAP_METHODS = {"ndt+", "ndt++", "ndt++w"}

# (key in table, label, getter on one eval summary entry, format)
METRICS = [
    ("mu_rot", "μrot °", lambda t: t["yaw_deg"]["mean"], "%.3f"),
    ("s_rot", "σrot °", lambda t: t["yaw_deg"]["std"], "%.3f"),
    ("mu_x", "μx m", lambda t: t["x_m"]["mean"], "%.3f"),
    ("s_x", "σx m", lambda t: t["x_m"]["std"], "%.3f"),
    ("mu_y", "μy m", lambda t: t["y_m"]["mean"], "%.3f"),
    ("s_y", "σy m", lambda t: t["y_m"]["std"], "%.3f"),
    ("ate", "ATE m", lambda t: t["ate_rmse_m"], "%.3f"),
    ("max", "max m", lambda t: t["max_error_m"], "%.3f"),
    ("div", "div", lambda t: t["divergences"], "%d"),
    ("alarms", "alarms", lambda t: t["alarms"]["count"], "%d"),
    ("false_alarms", "false al.", lambda t: t["alarms"]["false"], "%d"),
    ("missed", "missed div", lambda t: t["alarms"]["missed_divergences"], "%d"),
]


def log(msg):
    print(f"[table1 {time.strftime('%H:%M:%S')}] {msg}", flush=True)


def run(cmd, **kw):
    log("$ " + " ".join(cmd))
    return subprocess.run(cmd, check=True, **kw)


def listed_methods(fleetmap):
    """Methods named in `fleetmap localize --help` (the --method option's text)."""
    text = subprocess.run([fleetmap, "localize", "--help"], capture_output=True, text=True).stdout
    for line in text.splitlines():
        if "--method" in line:
            found = re.findall(r"(?:gnss|imu|loam|ndt\+\+w|ndt\+\+|ndt\+)", line)
            return [m for m in PAPER_ORDER if m in found]
    return ["gnss", "imu", "ndt+", "ndt++", "ndt++w"]


def prepare_seed(args, seed, seed_dir):
    if seed in args.datasets:
        return args.datasets[seed]
    dataset = os.path.join(seed_dir, "dataset")
    db = os.path.join(seed_dir, "map.db")
    if not os.path.exists(os.path.join(dataset, "metadata.json")):
        cmd = [args.fleetmap, "sim", "--out", dataset, "--seed", str(seed), "--world-seed", str(seed), "--quiet"]
        if args.duration:
            cmd += ["--duration", str(args.duration)]
        run(cmd)
    if not os.path.exists(db):
        run([args.fleetmap, "import", "--dataset", dataset, "--db", db])
    return dataset, db


def localize(args, method, dataset, db, out_csv):
    cmd = [args.fleetmap, "localize", "--dataset", dataset, "--method", method, "--out", out_csv,
           "--threads", "2", "--json"]
    if args.replay_duration > 0:
        cmd += ["--duration", str(args.replay_duration)]
    if method in MAP_METHODS:
        cmd += ["--db", db]
    start = time.monotonic()
    cpu_before = resource.getrusage(resource.RUSAGE_CHILDREN)
    p = subprocess.run(cmd, check=True, capture_output=True, text=True)
    wall = time.monotonic() - start
    cpu_after = resource.getrusage(resource.RUSAGE_CHILDREN)
    # CPU seconds of the replay: on a shared machine the wall time says more
    # about the other jobs than about the localizer.
    cpu = (cpu_after.ru_utime - cpu_before.ru_utime) + (cpu_after.ru_stime - cpu_before.ru_stime)
    summary = {}
    try:
        summary = json.loads(p.stdout[p.stdout.index("{"):])
    except (ValueError, json.JSONDecodeError):
        pass
    replayed = summary.get("replayed_s", 0.0)
    log(f"  {method}: {wall:.1f} s end to end ({cpu:.1f} s CPU) for {replayed:.0f} s replayed"
        f" ({replayed / wall if wall > 0 else 0:.1f}x real time), {summary.get('resets', 0)} resets")
    return {"wall_s": wall, "cpu_s": cpu, "replayed_s": replayed, "x_realtime": replayed / wall if wall > 0 else 0.0,
            "resets": summary.get("resets", 0), "localize_summary": summary}


def spread(values):
    v = sorted(values)
    return {"median": statistics.median(v), "min": v[0], "max": v[-1], "values": values}


def fmt_spread(s, f):
    if s["min"] == s["max"]:
        return f % s["median"]
    return (f % s["median"]) + " [" + (f % s["min"]) + ", " + (f % s["max"]) + "]"


def write_tables(out, seeds, per_seed, methods):
    table = {"seeds": seeds, "methods": {}}
    for m in methods:
        entry = {}
        rows = [(s, per_seed[s]["eval"].get(m), per_seed[s]["timing"].get(m)) for s in seeds]
        rows = [(s, e, t) for s, e, t in rows if e is not None]
        if not rows:
            continue
        for key, _, get, _ in METRICS:
            entry[key] = spread([get(e) for _, e, _ in rows])
        entry["wall_s"] = spread([t["wall_s"] for _, _, t in rows])
        entry["x_realtime"] = spread([t["x_realtime"] for _, _, t in rows])
        table["methods"][m] = entry
    gnss_rx = [per_seed[s]["gnss_receiver"] for s in seeds if per_seed[s].get("gnss_receiver")]
    if gnss_rx:
        table["gnss_receiver"] = {
            "mu_x": spread([g["x_m"]["mean"] for g in gnss_rx]),
            "mu_y": spread([g["y_m"]["mean"] for g in gnss_rx]),
            "rmse": spread([g["horizontal_m"]["rmse"] for g in gnss_rx]),
        }
    table["per_seed"] = per_seed
    with open(os.path.join(out, "table1.json"), "w") as f:
        json.dump(table, f, indent=2)

    lines = ["# Table I over seeds", "",
             f"Seeds: {', '.join(str(s) for s in seeds)}. Each cell: median [min, max] across seeds. "
             "Errors are estimate − truth in the map frame (east x, north y); rot is yaw in degrees. "
             "`div` counts true divergences (error above 1 m until back under 0.5 m); alarms are the "
             "detector's rising edges, false ones fired while the pose was right. Time is the whole "
             "`fleetmap localize` process on 2 threads.", ""]
    header = ["method"] + [label for _, label, _, _ in METRICS] + ["wall s", "× real time"]
    lines.append("| " + " | ".join(header) + " |")
    lines.append("|" + "---|" * len(header))
    for m, entry in table["methods"].items():
        cells = [m] + [fmt_spread(entry[k], f) for k, _, _, f in METRICS]
        cells += [fmt_spread(entry["wall_s"], "%.1f"), fmt_spread(entry["x_realtime"], "%.1f")]
        lines.append("| " + " | ".join(cells) + " |")
    if "gnss_receiver" in table:
        g = table["gnss_receiver"]
        lines += ["", "GNSS receiver error (the injected bias): μx " + fmt_spread(g["mu_x"], "%.3f") + " m, μy " +
                  fmt_spread(g["mu_y"], "%.3f") + " m, RMSE " + fmt_spread(g["rmse"], "%.3f") + " m."]
    lines += ["", "## Per seed", ""]
    header = ["seed", "method"] + [label for _, label, _, _ in METRICS] + ["wall s", "× real time"]
    lines.append("| " + " | ".join(header) + " |")
    lines.append("|" + "---|" * len(header))
    for s in seeds:
        for m in methods:
            e, t = per_seed[s]["eval"].get(m), per_seed[s]["timing"].get(m)
            if e is None:
                continue
            cells = [str(s), m] + [f % get(e) for _, _, get, f in METRICS]
            cells += ["%.1f" % t["wall_s"], "%.1f" % t["x_realtime"]]
            lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Pictures per seed: `seed_<k>/eval/*.png`; pooled boxplots: `boxplots_all_seeds.png`.", ""]
    with open(os.path.join(out, "table1.md"), "w") as f:
        f.write("\n".join(lines))
    return table


def pooled_boxplots(out, seeds, methods):
    series = []
    for m in methods:
        pooled = {}
        for s in seeds:
            path = os.path.join(out, f"seed_{s}", "eval", "errors_" + plot_report.safe_name(m) + ".csv")
            if not os.path.exists(path):
                continue
            e = plot_report.read_errors(path)
            for k in ("ex", "ey", "eyaw_deg"):
                pooled.setdefault(k, []).append(e[k])
        if pooled:
            series.append((m, {k: plot_report.np.concatenate(v) for k, v in pooled.items()}))
    if series:
        plot_report.plot_boxplots(series, os.path.join(out, "boxplots_all_seeds.png"))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True)
    p.add_argument("--seeds", default="1,2,3")
    p.add_argument("--dataset", action="append", default=[], help="SEED=DATASET_DIR[:MAP_DB]")
    p.add_argument("--fleetmap", default=DEFAULT_BIN)
    p.add_argument("--duration", type=float, default=0.0, help="simulated seconds for new seeds (0: default 800 s)")
    p.add_argument("--methods", default="", help="comma-separated (default: all that localize --help lists)")
    p.add_argument("--replay-duration", type=float, default=0.0,
                   help="localize only the first S seconds (a quick check; 0: the whole run)")
    p.add_argument("--no-plots", action="store_true")
    args = p.parse_args()

    if not os.access(args.fleetmap, os.X_OK):
        print(f"table1: {args.fleetmap} is not an executable (build first, or pass --fleetmap)", file=sys.stderr)
        return 1
    args.datasets = {}
    for spec in args.dataset:
        seed, _, rest = spec.partition("=")
        dataset, _, db = rest.partition(":")
        if not seed.isdigit() or not os.path.isdir(dataset):
            print(f"table1: --dataset {spec}: expected SEED=DIR[:DB] with an existing DIR", file=sys.stderr)
            return 1
        if not db:
            db = os.path.join(args.out, f"seed_{seed}", "map.db")
        args.datasets[int(seed)] = (dataset, db)
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    methods = [m for m in args.methods.split(",") if m] or listed_methods(args.fleetmap)
    log(f"seeds {seeds}, methods {methods}")

    per_seed = {}
    for seed in seeds:
        seed_dir = os.path.join(args.out, f"seed_{seed}")
        os.makedirs(seed_dir, exist_ok=True)
        dataset, db = prepare_seed(args, seed, seed_dir)
        if not os.path.exists(db):
            os.makedirs(os.path.dirname(db), exist_ok=True)
            run([args.fleetmap, "import", "--dataset", dataset, "--db", db])
        timing, trajectories = {}, []
        for m in methods:
            out_csv = os.path.join(seed_dir, plot_report.safe_name(m) + ".csv")
            try:
                timing[m] = localize(args, m, dataset, db, out_csv)
                trajectories.append(out_csv)
            except subprocess.CalledProcessError as err:
                log(f"  {m}: localize failed ({err.returncode}): {err.stderr.strip()[-300:] if err.stderr else ''}")
        eval_dir = os.path.join(seed_dir, "eval")
        run([args.fleetmap, "eval", "--dataset", dataset, *trajectories, "--out", eval_dir],
            stdout=subprocess.DEVNULL)
        with open(os.path.join(eval_dir, "summary.json")) as f:
            summary = json.load(f)
        per_seed[seed] = {"dataset": dataset, "db": db, "timing": timing,
                          "eval": {t["name"]: t for t in summary["trajectories"]},
                          "gnss_receiver": summary.get("gnss_receiver")}
        if not args.no_plots:
            for path in plot_report.plot_report(eval_dir, dataset):
                log(f"  wrote {path}")
    write_tables(args.out, seeds, per_seed, methods)
    if not args.no_plots:
        pooled_boxplots(args.out, seeds, methods)
    log(f"wrote {os.path.join(args.out, 'table1.md')} and table1.json")
    with open(os.path.join(args.out, "table1.md")) as f:
        print(f.read())
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/python3
"""Pictures of a `fleetmap eval --out REPORT` directory.

Reads what eval writes (summary.json, errors_<name>.csv, gnss_histogram.csv)
and, for the trajectory-over-the-map view, the dataset's prior_map.pcd, and
draws with Debian's python3-matplotlib (tools/setup.sh installs it):

  errors_over_time.png  horizontal and yaw error of every method against time
                        (the paper's Fig. "errors" / "yaw errors")
  boxplots.png          x, y and yaw errors per method (the paper's boxplots)
  trajectory_map.png    the map seen from above, the true path and each
                        method's path; ndt++ coloured by its error
  gnss_histogram.png    the receiver's horizontal error histogram

  tools/plot_report.py REPORT_DIR [--dataset DIR] [--out DIR]

Runs with the system interpreter on purpose (/usr/bin/python3): Debian's
matplotlib is installed for it, not for a pyenv or virtualenv python.
"""
import argparse
import csv
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")  # files only, no display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

# One colour per method across every picture (and across seeds).
METHOD_COLOURS = {
    "gnss": "#7f7f7f",
    "imu": "#bcbd22",
    "loam": "#9467bd",
    "ndt+": "#ff7f0e",
    "ndt++": "#1f77b4",
    "ndt++w": "#2ca02c",
}
METHOD_ORDER = ["gnss", "imu", "loam", "ndt+", "ndt++", "ndt++w"]


def colour(name):
    return METHOD_COLOURS.get(name, None)


def method_sort_key(name):
    return (METHOD_ORDER.index(name) if name in METHOD_ORDER else len(METHOD_ORDER), name)


def safe_name(name):
    return name.replace("+", "p").replace("/", "_").replace(" ", "_")


def read_errors(path):
    """errors_<name>.csv as a dict of numpy columns (status kept as strings)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out = {}
    if not rows:
        return out
    for key in rows[0].keys():
        if key == "status":
            out[key] = np.array([r[key] for r in rows])
        else:
            out[key] = np.array([float(r[key]) for r in rows])
    return out


def read_pcd_xyz(path, max_points=400000):
    """x, y, z of a binary float32 PCD (the dataset's prior map), subsampled."""
    with open(path, "rb") as f:
        fields, sizes, types, points = [], [], [], 0
        while True:
            line = f.readline()
            if not line:
                raise ValueError(f"{path}: no DATA line")
            words = line.decode("ascii", "replace").split()
            if not words or words[0].startswith("#"):
                continue
            if words[0] == "FIELDS":
                fields = words[1:]
            elif words[0] == "SIZE":
                sizes = [int(w) for w in words[1:]]
            elif words[0] == "TYPE":
                types = words[1:]
            elif words[0] == "POINTS":
                points = int(words[1])
            elif words[0] == "DATA":
                if words[1] != "binary":
                    raise ValueError(f"{path}: only binary PCD is read here")
                break
        if not all(t == "F" for t in types) or not all(s == 4 for s in sizes):
            raise ValueError(f"{path}: expected float32 fields")
        data = np.fromfile(f, dtype=np.float32, count=points * len(fields)).reshape(-1, len(fields))
    step = max(1, data.shape[0] // max_points)
    idx = [fields.index(c) for c in ("x", "y", "z")]
    return data[::step, idx]


def plot_errors_over_time(series, out_path):
    fig, (ax_h, ax_yaw) = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True)
    for name, e in series:
        ax_h.plot(e["t"], e["horizontal"], lw=0.8, label=name, color=colour(name))
        ax_yaw.plot(e["t"], e["eyaw_deg"], lw=0.8, label=name, color=colour(name))
        alarms = e["alarm"] > 0.5
        if alarms.any() and name != "gnss":
            ax_h.plot(e["t"][alarms], e["horizontal"][alarms], "x", ms=3, color=colour(name))
    ax_h.set_yscale("log")
    ax_h.set_ylim(1e-3, None)
    ax_h.set_ylabel("horizontal error [m] (log)")
    ax_h.axhline(0.3, color="k", lw=0.6, ls="--")
    ax_h.axhline(1.0, color="r", lw=0.6, ls=":")
    ax_h.set_title("Errors over time (x: divergence alarm up; -- 0.3 m target, .. 1 m divergence)")
    ax_h.legend(ncol=6, fontsize=8, loc="upper right")
    ax_yaw.set_ylabel("yaw error [deg]")
    ax_yaw.set_xlabel("time [s]")
    ax_yaw.set_ylim(-5, 5)
    for ax in (ax_h, ax_yaw):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_path, dpi=110)
    plt.close(fig)


def plot_boxplots(series, out_path):
    names = [n for n, _ in series]
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.2))
    for ax, key, label in zip(axes, ("ex", "ey", "eyaw_deg"), ("x error [m]", "y error [m]", "yaw error [deg]")):
        data = [e[key] for _, e in series]
        bp = ax.boxplot(data, labels=names, showfliers=True, flierprops={"markersize": 1.5, "alpha": 0.4},
                        patch_artist=True, whis=(1, 99))
        for patch, n in zip(bp["boxes"], names):
            patch.set_facecolor(colour(n) or "#cccccc")
            patch.set_alpha(0.6)
        ax.set_title(label + " (whiskers 1-99 %)")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.grid(alpha=0.3, axis="y")
        ax.tick_params(axis="x", rotation=30)
    # Centimetre methods and metre methods on one axis: linear within ±1 cm
    # (±0.1°), logarithmic beyond, so neither is flattened.
    for ax, key in zip(axes, ("ex", "ey", "eyaw_deg")):
        ax.set_yscale("symlog", linthresh=0.01 if key != "eyaw_deg" else 0.1)
    fig.tight_layout()
    fig.savefig(out_path, dpi=110)
    plt.close(fig)


def plot_trajectory_map(series, dataset, out_path):
    fig, ax = plt.subplots(figsize=(10, 9))
    if dataset and os.path.exists(os.path.join(dataset, "prior_map.pcd")):
        xyz = read_pcd_xyz(os.path.join(dataset, "prior_map.pcd"))
        # Structures above the ground, seen from above (ground points would fill the plot).
        above = (xyz[:, 2] > 0.8) & (xyz[:, 2] < 6.0)
        ax.scatter(xyz[above, 0], xyz[above, 1], s=0.05, c="#b0b0b0", marker=".", linewidths=0, rasterized=True)
    truth_drawn = False
    for name, e in series:
        if "gt_x" not in e:
            continue
        if not truth_drawn:
            ax.plot(e["gt_x"], e["gt_y"], color="k", lw=1.6, label="ground truth")
            truth_drawn = True
        if name == "ndt++":
            continue
        ax.plot(e["x"], e["y"], lw=0.7, color=colour(name), label=name, alpha=0.8)
    for name, e in series:
        if name == "ndt++" and "x" in e:
            sc = ax.scatter(e["x"], e["y"], c=np.clip(e["horizontal"], 0, 0.3), s=2, cmap="viridis",
                            vmin=0, vmax=0.3, label="ndt++ (colour: error)")
            fig.colorbar(sc, ax=ax, shrink=0.6, label="ndt++ horizontal error [m]")
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title("Trajectories over the prior map (structures 0.8-6 m above ground)")
    ax.legend(fontsize=8, loc="best", markerscale=4)
    ax.grid(alpha=0.2)
    fig.tight_layout()
    fig.savefig(out_path, dpi=110)
    plt.close(fig)


def plot_gnss_histogram(report_dir, summary, out_path):
    path = os.path.join(report_dir, "gnss_histogram.csv")
    if not os.path.exists(path):
        return False
    starts, counts = [], []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            starts.append(float(r["bin_start_m"]))
            counts.append(int(r["count"]))
    if not counts:
        return False
    width = starts[1] - starts[0] if len(starts) > 1 else 0.1
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.bar(starts, counts, width=width * 0.95, align="edge", color=METHOD_COLOURS["gnss"])
    g = summary.get("gnss_receiver") or {}
    if g:
        ax.set_title("GNSS horizontal error: mean x %.2f m, y %.2f m, RMSE %.2f m (%d fixes)"
                     % (g["x_m"]["mean"], g["y_m"]["mean"], g["horizontal_m"]["rmse"], g["fixes"]), fontsize=10)
    ax.set_xlabel("horizontal error [m] (last bin open)")
    ax.set_ylabel("fixes")
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(out_path, dpi=110)
    plt.close(fig)
    return True


def plot_report(report_dir, dataset=None, out_dir=None):
    out_dir = out_dir or report_dir
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(report_dir, "summary.json")) as f:
        summary = json.load(f)
    dataset = dataset or summary.get("dataset")
    series = []
    for t in summary.get("trajectories", []):
        path = os.path.join(report_dir, "errors_" + safe_name(t["name"]) + ".csv")
        if os.path.exists(path):
            e = read_errors(path)
            if e:
                series.append((t["name"], e))
    series.sort(key=lambda s: method_sort_key(s[0]))
    written = []
    if series:
        plot_errors_over_time(series, os.path.join(out_dir, "errors_over_time.png"))
        plot_boxplots(series, os.path.join(out_dir, "boxplots.png"))
        plot_trajectory_map(series, dataset, os.path.join(out_dir, "trajectory_map.png"))
        written += ["errors_over_time.png", "boxplots.png", "trajectory_map.png"]
    if plot_gnss_histogram(report_dir, summary, os.path.join(out_dir, "gnss_histogram.png")):
        written.append("gnss_histogram.png")
    return [os.path.join(out_dir, w) for w in written]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("report", help="directory written by `fleetmap eval --out`")
    p.add_argument("--dataset", help="dataset directory (default: the one named in summary.json)")
    p.add_argument("--out", help="where to write the PNGs (default: the report directory)")
    a = p.parse_args()
    try:
        for path in plot_report(a.report, a.dataset, a.out):
            print(path)
    except (OSError, ValueError, KeyError) as err:
        print(f"plot_report: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

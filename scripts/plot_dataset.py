#!/usr/bin/python3
# Plots what `rsp-eval --dataset ... --out-dir DIR` wrote: for each run NAME, NAME_map.png
# (ground truth or GPS, SLAM and dead-reckoning trajectories with estimated and true landmarks,
# as in the paper's Figs. 11-14) and NAME_error.png (position error over time).
# Needs Debian's python3-matplotlib (scripts/setup.sh installs it).
#   usage: plot_dataset.py DIR NAME [NAME ...]
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def read(path):
    try:
        with open(path) as f:
            return list(csv.DictReader(f))
    except FileNotFoundError:
        return []


def column(rows, key):
    return [float(r[key]) for r in rows]


def plot_run(folder, name):
    base = f"{folder}/{name}"
    slam = read(base + "_trajectory.csv")
    dead = read(base + "_dead_reckoning.csv")
    truth = read(base + "_truth.csv")
    landmarks = read(base + "_map.csv")
    true_landmarks = read(base + "_landmark_truth.csv")
    errors = read(base + "_errors.csv")

    fig, ax = plt.subplots(figsize=(9, 8))
    truth_label = "Vicon" if true_landmarks else "GPS"
    if truth:
        ax.plot(column(truth, "x"), column(truth, "y"), ".", ms=1.5, color="0.55",
                label=truth_label)
    if dead:
        ax.plot(column(dead, "ref_x"), column(dead, "ref_y"), "-", lw=0.8, color="tab:orange",
                label="dead reckoning")
    ax.plot(column(slam, "ref_x"), column(slam, "ref_y"), "-", lw=1.0, color="tab:blue",
            label="SLAM")
    confirmed = [r for r in landmarks if r["status"] == "confirmed"]
    ax.plot(column(confirmed, "x"), column(confirmed, "y"), "+", ms=6, color="tab:red",
            label=f"landmarks, estimated ({len(confirmed)})")
    if true_landmarks:
        ax.plot(column(true_landmarks, "x"), column(true_landmarks, "y"), "o", mfc="none", ms=8,
                color="k", label="landmarks, true")
    # Dead reckoning may leave the area by far: keep the view on the truth and the estimate.
    xs = column(slam, "ref_x") + (column(truth, "x") if truth else [])
    ys = column(slam, "ref_y") + (column(truth, "y") if truth else [])
    pad = 0.05 * max(max(xs) - min(xs), max(ys) - min(ys))
    ax.set_xlim(min(xs) - pad, max(xs) + pad)
    ax.set_ylim(min(ys) - pad, max(ys) + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{name}: trajectories and map")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(base + "_map.png", dpi=120)
    plt.close(fig)

    if errors:
        fig, ax = plt.subplots(figsize=(9, 4))
        t = column(errors, "time_s")
        ax.plot(t, column(errors, "slam_error_m"), lw=0.8, label="SLAM")
        ax.plot(t, column(errors, "dead_reckoning_error_m"), lw=0.8, label="dead reckoning")
        ax.set_yscale("log")
        ax.set_xlabel("robot time (s)")
        ax.set_ylabel(f"position error vs {truth_label} (m)")
        ax.set_title(f"{name}: error over time")
        ax.grid(True, which="both", lw=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(base + "_error.png", dpi=120)
        plt.close(fig)
    print(f"plot_dataset: wrote {base}_map.png and {base}_error.png")


def main():
    if len(sys.argv) < 3:
        sys.exit("usage: plot_dataset.py DIR NAME [NAME ...]")
    for name in sys.argv[2:]:
        plot_run(sys.argv[1], name)


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Crosslink counts over fixed windows of time, to tell a kinetic scheme from a run length
(issue 14, items 3 and 4; scheme-length-16.toml).

For each point given as SWEEP_DIR:POINT (the point index of the sweep's points.csv), reads the
time series of its finished replicas (runs/pPPPP-rRR/timeseries.csv with a summary.json) and
prints, in markdown, for every window t0–t1 (τ0) that the runs cover: x, N_pp and N_pb, each the
mean over the window's samples of a replica, then the mean over replicas ± the error of their
scatter (± – with one replica). A sample at time t belongs to the window t0 < t ≤ t1.

Standard library only. Usage:
    python3 windows.py --windows 1000-2000,8000-10000 SWEEP_DIR:POINT [SWEEP_DIR:POINT ...]
"""
import csv
import glob
import math
import os
import sys
import tomllib

import studyio


def replicas(sweep, point):
    """The finished runs of a point: the first one's config (the replicas differ only in their
    seed) and each run's time series rows; (None, []) when none has finished."""
    runs = [run for run in sorted(glob.glob(os.path.join(sweep, "runs", f"p{point:04d}-r*")))
            if os.path.exists(os.path.join(run, "summary.json"))]
    if not runs:
        return None, []
    cfg = tomllib.load(open(os.path.join(runs[0], "config.toml"), "rb"))
    return cfg, [list(csv.DictReader(open(os.path.join(run, "timeseries.csv")))) for run in runs]


def mean_err(values):
    """The mean of `values` and the error of their scatter (None with fewer than two)."""
    m = sum(values) / len(values)
    if len(values) < 2:
        return m, None
    return m, math.sqrt(sum((v - m) ** 2 for v in values) / (len(values) - 1) / len(values))


def main():
    args = sys.argv[1:]
    if "--windows" not in args or args.index("--windows") + 1 >= len(args):
        sys.exit("usage: python3 windows.py --windows T0-T1[,T0-T1 ...] SWEEP_DIR:POINT [SWEEP_DIR:POINT ...]")
    i = args.index("--windows")
    windows = [tuple(float(t) for t in w.split("-")) for w in args[i + 1].split(",")]
    points = args[:i] + args[i + 2 :]
    print("| point | scheme, E_e,pp, E_e,pb, r | replicas | window (τ0) | x | N_pp | N_pb |")
    print("|---|---|---|---|---|---|---|")
    for spec in points:
        sweep, point = spec.rsplit(":", 1)
        cfg, runs = replicas(sweep, int(point))
        if not runs:
            print(f"| {spec} | no finished replica |  |  |  |  |  |")
            continue
        cl = cfg["crosslinks"]
        what = f"{cl['scheme']}, {cl['e_pp']:g}, {cl['e_pb']:g}, {cfg['bacteria']['sticky_fraction']:g}"
        for t0, t1 in windows:
            means = {name: [] for name in ("x", "n_pp", "n_pb")}
            for rows in runs:
                inside = [r for r in rows if t0 < float(r["time"]) <= t1]
                if not inside or float(rows[-1]["time"]) < t1:
                    break
                for name in means:
                    means[name].append(sum(float(r[name]) for r in inside) / len(inside))
            else:
                cells = []
                for name, digits in (("x", 3), ("n_pp", 1), ("n_pb", 1)):
                    m, e = mean_err(means[name])
                    cells.append(f"{m:.{digits}f} ± {e:.{digits}f}" if e is not None else f"{m:.{digits}f} ± –")
                print(f"| {spec} | {what} | {len(runs)} | {t0:g}–{t1:g} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    studyio.run(main)

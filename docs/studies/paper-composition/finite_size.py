#!/usr/bin/env python3
"""Finite-size table of the paper-composition study (issue 14, item 3), from the sweep directories
size-12, size-16, size-20 (each `biofilm sweep size-L.toml --out size-L`).

Per run, from its timeseries.csv (one row every 2 tau0):
  * plateau: the mean of N_pp, N_pb and x over the second half of the run (t > T/2), with the
    standard error from 10 blocks of that half (blocks of 50 tau0 at T = 1000);
  * drift: the mean of the third quarter minus that of the fourth, over its combined error: a
    plateau that still moves shows here;
  * t_steady: the later of the first times at which the 20-tau0 moving averages of N_pp and of
    N_pb come within one standard deviation of their own fluctuation over the second half (at
    least 0.5 crosslinks) of the plateau: the time the relaxation from the empty network takes.
    A run counts as steady when t_steady <= T/2 (the plateau window lies after it) and
    |drift| < 3 for N_pp and N_pb.
Per (box, r): replica means with the standard error of the replicas' scatter (4 replicas), and the
counts per linker (N / polymer beads). Between boxes: z = difference / combined error of x.

Standard library only. Usage: python3 finite_size.py DIR [DIR ...] > finite-size.md
"""
import csv
import json
import math
import os
import sys

import studyio


def mean(v):
    return sum(v) / len(v)


def sem(v):
    if len(v) < 2:
        return float("nan")
    m = mean(v)
    return math.sqrt(sum((a - m) ** 2 for a in v) / (len(v) - 1) / len(v))


def block_error(v, blocks=10):
    n = len(v) // blocks
    if n == 0:
        return float("nan")
    return sem([mean(v[k * n:(k + 1) * n]) for k in range(blocks)])


def run_table(run_dir):
    rows = list(csv.DictReader(open(os.path.join(run_dir, "timeseries.csv"))))
    t = [float(r["time"]) for r in rows]
    series = {k: [float(r[k]) for r in rows] for k in ("n_pp", "n_pb", "x")}
    end = t[-1]
    half = [i for i, s in enumerate(t) if s > end / 2]
    q3 = [i for i in half if t[i] <= 3 * end / 4]
    q4 = [i for i in half if t[i] > 3 * end / 4]
    out = {"end": end}
    for k, v in series.items():
        h = [v[i] for i in half]
        out[k] = (mean(h), block_error(h))
        a, b = [v[i] for i in q3], [v[i] for i in q4]
        err = math.hypot(block_error(a, 5), block_error(b, 5))
        out[k + "_drift"] = (mean(b) - mean(a)) / err if err > 0 else 0.0
    # Time to the steady state.
    dt = t[1] - t[0]
    w = max(1, int(round(20.0 / dt)))
    t_steady = 0.0
    for k in ("n_pp", "n_pb"):
        v = series[k]
        avg = [mean(v[i - w + 1:i + 1]) for i in range(w - 1, len(v))]
        times = t[w - 1:]
        late = [a for a, s in zip(avg, times) if s > end / 2]
        p = mean(late)
        tol = max(math.sqrt(mean([(a - p) ** 2 for a in late])), 0.5)
        ts = next((s for a, s in zip(avg, times) if abs(a - p) <= tol), end)
        t_steady = max(t_steady, ts)
    out["t_steady"] = t_steady
    out["steady"] = t_steady <= end / 2 and all(abs(out[k + "_drift"]) < 3 for k in ("n_pp", "n_pb"))
    return out


def sweep(dir_):
    base = json.load(open(os.path.join(dir_, "version.json")))  # noqa: F841 (checks it is a sweep dir)
    results = list(csv.DictReader(open(os.path.join(dir_, "results.csv"))))
    linkers = None
    box = None
    for line in open(os.path.join(dir_, "base.toml")):
        s = line.split("#")[0].strip()
        if s.startswith("length =") and box is None:
            box = float(s.split("=")[1])
    cfg = open(os.path.join(dir_, "base.toml")).read()
    sec = cfg[cfg.index("[polymers]"):]
    chains = int(sec.split("chains =")[1].split()[0])
    length = int(sec.split("length =")[1].split()[0])
    linkers = chains * length
    points = {}
    for r in results:
        run = os.path.join(dir_, "runs", "p%04d-r%02d" % (int(r["point"]), int(r["replica"])))
        key = (r.get("case", ""), float(r["r"]))
        points.setdefault(key, []).append(run_table(run))
    return box, chains, linkers, points


def fmt(m, e, d=3):
    return f"{m:.{d}f} ± {e:.{d}f}"


def main(dirs):
    table = {}
    print("| box | chains | case | r | x | y | N_pp / linker | N_pb / linker | steady runs | t_steady (τ0) per replica |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for d in dirs:
        box, chains, linkers, points = sweep(d)
        for case, r in sorted(points):
            runs = points[(case, r)]
            xs = [u["x"][0] for u in runs]
            pp = [u["n_pp"][0] / linkers for u in runs]
            pb = [u["n_pb"][0] / linkers for u in runs]
            table[(box, case, r)] = (mean(xs), sem(xs))
            steady = sum(u["steady"] for u in runs)
            ts = ", ".join(f"{u['t_steady']:.0f}" for u in runs)
            print(
                f"| {box:.2f} | {chains} | {case or '–'} | {r} | {fmt(mean(xs), sem(xs))} | {fmt(1 - mean(xs), sem(xs))} | "
                f"{fmt(mean(pp), sem(pp), 4)} | {fmt(mean(pb), sem(pb), 4)} | {steady}/{len(runs)} | {ts} |"
            )
    # Neighbouring boxes at equal case and r; cases against each other at equal box and r.
    print()
    print("| r | compared | Δx | z |")
    print("|---|---|---|---|")
    keys = sorted(table)
    for (ba, ca, ra) in keys:
        for (bb, cb, rb) in keys:
            same_case_next_box = ca == cb and ra == rb and bb > ba and not any(
                ca == c and ra == r and ba < b < bb for (b, c, r) in keys
            )
            same_box_other_case = ba == bb and ra == rb and ca < cb
            if same_case_next_box or same_box_other_case:
                (xa, ea), (xb, eb) = table[(ba, ca, ra)], table[(bb, cb, rb)]
                e = math.hypot(ea, eb)
                what = f"box {ba:.2f} → {bb:.2f}" if same_case_next_box else f"{ca} → {cb}"
                print(f"| {ra} | {what} | {xb - xa:+.3f} | {(xb - xa) / e:+.2f} |")


if __name__ == "__main__":
    studyio.run(main, sys.argv[1:])

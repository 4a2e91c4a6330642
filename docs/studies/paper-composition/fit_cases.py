#!/usr/bin/env python3
"""Two-channel fits of a paper-composition scan, case by case (issue 14, items 4 and 5).

A sweep's points.csv mixes its cases (K_CL and bond kind for the Fig. 2 scan); `biofilm fit
two-channel` fits one x(r) at a time. This script writes each case's complete points (all
replicas finished) to DIR/fits/case-K.csv (columns r, x, x_err, e_pp, e_pb), runs

    biofilm fit two-channel DIR/fits/case-K.csv --bootstrap 1000 --plot DIR/fits/case-K.svg

on it and on its r < 1 points alone (where the r0 = 1 model need not give x = 0), keeps the JSON
beside the tables, and prints a markdown table: α, β (and r0) with their 95 % profile-likelihood
intervals, χ²/dof, the crossover r* (x = 1/2) and ΔAIC = AIC(r0 = 1) − AIC(free r0).

A case the fit refuses (a point whose replicas all give the same x, so that it has no error) gets
one row saying why. A second table checks the r0 = 1 fit on r < 1 against its weights: the
fit with each r left out in turn, and the fit with one common error in the log-odds
(energies.py's `point`, `leave_one_out` and `equal_weight_fit`). Standard library only (with energies.py
beside it). Usage: python3 fit_cases.py DIR [BIOFILM_BINARY]
"""
import csv
import json
import os
import subprocess
import sys

import studyio
from energies import equal_weight_fit, leave_one_out, point


def main():
    out = sys.argv[1]
    exe = sys.argv[2] if len(sys.argv) > 2 else "biofilm"
    rows = list(csv.DictReader(open(os.path.join(out, "points.csv"))))
    replicas = max(int(r["replicas"] or 0) for r in rows)
    fits = os.path.join(out, "fits")
    os.makedirs(fits, exist_ok=True)
    print("| K_CL | bond | points | r used | model | α | β | r0 | χ²/dof | r* | ΔAIC (r0 = 1 − free) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    cases = []
    for case in sorted({r["case"] for r in rows}, key=int):
        points = [r for r in rows if r["case"] == case and int(r["replicas"] or 0) == replicas]
        if len(points) < 4:
            continue
        cases.append(points)
        for tag, keep in (("all", lambda r: True), ("below-one", lambda r: float(r["r"]) < 1.0)):
            table = os.path.join(fits, f"case-{case}-{tag}.csv")
            with open(table, "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(["r", "x", "x_err", "e_pp", "e_pb"])
                for r in filter(keep, points):
                    w.writerow([r["r"], r["x"], r["x_err"], r["e_pp"], r["e_pb"]])
            args = [exe, "fit", "two-channel", table, "--bootstrap", "1000"]
            if tag == "all":
                args += ["--plot", os.path.join(fits, f"case-{case}.svg")]
            run = subprocess.run(args, capture_output=True, text=True)
            if run.returncode != 0:
                # A case the fit refuses (e.g. every replica at x = 1, so no error to weigh
                # by): one row saying why, and the next case.
                why = run.stderr.strip().splitlines()[-1] if run.stderr.strip() else "failed"
                used = "all" if tag == "all" else "r < 1"
                print(f"| {float(points[0]['k_cl']):g} | {points[0]['bond']} | {len(points)} | {used} | not fitted: {why} |  |  |  |  |  |  |")
                continue
            text = run.stdout
            with open(table.replace(".csv", ".json"), "w") as f:
                f.write(text)
            fit = json.loads(text)["fit"]
            used = "all" if tag == "all" else "r < 1"
            for variant in ("r0_one", "free_r0"):
                v = fit[variant]
                p = {q["name"]: q for q in v["parameters"]}
                ci = lambda n: f"{p[n]['value']:.2f} [{p[n]['ci95_profile'][0]:.2f}, {p[n]['ci95_profile'][1]:.2f}]" if n in p else "1"
                cross = v.get("crossovers") or []
                star = f"{cross[0]['r_star']:.3f}" if cross and isinstance(cross[0], dict) and "r_star" in cross[0] else "–"
                daic = f"{fit['comparison']['delta_aic']:+.1f}" if variant == "free_r0" else ""
                print(
                    f"| {float(points[0]['k_cl']):g} | {points[0]['bond']} | {len(points)} | {used} | {variant} | "
                    f"{ci('alpha')} | {ci('beta')} | {ci('r0')} | {v['chi2_per_dof']:.2f} ({v['dof']}) | {star} | {daic} |"
                )
    print()
    print("r0 = 1 on r < 1, against its weights: each r left out (α, β; χ²/dof), and one common error in")
    print("the log-odds (least squares in logit x, 95 % t intervals from the residuals):")
    print()
    print("| K_CL | bond | left out: r → α, β; χ²/dof | equal weights: α | β | residuals in logit x, by r |")
    print("|---|---|---|---|---|---|")
    for points in cases:
        below = [point(r, out, out) for r in points if 0.0 < float(r["r"]) < 1.0]
        head = f"| {float(points[0]['k_cl']):g} | {points[0]['bond']} | "
        if any(p["x_err"] <= 0.0 for p in below):
            print(head + "not fitted: a point without error (its replicas all give the same x) |  |  |  |")
            continue
        loo = "; ".join(f"{r:g} → {cell}" for r, cell in leave_one_out(below, exe))
        eq = equal_weight_fit(below)
        if eq is None:
            print(head + loo + " | no log-odds (an x of 0 or 1) |  |  |")
            continue
        alpha, da, beta, db, res, sd = eq
        print(head + loo + f" | {alpha:.2f} ± {da:.2f} | {beta:.2f} ± {db:.2f} | "
              + ", ".join(f"{e:+.2f}" for e in res) + f" (sd {sd:.2f}, {len(res) - 2} dof) |")


if __name__ == "__main__":
    studyio.run(main)

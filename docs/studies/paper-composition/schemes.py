#!/usr/bin/env python3
"""The paper's kinetic scheme against the SSA at the paper's composition (issue 14, item 4).

The paper-scheme sweeps (fig2-paper-16, fig2-paper-16b, fig3-paper-16: one event per window of
τ_G = 2 τ0, K_CL = 30, harmonic bond, E_a = 4) repeat points of the SSA scans (fig2-ssa-16's
K_CL = 30 harmonic case, fig3-ssa-16) with other seeds. This script matches each paper-scheme
point to the SSA point of the same E_e,pp, E_e,pb and r, and prints in markdown:

1. Point by point: x, N_pp and N_pb under each scheme (replica mean ± the error of their
   scatter, the replicas steady by their own test), z = (paper − ssa) / the combined error, and
   the share of breaks that were forced (a crosslink pulled past R_max; irreversible) per
   channel, summed over the replicas' summary.json.
2. The claim that a common E_e cancels from x(r), under each scheme: at each r with two or more
   common energies, χ² about their weighted mean (n − 1 degrees of freedom) and its p-value.
3. Two-channel fits of x(r) at E_e,pp = E_e,pb = 4 under each scheme on the same r (those the
   paper scheme has): r0 = 1 (`biofilm fit two-channel --r0-fixed`) and, with four r or more,
   r0 free as well; α, β (r0) with 95 % profile intervals, their errors scaled by √(χ²/dof)
   and χ²/dof, and (r0 = 1 only) the schemes' difference in units of the scaled errors. Tables,
   JSON and a PNG of data and curves are written to FIRST_PAPER_DIR/fits/scheme-{paper,ssa}*,
   named "-with-DIR" for each further PAPER_DIR that gives a fitted point and "-also-DIR" for
   each --ssa-also. Then the r0 = 1 fits with each r left out in turn (which points the
   exponents rest on; with four r or more), and once more with one common error in the
   log-odds: the check that α and β do not hinge on the two-replica errors of single points
   (the replicas' scatter in logit x is 0.2–0.7 at most points, so one common error is the
   plainer model of it).

`--ssa-also DIR` (repeatable) takes the SSA's point from DIR where DIR has one of the same E_e,pp,
E_e,pb and r (K_CL = 30, harmonic bond): the SSA run as long as the paper-scheme runs
(scheme-length-16, scheme-length-16b), in place of the scans' shorter runs. The point table names
the sweep each SSA point came from.

Only points whose replicas all finished are used. Standard library only (with energies.py beside
it). Usage: python3 schemes.py SSA_FIG2 SSA_FIG3 PAPER_DIR [PAPER_DIR ...] [--ssa-also DIR ...]
[--exe BIOFILM_BINARY]
"""
import csv
import json
import math
import os
import sys

import studyio
from energies import (chi2_sf, complete, equal_weight_fit, fit_table, leave_one_out, point, variant_cells,
                      weighted_chi2)


def study_name(study):
    """A sweep directory's name, as the tables and fit files give it."""
    return os.path.basename(os.path.normpath(study))


def load(study, keep=lambda row: True):
    """The complete points of a sweep directory that `keep` accepts, each with its forced-break
    counts per channel summed over its replicas."""
    points = []
    for row in complete(list(csv.DictReader(open(os.path.join(study, "points.csv"))))):
        if not keep(row):
            continue
        p = point(row, study, study)
        p["study"] = study_name(study)
        for c in ("pp", "pb"):
            p[f"forced_{c}"] = p[f"ended_{c}"] = 0
        for rep in range(p["replicas"]):
            summary = os.path.join(study, "runs", f"p{int(row['point']):04d}-r{rep:02d}", "summary.json")
            s = json.load(open(summary))
            for c in ("pp", "pb"):
                p[f"forced_{c}"] += s[f"events_{c}"]["forced"]
                p[f"ended_{c}"] += s[f"events_{c}"]["forced"] + s[f"events_{c}"]["broken"]
        points.append(p)
    return points


def key(p):
    return (p["e_pp"], p["e_pb"], p["r"])


def z(a, b, name):
    err = math.hypot(a[f"{name}_err"], b[f"{name}_err"])
    return (a[name] - b[name]) / err if err > 0 else float("nan")


def cell(p, name, digits):
    return f"{p[name]:.{digits}f} ± {p[name + '_err']:.{digits}f}"


def forced(p):
    return ", ".join(f"{p[f'forced_{c}'] / p[f'ended_{c}']:.0%}" if p[f"ended_{c}"] else "–" for c in ("pp", "pb"))


def main():
    args = sys.argv[1:]
    exe = studyio.take_option(args, "--exe", "biofilm")
    also = []
    while "--ssa-also" in args:
        i = args.index("--ssa-also")
        also.append(args[i + 1])
        del args[i : i + 2]
    ssa_fig2, ssa_fig3, papers = args[0], args[1], args[2:]
    paper = [p for d in papers for p in load(d)]
    k30 = lambda r: float(r["k_cl"]) == 30 and r["bond"] == "harmonic"  # noqa: E731
    ssa = load(ssa_fig2, k30) + load(ssa_fig3) + [p for d in also for p in load(d, k30)]
    ssa_at = {key(p): p for p in ssa}  # a later sweep's point replaces an earlier one's
    pairs = [(p, ssa_at.get(key(p))) for p in sorted(paper, key=lambda p: (p["e_pp"] != 4, key(p)))]

    print("| E_e,pp | E_e,pb | r | x, paper | x, ssa | z | N_pp, paper | N_pp, ssa | z | N_pb, paper | N_pb, ssa | z "
          "| forced share of breaks p–p, p–b: paper (ssa) | ssa from |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for p, s in pairs:
        head = f"| {p['e_pp']:g} | {p['e_pb']:g} | {p['r']:g} | {cell(p, 'x', 3)} ({p['steady']}/{p['replicas']}) |"
        if s is None:
            print(head + " no ssa point |  |  |  |  |  |  |  |  |  |")
            continue
        print(head + f" {cell(s, 'x', 3)} ({s['steady']}/{s['replicas']}) | {z(p, s, 'x'):+.1f} "
              f"| {cell(p, 'n_pp', 1)} | {cell(s, 'n_pp', 1)} | {z(p, s, 'n_pp'):+.1f} "
              f"| {cell(p, 'n_pb', 1)} | {cell(s, 'n_pb', 1)} | {z(p, s, 'n_pb'):+.1f} | {forced(p)} ({forced(s)}) | {s['study']} |")

    print()
    print("| scheme | r | common E_e compared | x at each | χ² (dof) | p |")
    print("|---|---|---|---|---|---|")
    for name, points in (("paper", paper), ("ssa", [s for _, s in pairs if s])):
        for r in sorted({p["r"] for p in points}):
            same = sorted((p for p in points if p["r"] == r and p["e_pp"] == p["e_pb"]), key=lambda p: p["e_pp"])
            if len(same) < 2:
                continue
            _, chi2 = weighted_chi2(same)
            energies = ", ".join(f"{p['e_pp']:g}" for p in same)
            xs = ", ".join(f"{p['x']:.3f}" for p in same)
            print(f"| {name} | {r:g} | {energies} | {xs} | {chi2:.1f} ({len(same) - 1}) | {chi2_sf(chi2, len(same) - 1):.2g} |")

    fits = os.path.join(papers[0], "fits")
    os.makedirs(fits, exist_ok=True)
    base = [(p, s) for p, s in pairs if p["e_pp"] == p["e_pb"] == 4 and s is not None]
    rs = sorted({p["r"] for p, _ in base})
    print()
    sources = ", ".join(f"{p['r']:g}: {s['study']}" for p, s in sorted(base, key=lambda b: b[0]["r"]))
    print(f"Two-channel fits at E_e = 4 on r = {', '.join(f'{r:g}' for r in rs)} (the SSA's points from {sources}):")
    print()
    print("| scheme | model | α | β | r0 | χ²/dof |")
    print("|---|---|---|---|---|---|")
    flags = ("--bootstrap", "0") + (() if len(rs) >= 4 else ("--r0-fixed",))
    fitted = {}
    # Fits from other inputs go to other files: each further paper-scheme sweep that gives a point
    # here adds "-with-DIR", each --ssa-also sweep "-also-DIR".
    used = {p["study"] for p, _ in base}
    suffix = "".join(f"-with-{study_name(d)}" for d in papers[1:] if study_name(d) in used)
    suffix += "".join(f"-also-{study_name(d)}" for d in also)
    schemes = (("paper", [p for p, _ in base]), ("ssa", [s for _, s in base]))
    for name, points in schemes:
        table = os.path.join(fits, f"scheme-{name}{suffix}.csv")
        fit, why = fit_table(table, points, exe, *flags, "--plot", table.replace(".csv", ".png"))
        if fit is None:
            print(f"| {name} | refused: {why} |  |  |  |  |")
            continue
        for v in ("r0_one", "free_r0"):
            if fit.get(v) is None:
                continue
            fitted[(name, v)] = {q["name"]: q for q in fit[v]["parameters"]}
            cells = variant_cells(fit[v], scaled=True)
            print(f"| {name} | {v} | " + " | ".join(cells) + f" | {fit[v]['chi2_per_dof']:.2f} ({fit[v]['dof']}) |")
    # The fits are poor (χ²/dof ≫ 1), so the difference is weighed with the errors scaled by
    # √(χ²/dof), the "± s" after each interval above.
    # With r0 free the Wald errors follow the linearised α–r0 valley and can exceed the profile
    # intervals many times over (see crates/analysis/src/fit.rs), so z is given for r0 = 1 only.
    if ("paper", "r0_one") in fitted and ("ssa", "r0_one") in fitted:
        diffs = []
        for q_name in fitted[("paper", "r0_one")]:
            a, b = fitted[("paper", "r0_one")][q_name], fitted[("ssa", "r0_one")][q_name]
            diffs.append(f"{q_name} {(a['value'] - b['value']) / math.hypot(a['stderr_scaled'], b['stderr_scaled']):+.1f}")
        print("| paper − ssa, z (scaled errors) | r0_one | " + " | ".join(diffs) + " |")
    if len(rs) >= 4:  # a two-parameter fit needs three r after one is left out
        print()
        print("The weighted r0 = 1 fits with one r left out at a time (α, β; χ²/dof):")
        print()
        print("| scheme | " + " | ".join(f"without r = {r:g}" for r in rs) + " |")
        print("|---|" + "---|" * len(rs))
        for name, points in schemes:
            print(f"| {name} | " + " | ".join(cell for _, cell in leave_one_out(points, exe)) + " |")
    print()
    print("The same r0 = 1 fits with one common error in the log-odds (least squares in logit x; "
          "95 % t intervals from the residuals):")
    print()
    print("| scheme | α | β | residuals in logit x, by r | their sd (dof) |")
    print("|---|---|---|---|---|")
    for name, points in schemes:
        fit = equal_weight_fit(points)
        if fit is None:
            print(f"| {name} | not fitted: under three r, or an x of 0 or 1 |  |  |  |")
            continue
        alpha, da, beta, db, res, sd = fit
        print(f"| {name} | {alpha:.2f} ± {da:.2f} | {beta:.2f} ± {db:.2f} | "
              + ", ".join(f"{e:+.2f}" for e in res) + f" | {sd:.2f} ({len(res) - 2}) |")

if __name__ == "__main__":
    studyio.run(main)

#!/usr/bin/env python3
"""The binding-energy scan at the paper's composition (issue 14, item 4; the paper's Fig. 3).

Reads the Fig. 3 sweep's points (FIG3/points.csv: E_e,pp = E_e,pb = 2, 6 and E_e,pp = 4 with
E_e,pb = 2, 6) and, for E_e,pp = E_e,pb = 4, the Fig. 2 sweep's K_CL = 30 harmonic points at the
same r (FIG2/points.csv: the same keys, other seeds). Only points whose replicas all finished
are used. It prints, in markdown:

1. x(r) for every energy pair (replica mean ± the error of their scatter, the replicas steady by
   their own test, and "drifts" where the point fails the drift test over its replicas,
   `steady_point` of points.csv).
2. The paper's claim that a common E_e cancels from x(r): at each r, the points with
   E_e,pp = E_e,pb are compared by χ² about their weighted mean (n − 1 degrees of freedom) with
   its p-value; and the largest pairwise difference in units of its error.
2b. Linker depletion: every polymer bead holds at most one crosslink, so by mass action (p–p
   needs two free polymer beads, p–b one and a free sticky bead) N_pp/N_pb moves with a common
   E_e as (free polymer beads)/(free sticky beads). For each common E_e against E_e = 4 at each
   r: the linkers taken (2 N_pp + N_pb of the polymer beads), the change of N_pp/N_pb that
   depletion alone predicts, the observed change (error from the four counts' errors), and
   their ratio: 1 where depletion explains the shift. The bead counts come from the points'
   first run's summary.json (`build`).
2c. The model's energy dependence alone: at fixed r the two-channel log-odds ln(x / (1 − x)) is
   E_e,pp − E_e,pb plus a function of r, so between two points at the same r that differ in one
   channel's energy it must change by exactly ΔE_e,pp − ΔE_e,pb, whatever α, β and r0 are. The
   observed change (error from the two x errors through d logit = dx / (x (1 − x))) against
   that.
3. The crossover r* (x = 1/2) of each energy pair, interpolated linearly in r between the two
   points that bracket it (none when x stays on one side of 1/2).
4. One two-channel fit over every point (`biofilm fit two-channel`, whose weights w = exp(E_e)
   carry the energies, so α, β and r0 are shared), and the r* it predicts for each energy pair
   from (r0 − r*)^α / r*^β = exp(E_e,pb − E_e,pp), with its 95 % bootstrap interval. The table,
   the fit's JSON and its plot are written to FIG3/fits/.

5. Each energy pair alone (the paper's Fig. 3(b), α against E_e): `biofilm fit two-channel
   --r0-fixed` on its points (three r leave one degree of freedom with r0 = 1), α and β with
   95 % profile intervals; tables and JSON in FIG3/fits/pair-*.

Standard library only. Usage: python3 energies.py FIG3 FIG2 [BIOFILM_BINARY]
"""
import csv
import json
import math
import os
import subprocess
import sys
import tempfile

import studyio


def chi2_sf(x, k):
    """P(χ²_k > x) for an integer number of degrees of freedom k ≥ 1."""
    h = x / 2.0
    if k % 2 == 0:
        term, total = 1.0, 1.0
        for i in range(1, k // 2):
            term *= h / i
            total += term
        return math.exp(-h) * total
    total = math.erfc(math.sqrt(h))
    term = math.sqrt(h) / math.gamma(1.5)
    for i in range((k - 1) // 2):
        total += math.exp(-h) * term
        term *= h / (i + 1.5)
    return total


def complete(rows):
    """The points whose replicas all finished."""
    full = max(int(r["replicas"] or 0) for r in rows)
    return [r for r in rows if int(r["replicas"] or 0) == full]


def point(r, source, study):
    build = json.load(open(os.path.join(study, "runs", f"p{int(r['point']):04d}-r00", "summary.json")))["build"]
    return {
        "n_pp": float(r["n_pp"]),
        "n_pp_err": float(r["n_pp_err"]),
        "n_pb": float(r["n_pb"]),
        "n_pb_err": float(r["n_pb_err"]),
        "polymer": build["n_polymer"],
        "sticky": build["n_sticky"],
        "r": float(r["r"]),
        "e_pp": float(r["e_pp"]),
        "e_pb": float(r["e_pb"]),
        "x": float(r["x"]),
        "x_err": float(r["x_err"]),
        "replicas": int(r["replicas"]),
        "steady": int(r["steady_replicas"] or 0),
        "drifts": r.get("steady_point") == "false",
        "source": source,
    }


def logit(x):
    """ln(x / (1 − x)): the two-channel model's log-odds, ln(w_pp / w_pb) + α ln(r0 − r) − β ln r."""
    return math.log(x / (1.0 - x))


# Student's t, 97.5 % quantile, by degrees of freedom (beyond 10, 1.96 + 2.4/dof, within 1 %).
T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262, 10: 2.228}


def equal_weight_fit(points):
    """α, β at r0 = 1 by least squares in the log-odds with one common error, logit x =
    α ln(1 − r) − β ln r at equal E_e: the check that the exponents do not hinge on the per-point
    errors, which with two replicas have one degree of freedom each. The common error is the
    residuals' (n − 2 degrees of freedom); returns (α, its 95 % t half-width, β, half-width, the
    residuals in order of r, the residual standard deviation), or None under three points or
    with an x of 0 or 1 (no log-odds)."""
    pts = sorted(points, key=lambda p: p["r"])
    if len(pts) < 3 or any(not 0.0 < p["x"] < 1.0 for p in pts):
        return None
    rows = [(math.log(1.0 - p["r"]), -math.log(p["r"]), logit(p["x"])) for p in pts]
    s11 = sum(a * a for a, _, _ in rows)
    s12 = sum(a * b for a, b, _ in rows)
    s22 = sum(b * b for _, b, _ in rows)
    t1 = sum(a * y for a, _, y in rows)
    t2 = sum(b * y for _, b, y in rows)
    det = s11 * s22 - s12 * s12
    alpha, beta = (s22 * t1 - s12 * t2) / det, (s11 * t2 - s12 * t1) / det
    res = [y - alpha * a - beta * b for a, b, y in rows]
    dof = len(pts) - 2
    sd = math.sqrt(sum(e * e for e in res) / dof)
    t = T975.get(dof, 1.96 + 2.4 / dof)
    return alpha, t * sd * math.sqrt(s22 / det), beta, t * sd * math.sqrt(s11 / det), res, sd


def crossover(points):
    """r where x crosses 1/2, interpolated linearly between the bracketing points, or None."""
    pts = sorted(points, key=lambda p: p["r"])
    for a, b in zip(pts, pts[1:]):
        if (a["x"] - 0.5) * (b["x"] - 0.5) <= 0 and a["x"] != b["x"]:
            return a["r"] + (0.5 - a["x"]) * (b["r"] - a["r"]) / (b["x"] - a["x"])
    return None


def main():
    fig3, fig2 = sys.argv[1], sys.argv[2]
    exe = sys.argv[3] if len(sys.argv) > 3 else "biofilm"
    points = [point(r, "fig3", fig3) for r in complete(list(csv.DictReader(open(os.path.join(fig3, "points.csv")))))]
    rs = sorted({p["r"] for p in points})
    for r in complete(list(csv.DictReader(open(os.path.join(fig2, "points.csv"))))):
        if float(r["k_cl"]) == 30 and r["bond"] == "harmonic" and float(r["r"]) in rs:
            points.append(point(r, "fig2", fig2))
    pairs = sorted({(p["e_pp"], p["e_pb"]) for p in points}, key=lambda e: (e[0] != e[1], e))
    at = {(p["e_pp"], p["e_pb"], p["r"]): p for p in points}

    print("| E_e,pp | E_e,pb | " + " | ".join(f"x(r = {r:g})" for r in rs) + " | from |")
    print("|---|---|" + "---|" * len(rs) + "---|")
    for e in pairs:
        cells = []
        for r in rs:
            p = at.get((e[0], e[1], r))
            drift = ", drifts" if p and p["drifts"] else ""
            cells.append(f"{p['x']:.3f} ± {p['x_err']:.3f} ({p['steady']}/{p['replicas']}{drift})" if p else "–")
        src = sorted({p["source"] for p in points if (p["e_pp"], p["e_pb"]) == e})
        print(f"| {e[0]:g} | {e[1]:g} | " + " | ".join(cells) + f" | {', '.join(src)} |")

    print()
    print("| r | common E_e compared | weighted mean x | χ² (dof) | p | largest pairwise |z| |")
    print("|---|---|---|---|---|---|")
    for r in rs:
        same = [at[(e[0], e[1], r)] for e in pairs if e[0] == e[1] and (e[0], e[1], r) in at]
        if len(same) < 2:
            continue
        mean, chi2 = weighted_chi2(same)
        zmax = max(
            abs(a["x"] - b["x"]) / math.hypot(a["x_err"], b["x_err"])
            for i, a in enumerate(same)
            for b in same[i + 1 :]
        )
        names = ", ".join(f"{p['e_pp']:g}" for p in same)
        print(f"| {r:g} | {names} | {mean:.3f} | {chi2:.1f} ({len(same) - 1}) | {chi2_sf(chi2, len(same) - 1):.2g} | {zmax:.1f} |")

    print()
    print("| r | E_e against 4 | linkers taken | depletion predicts | observed N_pp/N_pb change | observed / predicted |")
    print("|---|---|---|---|---|---|")
    for r in rs:
        ref = at.get((4.0, 4.0, r))
        for e in pairs:
            p = at.get((e[0], e[1], r))
            if e[0] != e[1] or e[0] == 4.0 or p is None or ref is None or min(p["n_pb"], ref["n_pb"]) <= 0:
                continue
            free = [q["polymer"] - 2 * q["n_pp"] - q["n_pb"] for q in (p, ref)]
            sites = [q["sticky"] - q["n_pb"] for q in (p, ref)]
            predicted = (free[0] / free[1]) / (sites[0] / sites[1])
            observed = (p["n_pp"] / p["n_pb"]) / (ref["n_pp"] / ref["n_pb"])
            rel = math.sqrt(sum((q[f"{k}_err"] / q[k]) ** 2 for q in (p, ref) for k in ("n_pp", "n_pb")))
            taken = " / ".join(f"{(q['polymer'] - f) / q['polymer']:.0%}" for q, f in zip((p, ref), free))
            print(f"| {r:g} | {e[0]:g} | {taken} | {predicted:.2f} | {observed:.2f} ± {observed * rel:.2f} "
                  f"| {observed / predicted:.2f} ± {observed / predicted * rel:.2f} |")

    print()
    print("| r | E_e,pp, E_e,pb: from → to | Δ logit x observed | model: ΔE_e,pp − ΔE_e,pb | z |")
    print("|---|---|---|---|---|")
    for r in rs:
        here = sorted((p for p in points if p["r"] == r), key=lambda p: (p["e_pp"], p["e_pb"]))
        for i, a in enumerate(here):
            for b in here[i + 1 :]:
                if (a["e_pp"] != b["e_pp"]) == (a["e_pb"] != b["e_pb"]):
                    continue  # only pairs that differ in one channel's energy
                if not all(0 < q["x"] < 1 and q["x_err"] > 0 for q in (a, b)):
                    continue
                observed = logit(b["x"]) - logit(a["x"])
                err = math.hypot(*(q["x_err"] / (q["x"] * (1 - q["x"])) for q in (a, b)))
                model = (b["e_pp"] - a["e_pp"]) - (b["e_pb"] - a["e_pb"])
                print(f"| {r:g} | {a['e_pp']:g}, {a['e_pb']:g} → {b['e_pp']:g}, {b['e_pb']:g} | "
                      f"{observed:+.2f} ± {err:.2f} | {model:+g} | {(observed - model) / err:+.1f} |")

    fits = os.path.join(fig3, "fits")
    os.makedirs(fits, exist_ok=True)
    table = os.path.join(fits, "all-energies.csv")
    fit, why = fit_table(table, points, exe, "--bootstrap", "1000", "--plot", table.replace(".csv", ".svg"))
    if fit is None:
        print(f"\nThe joint fit was refused: {why}")

    print()
    header = "| E_e,pp | E_e,pb | r* (interpolated) |"
    variants = ("r0_one", "free_r0") if fit else ()
    for v in variants:
        header += f" r* ({v} joint fit) |"
    print(header)
    print("|---|---|---|" + "---|" * len(variants))
    for e in pairs:
        rstar = crossover([p for p in points if (p["e_pp"], p["e_pb"]) == e])
        row = f"| {e[0]:g} | {e[1]:g} | {rstar:.3f} |" if rstar is not None else f"| {e[0]:g} | {e[1]:g} | none in range |"
        for v in variants:
            c = next((c for c in fit[v]["crossovers"] if (c["e_pp"], c["e_pb"]) == e), None)
            if c and c.get("r_star") is not None:
                lo, hi = (f"{b:.3f}" if b is not None else "–" for b in c["ci95_bootstrap"])
                row += f" {c['r_star']:.3f} [{lo}, {hi}] |"
            else:
                row += " none |"
        print(row)
    if fit:
        print()
        print("| model | α | β | r0 | χ²/dof |")
        print("|---|---|---|---|---|")
        for v in variants:
            cells = variant_cells(fit[v]) + [f"{fit[v]['chi2_per_dof']:.2f} ({fit[v]['dof']})"]
            print(f"| {v} | " + " | ".join(cells) + " |")
    per_pair_fits(points, fits, exe)


def fit_table(table, points, exe, *flags):
    """Writes `points` to the CSV `table` (r, x, x_err, e_pp, e_pb; by energies, then r) and runs
    `biofilm fit two-channel` on it with `flags`, keeping its JSON beside the table. Returns the
    fit, or None and why it was refused."""
    with open(table, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["r", "x", "x_err", "e_pp", "e_pb"])
        for p in sorted(points, key=lambda p: (p["e_pp"], p["e_pb"], p["r"])):
            w.writerow([p["r"], p["x"], p["x_err"], p["e_pp"], p["e_pb"]])
    run = subprocess.run([exe, "fit", "two-channel", table, *flags], capture_output=True, text=True)
    if run.returncode != 0:
        return None, run.stderr.strip().splitlines()[-1] if run.stderr.strip() else "failed"
    with open(table.replace(".csv", ".json"), "w") as f:
        f.write(run.stdout)
    return json.loads(run.stdout)["fit"], None


def leave_one_out(points, exe):
    """The r0 = 1 fit (`biofilm fit two-channel --r0-fixed`, in a temporary directory) with each r
    left out in turn: which points α and β rest on. Returns (r, cell) pairs in order of r, the
    cell "α, β; χ²/dof" or why the fit was refused."""
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for r in sorted({p["r"] for p in points}):
            rest = [p for p in points if p["r"] != r]
            fit, why = fit_table(os.path.join(tmp, "fit.csv"), rest, exe, "--bootstrap", "0", "--r0-fixed")
            if fit is None:
                out.append((r, f"refused: {why}"))
                continue
            q = {q["name"]: q["value"] for q in fit["r0_one"]["parameters"]}
            out.append((r, f"{q['alpha']:.2f}, {q['beta']:.2f}; {fit['r0_one']['chi2_per_dof']:.2f}"))
    return out


def interval_cell(q):
    """A fitted parameter as `value [low, high]` (its 95 % profile interval; – where open)."""
    lo, hi = (f"{b:.2f}" if b is not None else "–" for b in q["ci95_profile"])
    return f"{q['value']:.2f} [{lo}, {hi}]"


def variant_cells(variant, scaled=False):
    """α, β and r0 of one fitted variant as interval cells ("1" for the fixed r0); with `scaled`,
    each followed by its error scaled by √(χ²/dof)."""
    cells = []
    for name in ("alpha", "beta", "r0"):
        q = next((q for q in variant["parameters"] if q["name"] == name), None)
        if q is None:
            cells.append("1")
        else:
            cells.append(interval_cell(q) + (f" ± {q['stderr_scaled']:.2f}" if scaled else ""))
    return cells


def weighted_chi2(points):
    """The x-error-weighted mean of `points`' x and their χ² about it (n − 1 degrees of freedom)."""
    w = [1.0 / p["x_err"] ** 2 for p in points]
    mean = sum(wi * p["x"] for wi, p in zip(w, points)) / sum(w)
    return mean, sum(((p["x"] - mean) / p["x_err"]) ** 2 for p in points)


def per_pair_fits(points, fits, exe):
    """The paper's Fig. 3(b): α and β of each energy pair alone (r0 = 1; three r leave one degree
    of freedom), with 95 % profile-likelihood intervals."""
    print()
    print("| E_e,pp | E_e,pb | α (r0 = 1) | β (r0 = 1) | χ²/dof |")
    print("|---|---|---|---|---|")
    for e in sorted({(p["e_pp"], p["e_pb"]) for p in points}, key=lambda e: (e[0] != e[1], e)):
        mine = [p for p in points if (p["e_pp"], p["e_pb"]) == e]
        fit, why = fit_table(os.path.join(fits, f"pair-{e[0]:g}-{e[1]:g}.csv"), mine, exe, "--r0-fixed", "--bootstrap", "0")
        if fit is None:
            print(f"| {e[0]:g} | {e[1]:g} | refused: {why} | | |")
            continue
        fit = fit["r0_one"]
        cells = [interval_cell(next(q for q in fit["parameters"] if q["name"] == name)) for name in ("alpha", "beta")]
        print(f"| {e[0]:g} | {e[1]:g} | " + " | ".join(cells) + f" | {fit['chi2_per_dof']:.2f} ({fit['dof']}) |")


if __name__ == "__main__":
    studyio.run(main)

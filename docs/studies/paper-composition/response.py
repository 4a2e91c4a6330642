#!/usr/bin/env python3
"""The fluctuation–response test of the p–b binding energy (issue 14, items 4–5).

Where the crosslink kinetics keeps detailed balance, the stationary state weighs every p–b
crosslink by exp(E_e,pb − U(l)) (U the bond energy K (l − l0)², energies in kBT), so

    d ln⟨N_pb⟩ / dE_e,pb = Var(N_pb) / ⟨N_pb⟩ = F        (the Fano factor of N_pb)

holds exactly, whatever the crosslinks do to the chains. Two things follow. (a) The slope of
ln N_pb between runs at neighbouring energies must equal the Fano factor measured inside them:
a test of the whole coupled kinetics and dynamics, not of one crosslink at a fixed distance.
(b) Independent binding sites give F = Σ p(1 − p) / Σ p ≤ 1; F > 1 needs positively correlated
binding, which is what makes N_pb move faster with E_e,pb than the single-bond weight exp(E_e).

It reads every point with E_e,pp = 4, K_CL = 30, the harmonic bond, the SSA and E_a = 4 from
the sweep directories given (the Fig. 3 scan's E_e,pb = 2 and 6, the Fig. 2 scan's 4, and
response-16's 3 and 5), groups them by r, and prints, in markdown:

1. Per point: ⟨N_pb⟩ and F pooled over the production samples of all replicas (mean and
   variance about the pooled mean), with errors from a bootstrap over replicas; F inside each
   run alone (the mean of the runs' own Fano factors, blind to a slow mode the runs do not
   sample); F_bact = Σ_b Var(n_b) / ⟨N_pb⟩, the part from each bacterium's own count (the rest
   is the covariance between bacteria); the mean contacts per anchored (chain, bacterium) pair
   and ⟨m²⟩/⟨m⟩, the Fano factor if whole anchorings came and went as blocks. Per-bacterium and
   per-pair counts come from replaying each run's events.csv (each event at its `applied`
   time), checked sample by sample against timeseries.csv's n_pb; events.csv is not committed
   (.gitignore), so these three columns read "nan" on a machine that did not run the point.
2. Between neighbouring energies: the slope of ln⟨N_pb⟩ against the trapezoid mean of F at the
   two ends (exact when ln⟨N_pb⟩ is quadratic in E), their difference in units of its error.
3. Over the whole range: ln(⟨N_pb⟩ last / first) against the trapezoid integral of F, and
   against the single-bond weight alone (the energy difference).

numpy only. Usage: python3 response.py SWEEP_DIR... (e.g. fig3-ssa-16 fig2-ssa-16 response-16)
"""
import csv
import glob
import os
import sys
import tomllib

import numpy as np

BOOTSTRAP = 2000
SEED = 20261223


def selected(row):
    """Whether a points.csv row belongs to the scan: K_CL = 30, harmonic, ssa, E_a = 4."""
    return (
        float(row["k_cl"]) == 30.0
        and row["bond"] == "harmonic"
        and row["scheme"] == "ssa"
        and float(row["e_a"]) == 4.0
    )


def replay(run, times):
    """Per-bacterium and per-(chain, bacterium) p–b counts at `times`, from events.csv."""
    cfg = tomllib.load(open(os.path.join(run, "config.toml"), "rb"))
    nb, beads = cfg["bacteria"]["count"], cfg["bacteria"]["beads"]
    chains, length = cfg["polymers"]["chains"], cfg["polymers"]["length"]
    shell = nb * beads
    held = {}
    per_bact = np.zeros((len(times), nb))
    per_pair = np.zeros((len(times), chains * nb))
    rows = list(csv.DictReader(open(os.path.join(run, "events.csv"))))
    k = 0
    for i, t in enumerate(times):
        while k < len(rows) and float(rows[k]["applied"]) <= t + 1e-9:
            e = rows[k]
            k += 1
            if e["channel"] != "pb":
                continue
            a, b = int(e["a"]), int(e["b"])
            s, p = (a, b) if a < shell else (b, a)
            key = (min(a, b), max(a, b))
            if e["kind"] == "Create":
                held[key] = (s // beads, (p - shell) // length)
            else:
                del held[key]
        for body, chain in held.values():
            per_bact[i, body] += 1
            per_pair[i, chain * nb + body] += 1
    return per_bact, per_pair


CHANNELS = ("pp", "pb")


def load_run(run):
    cfg = tomllib.load(open(os.path.join(run, "config.toml"), "rb"))
    t0 = cfg["run"]["equilibration"]
    rows = [r for r in csv.DictReader(open(os.path.join(run, "timeseries.csv"))) if float(r["time"]) > t0]
    times = np.array([float(r["time"]) for r in rows])
    n = {c: np.array([float(r[f"n_{c}"]) for r in rows]) for c in CHANNELS}
    if not os.path.exists(os.path.join(run, "events.csv")):
        return n | {"bact": None, "pair": None}
    per_bact, per_pair = replay(run, times)
    mismatch = int(np.sum(per_bact.sum(axis=1) != n["pb"]))
    if mismatch:
        sys.exit(f"{run}: the replayed events give another n_pb than timeseries.csv at {mismatch} samples")
    return n | {"bact": per_bact, "pair": per_pair}


def fano(series):
    """⟨N⟩ and Var/⟨N⟩ pooled over runs of equal length (variance about the pooled mean)."""
    n = np.concatenate(series)
    m = n.mean()
    return m, n.var() / m if m > 0 else float("nan")


def channel_stats(runs, c, picks):
    m, f = fano([r[c] for r in runs])
    boot = np.array([fano([runs[i][c] for i in pick]) for pick in picks])
    return {
        "m": m,
        "ln_m": np.log(m),
        "f": f,
        "ln_m_boot": np.log(boot[:, 0]),
        "f_boot": boot[:, 1],
        "within": np.mean([r[c].var() / r[c].mean() for r in runs if r[c].mean() > 0]),
    }


def point_stats(runs, rng):
    picks = [rng.integers(0, len(runs), len(runs)) for _ in range(BOOTSTRAP)]
    out = {c: channel_stats(runs, c, picks) for c in CHANNELS}
    f_bact = contacts = block = float("nan")
    if all(r["bact"] is not None for r in runs):
        bact = np.concatenate([r["bact"] for r in runs])
        f_bact = bact.var(axis=0).sum() / out["pb"]["m"]
        pairs = np.concatenate([r["pair"].ravel() for r in runs])
        pairs = pairs[pairs > 0]
        if len(pairs):
            contacts, block = pairs.mean(), (pairs**2).mean() / pairs.mean()
    return out | {"f_bact": f_bact, "contacts": contacts, "block": block, "replicas": len(runs)}


def series(points, c):
    """Per (r, the other channel's energy): this channel's energies, in order, when two or more."""
    groups = {}
    for (r, e_pp, e_pb) in points:
        e, other = (e_pp, e_pb) if c == "pp" else (e_pb, e_pp)
        groups.setdefault((r, other), []).append(e)
    for (r, other), es in sorted(groups.items()):
        if len(es) >= 2:
            key = (lambda e: (r, e, other)) if c == "pp" else (lambda e: (r, other, e))
            yield r, other, sorted(es), key


def main():
    dirs = sys.argv[1:]
    if not dirs:
        sys.exit(__doc__)
    rng = np.random.default_rng(SEED)
    points = {}
    for d in dirs:
        for row in csv.DictReader(open(os.path.join(d, "points.csv"))):
            if not selected(row):
                continue
            runs = [
                load_run(run)
                for run in sorted(glob.glob(os.path.join(d, "runs", f"p{int(row['point']):04d}-r*")))
                if os.path.exists(os.path.join(run, "summary.json"))
            ]
            if len(runs) >= 2:
                key = (float(row["r"]), float(row["e_pp"]), float(row["e_pb"]))
                points[key] = point_stats(runs, rng) | {"from": d}

    print("| r | E_e,pp | E_e,pb | replicas | ⟨N_pp⟩ | F_pp pooled | F_pp inside runs | ⟨N_pb⟩ | F_pb pooled "
          "| F_pb inside runs | F_bact | contacts per anchored pair | ⟨m²⟩/⟨m⟩ | from |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for (r, e_pp, e_pb), p in sorted(points.items()):
        cells = []
        for c in CHANNELS:
            q = p[c]
            cells.append(f"{q['m']:.2f} ± {q['m'] * q['ln_m_boot'].std():.2f} | {q['f']:.2f} ± {q['f_boot'].std():.2f} "
                         f"| {q['within']:.2f}")
        print(f"| {r:g} | {e_pp:g} | {e_pb:g} | {p['replicas']} | " + " | ".join(cells)
              + f" | {p['f_bact']:.2f} | {p['contacts']:.2f} | {p['block']:.2f} | {p['from']} |")

    print()
    print("| channel | r | other E_e | E_e from → to | slope of ln⟨N⟩ | mean F at the ends | difference | z |")
    print("|---|---|---|---|---|---|---|---|")
    for c in CHANNELS:
        for r, other, es, key in series(points, c):
            for e1, e2 in zip(es, es[1:]):
                a, b = points[key(e1)][c], points[key(e2)][c]
                de = e2 - e1
                slope = (b["ln_m"] - a["ln_m"]) / de
                mean_f = 0.5 * (a["f"] + b["f"])
                err = ((b["ln_m_boot"] - a["ln_m_boot"]) / de - 0.5 * (a["f_boot"] + b["f_boot"])).std()
                print(f"| {c} | {r:g} | {other:g} | {e1:g} → {e2:g} | {slope:.2f} | {mean_f:.2f} | "
                      f"{slope - mean_f:+.2f} ± {err:.2f} | {(slope - mean_f) / err:+.1f} |")

    print()
    print("| channel | r | other E_e | E_e range | ln⟨N⟩ change | ∫ F dE (trapezoid) | z | single-bond weight alone |")
    print("|---|---|---|---|---|---|---|---|")
    for c in CHANNELS:
        for r, other, es, key in series(points, c):
            pts = [points[key(e)][c] for e in es]
            steps = list(zip(pts, pts[1:], es, es[1:]))
            change = pts[-1]["ln_m"] - pts[0]["ln_m"]
            boot_change = pts[-1]["ln_m_boot"] - pts[0]["ln_m_boot"]
            integral = sum(0.5 * (a["f"] + b["f"]) * (e2 - e1) for a, b, e1, e2 in steps)
            boot_int = sum(0.5 * (a["f_boot"] + b["f_boot"]) * (e2 - e1) for a, b, e1, e2 in steps)
            err = (boot_change - boot_int).std()
            print(f"| {c} | {r:g} | {other:g} | {es[0]:g} → {es[-1]:g} | {change:.2f} ± {boot_change.std():.2f} | "
                  f"{integral:.2f} ± {boot_int.std():.2f} | {(change - integral) / err:+.1f} | {es[-1] - es[0]:g} |")


if __name__ == "__main__":
    main()

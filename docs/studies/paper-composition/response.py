#!/usr/bin/env python3
"""The fluctuation–response test of the binding energies (issue 14, items 4–5).

Where the crosslink kinetics keeps detailed balance, the stationary state weighs every crosslink
of a channel (p–p or p–b) by exp(E_e − U(l)) (U the bond energy K (l − l0)², energies in kBT), so
for either channel, the other channel's energy held,

    d ln⟨N⟩ / dE_e = Var(N) / ⟨N⟩ = F        (the Fano factor of that channel's count)

holds exactly, whatever the crosslinks do to the chains. Two things follow. (a) The slope of
ln⟨N⟩ between runs at neighbouring energies must equal the Fano factor measured inside them:
a test of the whole coupled kinetics and dynamics, not of one crosslink at a fixed distance.
(b) Independent binding sites give F = Σ p(1 − p) / Σ p ≤ 1; F > 1 needs positively correlated
binding, which is what makes N move faster with E_e than the single-bond weight exp(E_e).

It reads every point with K_CL = 30, the harmonic bond, the SSA and E_a = 4 from the sweep
directories given (fig3-ssa-16, fig2-ssa-16's K_CL = 30 case, response-16, response-pp-16),
and prints, in markdown:

1. Per point: ⟨N⟩ and F of both channels, pooled over the production samples of all replicas
   (mean and variance about the pooled mean), with jackknife errors over replicas (leave one
   out); F inside each run alone (the mean of the runs' own Fano factors, blind to a slow mode
   the runs do not sample); for p–b, F_bact = Σ_b Var(n_b) / ⟨N_pb⟩, the part from each
   bacterium's own count (the rest is the covariance between bacteria), the mean contacts per
   anchored (chain, bacterium) pair and ⟨m²⟩/⟨m⟩, the Fano factor if whole anchorings came and
   went as blocks. Per-bacterium and per-pair counts come from replaying each run's events.csv
   (each event at its `applied` time), checked sample by sample against timeseries.csv's n_pb;
   events.csv is not committed (.gitignore), so these three columns read "nan" on a machine
   that did not run the point.
2. Per channel, between neighbouring energies at the same r and the same other energy: the
   slope of ln⟨N⟩ against the trapezoid mean of F at the two ends (exact when ln⟨N⟩ is
   quadratic in E), their difference and its error (the points are independent, so the
   jackknife variances of their parts add); the same with the F inside runs, which leaves out
   the spread between replicas that the pooled F counts.
3. Over each whole range: the change of ln⟨N⟩ against the trapezoid integral of F, and against
   the single-bond weight alone (the energy difference).

4. With --plot FILE.svg: ln⟨N⟩ against E_e per series, with a bar of slope F through each point.

numpy only. Usage: python3 response.py SWEEP_DIR... [--plot FILE.svg]
"""
import csv
import glob
import os
import sys
import tomllib

import numpy as np

import studyio


def selected(row):
    """Whether a points.csv row belongs to the scan: K_CL = 30, harmonic, ssa, E_a = 4."""
    return (
        float(row["k_cl"]) == 30.0
        and row["bond"] == "harmonic"
        and row["scheme"] == "ssa"
        and float(row["e_a"]) == 4.0
    )


def replay(run, cfg, times):
    """Per-bacterium and per-(chain, bacterium) p–b counts at `times`, from events.csv (`cfg`: the
    run's config.toml)."""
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
    per_bact, per_pair = replay(run, cfg, times)
    mismatch = int(np.sum(per_bact.sum(axis=1) != n["pb"]))
    if mismatch:
        sys.exit(f"{run}: the replayed events give another n_pb than timeseries.csv at {mismatch} samples")
    return n | {"bact": per_bact, "pair": per_pair}


def fano(series):
    """⟨N⟩ and Var/⟨N⟩ pooled over runs of equal length (variance about the pooled mean)."""
    n = np.concatenate(series)
    m = n.mean()
    return m, n.var() / m if m > 0 else float("nan")


def channel_stats(runs, c):
    m, f = fano([r[c] for r in runs])
    # Leave-one-replica-out values, for jackknife errors of any linear combination.
    jack = np.array([fano([r[c] for k, r in enumerate(runs) if k != i]) for i in range(len(runs))])
    return {
        "m": m,
        "ln_m": np.log(m),
        "f": f,
        "ln_m_jack": np.log(jack[:, 0]),
        "f_jack": jack[:, 1],
        "within": np.mean(own := [r[c].var() / r[c].mean() if r[c].mean() > 0 else np.nan for r in runs]),
        "within_jack": np.array([np.mean([v for k, v in enumerate(own) if k != i]) for i in range(len(runs))]),
    }


def jack_var(values):
    """Jackknife variance from leave-one-out values."""
    n = len(values)
    return (n - 1) / n * np.sum((values - values.mean()) ** 2)


def combination_err(terms, f="f_jack"):
    """Error of Σ (a ln⟨N⟩ + b F) over independent points: terms are (point stats, a, b); `f`
    names which F's leave-one-out values to use (pooled or inside runs)."""
    return np.sqrt(sum(jack_var(a * q["ln_m_jack"] + b * q[f]) for q, a, b in terms))


def point_stats(runs):
    out = {c: channel_stats(runs, c) for c in CHANNELS}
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
            if c == "pp":
                key = lambda e, r=r, other=other: (r, e, other)  # noqa: E731 (bound now, not late)
            else:
                key = lambda e, r=r, other=other: (r, other, e)  # noqa: E731
            yield r, other, sorted(es), key


def plot(points, path):
    """SVG: ln⟨N⟩ against E_e for each series, with a segment of slope F through each point, the
    slope the fluctuation–response identity says the curve must have there."""
    W, H, M, LEGEND = 760, 420, 60, 100
    panels = [(c, list(series(points, c))) for c in CHANNELS]
    colours = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"]
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H + LEGEND}" font-family="sans-serif" '
           'font-size="12">',
           '<rect width="100%" height="100%" fill="white"/>']
    pw = (W - 3 * M) / 2
    for k, (c, groups) in enumerate(panels):
        x0 = M + k * (pw + M)
        ys = [points[key(e)][c]["ln_m"] for _, _, es, key in groups for e in es]
        if not ys:
            continue
        lo, hi = min(ys) - 0.5, max(ys) + 0.5
        es_all = [e for _, _, es, _ in groups for e in es]
        elo, ehi = min(es_all) - 0.5, max(es_all) + 0.5
        X = lambda e: x0 + (e - elo) / (ehi - elo) * pw
        Y = lambda y: H - M - (y - lo) / (hi - lo) * (H - 2 * M)
        out.append(f'<rect x="{x0}" y="{M}" width="{pw}" height="{H - 2 * M}" fill="none" stroke="black"/>')
        out.append(f'<text x="{x0 + pw / 2}" y="{H - M + 35}" text-anchor="middle">E_e,{c} (kBT)</text>')
        out.append(f'<text x="{x0 - 40}" y="{H / 2}" transform="rotate(-90 {x0 - 40} {H / 2})" '
                   f'text-anchor="middle">ln ⟨N_{c}⟩</text>')
        for e in range(int(np.ceil(elo)), int(np.floor(ehi)) + 1):
            out.append(f'<text x="{X(e)}" y="{H - M + 16}" text-anchor="middle">{e}</text>')
        for t in range(int(np.ceil(lo)), int(np.floor(hi)) + 1):
            out.append(f'<text x="{x0 - 6}" y="{Y(t) + 4}" text-anchor="end">{t}</text>')
        for g, (r, other, es, key) in enumerate(groups):
            col = colours[g % len(colours)]
            pts = [(e, points[key(e)][c]) for e in es]
            out.append('<polyline fill="none" stroke="{}" stroke-dasharray="4 3" points="{}"/>'.format(
                col, " ".join(f"{X(e):.1f},{Y(q['ln_m']):.1f}" for e, q in pts)))
            for e, q in pts:
                err = np.sqrt(jack_var(q["ln_m_jack"]))
                out.append(f'<line x1="{X(e):.1f}" y1="{Y(q["ln_m"] - err):.1f}" x2="{X(e):.1f}" '
                           f'y2="{Y(q["ln_m"] + err):.1f}" stroke="{col}"/>')
                out.append(f'<circle cx="{X(e):.1f}" cy="{Y(q["ln_m"]):.1f}" r="3" fill="{col}"/>')
                d = 0.3
                out.append(f'<line x1="{X(e - d):.1f}" y1="{Y(q["ln_m"] - d * q["f"]):.1f}" x2="{X(e + d):.1f}" '
                           f'y2="{Y(q["ln_m"] + d * q["f"]):.1f}" stroke="{col}" stroke-width="3" opacity="0.6"/>')
            out.append(f'<text x="{x0 + 8}" y="{H - M + 60 + 15 * g}" fill="{col}">r = {r:g}, other E_e = {other:g}</text>')
    out.append(f'<text x="{W / 2}" y="{M / 2}" text-anchor="middle">points: ln⟨N⟩ (replicas pooled); '
               'bars: slope F = Var/⟨N⟩ measured there</text>')
    out.append("</svg>")
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        f.write("\n".join(out) + "\n")
    os.replace(tmp, path)


def main():
    args = sys.argv[1:]
    svg = None
    if "--plot" in args:
        k = args.index("--plot")
        if k + 1 == len(args) or not args[k + 1].endswith(".svg"):
            sys.exit("--plot needs a file name ending in .svg")
        svg = args[k + 1]
        args = args[:k] + args[k + 2 :]
    dirs = args
    if not dirs:
        sys.exit(__doc__)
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
                points[key] = point_stats(runs) | {"from": d}

    print("| r | E_e,pp | E_e,pb | replicas | ⟨N_pp⟩ | F_pp pooled | F_pp inside runs | ⟨N_pb⟩ | F_pb pooled "
          "| F_pb inside runs | F_bact | contacts per anchored pair | ⟨m²⟩/⟨m⟩ | from |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for (r, e_pp, e_pb), p in sorted(points.items()):
        cells = []
        for c in CHANNELS:
            q = p[c]
            cells.append(f"{q['m']:.2f} ± {q['m'] * np.sqrt(jack_var(q['ln_m_jack'])):.2f} | "
                         f"{q['f']:.2f} ± {np.sqrt(jack_var(q['f_jack'])):.2f} "
                         f"| {q['within']:.2f}")
        print(f"| {r:g} | {e_pp:g} | {e_pb:g} | {p['replicas']} | " + " | ".join(cells)
              + f" | {p['f_bact']:.2f} | {p['contacts']:.2f} | {p['block']:.2f} | {p['from']} |")

    print()
    print("| channel | r | other E_e | E_e from → to | slope of ln⟨N⟩ | mean F at the ends | difference | z "
          "| mean F inside runs | difference | z |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for c in CHANNELS:
        for r, other, es, key in series(points, c):
            for e1, e2 in zip(es, es[1:]):
                a, b = points[key(e1)][c], points[key(e2)][c]
                de = e2 - e1
                slope = (b["ln_m"] - a["ln_m"]) / de
                mean_f = 0.5 * (a["f"] + b["f"])
                terms = [(a, -1 / de, -0.5), (b, 1 / de, -0.5)]
                err = combination_err(terms)
                mean_in = 0.5 * (a["within"] + b["within"])
                err_in = combination_err(terms, "within_jack")
                print(f"| {c} | {r:g} | {other:g} | {e1:g} → {e2:g} | {slope:.2f} | {mean_f:.2f} | "
                      f"{slope - mean_f:+.2f} ± {err:.2f} | {(slope - mean_f) / err:+.1f} | {mean_in:.2f} | "
                      f"{slope - mean_in:+.2f} ± {err_in:.2f} | {(slope - mean_in) / err_in:+.1f} |")

    print()
    print("| channel | r | other E_e | E_e range | ln⟨N⟩ change | ∫ F dE (trapezoid) | z | single-bond weight alone |")
    print("|---|---|---|---|---|---|---|---|")
    for c in CHANNELS:
        for r, other, es, key in series(points, c):
            pts = [points[key(e)][c] for e in es]
            change = pts[-1]["ln_m"] - pts[0]["ln_m"]
            # Trapezoid weights of each F: half of each neighbouring step.
            w = [0.5 * (es[min(k + 1, len(es) - 1)] - es[max(k - 1, 0)]) for k in range(len(es))]
            integral = sum(wk * q["f"] for q, wk in zip(pts, w))
            a_ln = [-1.0] + [0.0] * (len(es) - 2) + [1.0]
            err = combination_err([(q, a, -wk) for q, a, wk in zip(pts, a_ln, w)])
            err_change = combination_err([(pts[0], -1, 0), (pts[-1], 1, 0)])
            err_int = combination_err([(q, 0, wk) for q, wk in zip(pts, w)])
            print(f"| {c} | {r:g} | {other:g} | {es[0]:g} → {es[-1]:g} | {change:.2f} ± {err_change:.2f} | "
                  f"{integral:.2f} ± {err_int:.2f} | {(change - integral) / err:+.1f} | {es[-1] - es[0]:g} |")
    if svg:
        plot(points, svg)


if __name__ == "__main__":
    studyio.run(main)

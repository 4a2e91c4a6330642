#!/usr/bin/env python3
"""How often the runs' steady-state test passes a series that *is* stationary (issue 14, item 3:
"a production long enough for at least 80 % of points to reach the steady state").

A run's summary.json says `steady.reached` from the test of `biofilm_model::runner::steady_state`:
on the production samples of N_pp and N_pb, the window starts at the later of the two series'
Chodera starts (the t0 of 51 equally spaced candidates that maximises (N - t0)/g), and the run is
steady when, for both series, the window's two halves agree within three combined
autocorrelation-corrected errors and the window holds at least 10 effective samples, and the window
covers at least 25 % of production. This script carries a port of that test (numpy) and:

  check DIR ...        runs the port on every finished run of the sweep directories and counts
                       its agreement with the summaries' verdicts (the port is only trusted where
                       this says all agree);
  calibrate            pass rate of the test on stationary AR(1) series (the same correlation time
                       for both) against the series length N and the correlation time tau (in
                       samples), and on series with a linear drift, 400 pairs each;
  expect DIR ... [--production T ...]
                       per sweep directory: the observed number of steady runs, and the number a
                       stationary series would give: each run's N_pp and N_pb replaced by AR(1)
                       series with the statistical inefficiencies g its own production shows
                       (phi = (g - 1)/(g + 1)), 60 pairs each, at its own length and at each
                       production T (tau0) given;
  drift DIR ... --from T
                       the drift test of `biofilm sweep --collect` (Student's t over each point's
                       replicas of the change between the halves, both p >= 0.025 for a steady
                       point) on the samples after time T (tau0) instead of after the
                       equilibration: for runs whose plateau is averaged over a later window;
  pool DIR ...         per case of each sweep directory (its points.csv, written by `biofilm sweep
                       --collect`): the points' drift tests of N_pp and N_pb pooled (Stouffer: each
                       point's two-sided p turned into a signed z, summed over the case's points and
                       divided by their root number), with the summed change over the summed count:
                       a creep common to a case that four replicas per point are too few to see
                       point by point.

Observed below expected means drift (or correlations slower than an AR(1) with the measured g,
which a short series underestimates); observed at expected means the failures are the test's
false alarms at that length.

Usage: python3 steady_calibration.py check fig2-ssa-16
       python3 steady_calibration.py calibrate
       python3 steady_calibration.py expect fig2-ssa-16 --production 1000 3000
       python3 steady_calibration.py pool fig2-ssa-16
       python3 steady_calibration.py drift size-12 size-16 size-20 --from 500
Needs numpy. Seeds are fixed: the output is the same on every run.
"""
import csv
import glob
import json
import os
import sys
import tomllib

import numpy as np

import studyio

WINDOW_C = 5.0  # Sokal's window constant of stats::statistical_inefficiency
CANDIDATES = 50  # stats::EQUILIBRATION_CANDIDATES
MIN_PRODUCTION = 8  # stats::MIN_PRODUCTION
MIN_EFFECTIVE_SAMPLES = 10.0  # runner::MIN_EFFECTIVE_SAMPLES
MIN_WINDOW_FRACTION = 0.25  # runner::MIN_WINDOW_FRACTION


def inefficiency(x):
    """g = 1 + 2 sum rho(t) up to the first lag M >= 5 g(M), 1/N autocovariance, g >= 1."""
    n = len(x)
    d = x - x.mean()
    c0 = (d * d).sum() / n
    if n < 2 or c0 <= 0:
        return 1.0
    f = np.fft.rfft(d, 2 * n)
    rho = np.fft.irfft(f * np.conj(f))[: n // 2 + 1] / n / c0
    g = 1.0 + 2.0 * np.cumsum(rho[1:])
    lags = np.arange(1, n // 2 + 1)
    hit = np.nonzero(lags >= WINDOW_C * g)[0]
    return max(g[hit[0]] if len(hit) else g[-1], 1.0)


def detect(x):
    """Chodera's start: the candidate t0 maximising (N - t0)/g(x[t0:])."""
    n = len(x)
    best, best_neff = 0, -np.inf
    for i in range(CANDIDATES + 1):
        t0 = i * n // CANDIDATES
        if t0 > n - MIN_PRODUCTION and i > 0:
            break
        neff = (n - t0) / inefficiency(x[t0:])
        if neff > best_neff:
            best, best_neff = t0, neff
    return best


def mean_stderr(x):
    return x.mean(), np.sqrt(x.var() * inefficiency(x) / len(x))


def steady(pp, pb):
    """The verdict of runner::steady_state on the production samples of N_pp and N_pb."""
    n = len(pp)
    t0 = max(detect(pp), detect(pb))
    ok = (n - t0) >= MIN_WINDOW_FRACTION * n
    for v in (pp, pb):
        w = v[t0:]
        a, b = w[: len(w) // 2], w[len(w) // 2 :]
        (ma, ea), (mb, eb) = mean_stderr(a), mean_stderr(b)
        ok &= abs(ma - mb) <= 3.0 * np.hypot(ea, eb)
        ok &= len(w) / inefficiency(w) >= MIN_EFFECTIVE_SAMPLES
    return bool(ok)


def ar1(n, phi, rng):
    e = rng.normal(size=n) * np.sqrt(1.0 - phi * phi)
    x = np.empty(n)
    x[0] = rng.normal()
    for i in range(1, n):
        x[i] = phi * x[i - 1] + e[i]
    return x


def runs(study):
    """(run dir, summary, production N_pp, production N_pb, thermo interval) of finished runs."""
    for ts in sorted(glob.glob(os.path.join(study, "runs", "*", "timeseries.csv"))):
        d = os.path.dirname(ts)
        if not os.path.exists(os.path.join(d, "summary.json")):
            continue
        summary = json.load(open(os.path.join(d, "summary.json")))
        run = tomllib.load(open(os.path.join(d, "config.toml"), "rb"))["run"]
        rows = [r for r in csv.DictReader(open(ts)) if float(r["time"]) > run["equilibration"] + 1e-9]
        pp = np.array([float(r["n_pp"]) for r in rows])
        pb = np.array([float(r["n_pb"]) for r in rows])
        yield d, summary, pp, pb, run["thermo_every"]


def check(studies):
    for study in studies:
        results = [(d, steady(pp, pb), s["steady"]["reached"]) for d, s, pp, pb, _ in runs(study)]
        differ = [d for d, mine, theirs in results if mine != theirs]
        print(f"{study}: the port agrees with {len(results) - len(differ)} of {len(results)} summaries"
              + (f"; differs at {', '.join(differ)}" if differ else ""))


def calibrate():
    rng = np.random.default_rng(14)
    trials = 400
    taus = [0.5, 5, 10, 25, 50, 100]
    print(f"Stationary AR(1), both series with correlation time tau (samples; g = 2 tau + 1 approx.), "
          f"{trials} pairs per cell: share steady")
    print("| N | " + " | ".join(f"tau = {t:g}" for t in taus) + " |")
    print("|---|" + "---|" * len(taus))
    for n in [250, 500, 1000, 1500, 2500]:
        cells = []
        for tau in taus:
            phi = np.exp(-1.0 / tau)
            cells.append(np.mean([steady(ar1(n, phi, rng), ar1(n, phi, rng)) for _ in range(trials)]))
        print(f"| {n} | " + " | ".join(f"{c:.2f}" for c in cells) + " |")
    print()
    print(f"Linear drift of A standard deviations over the series added to N_pp (N_pb stationary), "
          f"tau = 25, {trials} pairs per cell: share steady")
    drifts = [0.0, 0.5, 1.0, 2.0, 4.0]
    print("| N | " + " | ".join(f"A = {a:g}" for a in drifts) + " |")
    print("|---|" + "---|" * len(drifts))
    phi = np.exp(-1.0 / 25)
    for n in [500, 1500]:
        ramp = np.linspace(0.0, 1.0, n)
        cells = [np.mean([steady(ar1(n, phi, rng) + a * ramp, ar1(n, phi, rng)) for _ in range(trials)])
                 for a in drifts]
        print(f"| {n} | " + " | ".join(f"{c:.2f}" for c in cells) + " |")


def expect(studies, productions):
    rng = np.random.default_rng(1403)
    trials = 60
    for study in studies:
        observed, total, expected = 0, 0, {}
        for _, summary, pp, pb, thermo in runs(study):
            total += 1
            observed += summary["steady"]["reached"]
            phis = [(g - 1.0) / (g + 1.0) for g in (inefficiency(pp), inefficiency(pb))]
            lengths = {"own": len(pp)} | {f"{t:g}": int(round(t / thermo)) for t in productions}
            for key, n in lengths.items():
                p = np.mean([steady(ar1(n, phis[0], rng), ar1(n, phis[1], rng)) for _ in range(trials)])
                expected[key] = expected.get(key, 0.0) + p
        cells = "; ".join(f"production {k}{'' if k == 'own' else ' tau0'}: {v:.1f} ({v / total:.0%})"
                          for k, v in expected.items())
        print(f"{study}: {total} runs, {observed} steady ({observed / total:.0%}); "
              f"expected of stationary series with the runs' g: {cells}")


def student_sf2(t, dof):
    """Two-sided tail P(|T| > |t|) of Student's t with dof degrees of freedom (numerical)."""
    from math import exp, lgamma, pi, sqrt

    c = exp(lgamma((dof + 1) / 2) - lgamma(dof / 2)) / sqrt(dof * pi)
    u = np.linspace(0.0, abs(t), 200001)
    return 1.0 - 2.0 * np.trapezoid(c * (1.0 + u * u / dof) ** (-(dof + 1) / 2), u)


def drift(studies, start):
    for study in studies:
        by_point = {}
        for ts in sorted(glob.glob(os.path.join(study, "runs", "*", "timeseries.csv"))):
            d = os.path.dirname(ts)
            if not os.path.exists(os.path.join(d, "summary.json")):
                continue
            rows = [r for r in csv.DictReader(open(ts)) if float(r["time"]) > start + 1e-9]
            change = []
            for q in ("n_pp", "n_pb"):
                v = np.array([float(r[q]) for r in rows])
                change.append(v[len(v) // 2 :].mean() - v[: len(v) // 2].mean())
            by_point.setdefault(os.path.basename(d).split("-")[0], []).append(change)
        steady = 0
        print(f"| {study}: point | replicas | N_pp change | p | N_pb change | p | steady |")
        print("|---|---|---|---|---|---|---|")
        for point, changes in sorted(by_point.items()):
            if len(changes) < 3:
                continue
            cells, ok = [], True
            for k in (0, 1):
                c = np.array([x[k] for x in changes])
                m, se = c.mean(), c.std(ddof=1) / np.sqrt(len(c))
                p = (1.0 if m == 0 else 0.0) if se == 0 else student_sf2(m / se, len(c) - 1)
                ok &= p >= 0.025
                cells.append(f"{m:+.1f} ± {se:.1f} | {p:.3f}")
            steady += ok
            print(f"| {point} | {len(changes)} | {' | '.join(cells)} | {'yes' if ok else 'no'} |")
        print(f"{study}: {steady} points steady after t = {start:g} tau0")


def pool(studies):
    from statistics import NormalDist

    normal = NormalDist()
    for study in studies:
        points = list(csv.DictReader(open(os.path.join(study, "points.csv"))))
        cases = sorted({p.get("case", "") for p in points}, key=lambda c: (len(c), c))
        print(f"| {study}: case | K_CL | bond | points | quantity | pooled z | p | points with a rise "
              f"| summed change / summed count |")
        print("|---|---|---|---|---|---|---|---|---|")
        for case in cases:
            rows = [p for p in points if p.get("case", "") == case and p["steady_point"] != "untested"]
            if not rows:
                continue
            for q in ("n_pp", "n_pb"):
                zs = [np.copysign(normal.inv_cdf(1.0 - float(p[f"drift_{q}_p"]) / 2.0), float(p[f"drift_{q}"]))
                      for p in rows]
                z = sum(zs) / np.sqrt(len(zs))
                pz = 2.0 * (1.0 - normal.cdf(abs(z)))
                rel = sum(float(p[f"drift_{q}"]) for p in rows) / sum(float(p[q]) for p in rows)
                rises = sum(1 for p in rows if float(p[f"drift_{q}"]) > 0)
                print(f"| {case or '-'} | {rows[0]['k_cl']} | {rows[0].get('bond', 'harmonic')} | {len(rows)} | {q} "
                      f"| {z:+.2f} | {pz:.4f} | {rises} | {rel:+.3f} |")


def main(argv):
    if not argv:
        sys.exit(__doc__)
    command, rest = argv[0], argv[1:]
    if command == "check" and rest:
        check(rest)
    elif command == "drift" and "--from" in rest and rest.index("--from") == len(rest) - 2:
        drift(rest[:-2], float(rest[-1]))
    elif command == "pool" and rest:
        pool(rest)
    elif command == "calibrate" and not rest:
        calibrate()
    elif command == "expect" and rest:
        studies = rest[: rest.index("--production")] if "--production" in rest else rest
        productions = [float(t) for t in rest[len(studies) + 1 :]]
        expect(studies, productions)
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    studyio.run(main, sys.argv[1:])

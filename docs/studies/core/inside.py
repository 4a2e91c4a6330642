"""Beads inside the bacteria and the solvent around them, with the core and without it.

Usage: python3 inside.py SWEEP_DIR [--exe BIOFILM]

For each finished run of SWEEP_DIR (a sweep with `bacteria.core` on its grid, such as leak-16), runs
`biofilm analyze RUN --out RUN/analysis` (which reads the run's frames) and reads its
`bacteria.csv` (solvent and polymer beads deeper than 0.5 rc below a shell's surface, per frame) and
`surface_density.csv` (the solvent's density against the distance s = d − R from a bacterium's
surface, mean and standard error over the frames). Prints, per run, the beads inside at the last
frame and at most, and, for each pair of runs that differ in `bacteria.core` alone, the density
profiles side by side outside the shell's surface (s > 0, where the core exerts nothing) with
z = Δρ / √(err₁² + err₂²) per bin, χ² over those bins against its degrees of freedom, and the bins
inside. Writes the comparison to SWEEP_DIR/surface_density_compare.csv. Units: rc, beads per rc³.
"""
import csv
import math
import os
import subprocess
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "paper-composition"))
import studyio  # noqa: E402


# The first two layers of fluid outside a shell (the peak at s ≈ 0.75 and the trough at 1.1 rc).
LAYERS = 1.2


def table(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def core_of(run):
    """The run's bacteria.core, from its config.toml (the section's `core = ...` line)."""
    section = None
    with open(os.path.join(run, "config.toml")) as f:
        for line in f:
            line = line.split("#")[0].strip()
            if line.startswith("["):
                section = line.strip("[]")
            elif section == "bacteria" and (line.startswith("core ") or line.startswith("core=")):
                return line.split("=", 1)[1].strip().strip('"')
    return "none"


def chi2_sf(x, dof):
    """Upper tail of χ² with `dof` degrees of freedom (Wilson–Hilferty)."""
    if dof <= 0:
        return float("nan")
    z = ((x / dof) ** (1 / 3) - (1 - 2 / (9 * dof))) / math.sqrt(2 / (9 * dof))
    return 0.5 * math.erfc(z / math.sqrt(2))


def main():
    args = sys.argv[1:]
    exe = studyio.take_option(args, "--exe", "biofilm")
    if len(args) != 1:
        sys.exit(__doc__)
    sweep = args[0]
    runs_dir = os.path.join(sweep, "runs")
    runs = sorted(r for r in os.listdir(runs_dir) if os.path.exists(os.path.join(runs_dir, r, "summary.json")))
    if not runs:
        raise FileNotFoundError(2, "no finished run", os.path.join(runs_dir, "*/summary.json"))
    profiles = {}
    print("| run | core | frames | inside at the last frame | most inside |")
    print("|---|---|---|---|---|")
    for r in runs:
        run = os.path.join(runs_dir, r)
        out = os.path.join(run, "analysis")
        subprocess.run([exe, "analyze", run, "--out", out], check=True, stdout=subprocess.DEVNULL)
        counts = [int(row["inside"]) for row in table(os.path.join(out, "bacteria.csv"))]
        core = core_of(run)
        print(f"| {r} | {core} | {len(counts)} | {counts[-1]} | {max(counts)} |")
        profiles[r] = (core, table(os.path.join(out, "surface_density.csv")))
    # Pairs that differ in the core: the replica index and every other point key the same, so
    # pair the runs with and without the core in the order they were listed.
    walls = [r for r in runs if profiles[r][0] == "wall"]
    nones = [r for r in runs if profiles[r][0] == "none"]
    rows = []
    for a, b in zip(walls, nones):
        pa, pb = profiles[a][1], profiles[b][1]
        chi2, dof, worst = 0.0, 0, (0.0, None)
        for x, y in zip(pa, pb):
            s = float(x["s"])
            ra, ea, rb, eb = (float(x["density"]), float(x["stderr"]), float(y["density"]), float(y["stderr"]))
            err = math.hypot(ea, eb)
            z = (ra - rb) / err if err > 0 else 0.0
            rows.append({"wall_run": a, "none_run": b, "s": s, "density_wall": ra, "err_wall": ea,
                         "density_none": rb, "err_none": eb, "z": z})
            if s > 0 and err > 0:
                chi2 += z * z
                dof += 1
                if abs(z) > abs(worst[0]):
                    worst = (z, s)
        print(f"\n{a} (wall) against {b} (none), outside the surface (s > 0): χ² = {chi2:.1f} on {dof} bins, "
              f"p = {chi2_sf(chi2, dof):.2f}; largest |z| = {abs(worst[0]):.2f} at s = {worst[1]:.3f}")
        # The first layers of fluid, which the shell shapes, and the far bins, which the other
        # bacteria's and the chains' places in each run shape.
        for lo, hi in [(0.0, LAYERS), (LAYERS, float("inf"))]:
            zs = [r["z"] for r in rows[-len(pa):] if lo < r["s"] <= hi and (r["err_wall"] > 0 or r["err_none"] > 0)]
            if zs:
                c2 = sum(z * z for z in zs)
                print(f"  s in ({lo}, {hi}]: χ² = {c2:.1f} on {len(zs)} bins (p = {chi2_sf(c2, len(zs)):.2f}), "
                      f"largest |z| = {max(map(abs, zs)):.2f}, mean z = {sum(zs) / len(zs):+.2f}")
        inner = [(float(x["s"]), float(x["density"]), float(y["density"])) for x, y in zip(pa, pb)
                 if -1.0 < float(x["s"]) <= 0]
        print("inside the surface, s in (−1, 0]: mean density wall %.4f, none %.4f" % (
            sum(v[1] for v in inner) / len(inner), sum(v[2] for v in inner) / len(inner)))
    path = os.path.join(sweep, "surface_density_compare.csv")
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["wall_run", "none_run", "s", "density_wall", "err_wall", "density_none",
                                          "err_none", "z"])
        w.writeheader()
        w.writerows(rows)
    print(f"\nwrote {path}")


studyio.run(main)

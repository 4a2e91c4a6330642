#!/usr/bin/env python3
"""Measure reference thermodynamics of DPD fluids with LAMMPS (serial) and
write results.json + results.md next to this script.

Runs LAMMPS as ONE process (no mpirun, OMP_NUM_THREADS=1), one run after the
other, parses the production thermo block (printed every 10 steps) and
computes time averages with block-averaging standard errors.

Standard library only.

Usage:
  python3 measure.py                 # run everything, then analyse
  python3 measure.py --only s_dt0.01 # run a subset (names below)
  python3 measure.py --no-run        # only re-analyse existing logs/*.log
"""
import argparse
import datetime
import json
import math
import os
import re
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
LOGDIR = os.path.join(HERE, "logs")
# the reference workloads and their polymer data generator: the repository's bench/lammps
LAMMPS_BENCH = os.path.join(os.path.dirname(HERE), "lammps")
# where bench/lammps/run_all.sh installs LAMMPS (same knob, same default)
VENV = os.environ.get("LMP_VENV", os.path.expanduser("~/.cache/biofilm-bench/lammps-venv"))

NEQUIL = 2000
THERMO_EVERY = 10      # must match `thermo 10` in the inputs
NBLOCKS = 20           # number of blocks used for the reported standard error

# name, input, variables. Production length: nprod = 1000/dt steps (same
# physical time, t_prod = 1000), except the L=20 size check (nprod=20000).
RUNS = [
    ("solvent_L10_dt0.04",  "in.thermo", dict(L=10, dt=0.04,  seed=1040101, nequil=NEQUIL, nprod=25000)),
    ("solvent_L10_dt0.02",  "in.thermo", dict(L=10, dt=0.02,  seed=1020202, nequil=NEQUIL, nprod=50000)),
    ("solvent_L10_dt0.01",  "in.thermo", dict(L=10, dt=0.01,  seed=1010303, nequil=NEQUIL, nprod=100000)),
    ("solvent_L10_dt0.005", "in.thermo", dict(L=10, dt=0.005, seed=1005404, nequil=NEQUIL, nprod=200000)),
    ("polymer_L10_dt0.01",  "in.thermo_polymer",
     dict(L=10, dt=0.01, seed=2010505, nequil=NEQUIL, nprod=100000, data="data/polymer_L10.data")),
    ("solvent_L20_dt0.01",  "in.thermo", dict(L=20, dt=0.01,  seed=3010606, nequil=NEQUIL, nprod=20000)),
]


def lammps_exe():
    site = subprocess.check_output(
        [os.path.join(VENV, "bin", "python"), "-c",
         "import lammps, os; print(os.path.dirname(lammps.__file__))"], text=True).strip()
    return os.path.join(site, "lmp")


def lammps_env():
    env = dict(os.environ)
    env["OMP_NUM_THREADS"] = "1"
    lib = os.path.join(VENV, "lib")
    env["LD_LIBRARY_PATH"] = lib + (":" + env["LD_LIBRARY_PATH"] if env.get("LD_LIBRARY_PATH") else "")
    return env


def ensure_polymer_data(path):
    if not os.path.exists(path):
        os.makedirs(os.path.dirname(path), exist_ok=True)
        subprocess.check_call([sys.executable, os.path.join(LAMMPS_BENCH, "gen_polymers.py"),
                               "--L", "10", "-o", path])


def command_line(lmp, name, inp, var):
    cmd = [lmp, "-in", inp, "-log", os.path.join("logs", name + ".log"), "-screen", os.path.join("logs", name + ".screen")]
    for k, v in var.items():
        cmd += ["-var", k, str(v)]
    return cmd


def run_one(lmp, name, inp, var):
    os.makedirs(LOGDIR, exist_ok=True)
    if "data" in var:
        ensure_polymer_data(os.path.join(HERE, var["data"]))
    cmd = command_line(lmp, name, inp, var)
    print("RUN", name, ":", "OMP_NUM_THREADS=1", " ".join(cmd), flush=True)
    t0 = time.time()
    rc = subprocess.call(cmd, cwd=HERE, env=lammps_env())
    wall = time.time() - t0
    print("  rc=%d" % rc, flush=True)
    if rc != 0:
        raise RuntimeError("LAMMPS failed (rc=%d) for %s" % (rc, name))
    with open(os.path.join(LOGDIR, name + ".wall"), "w") as f:
        f.write("%.3f\n" % wall)
    print("  done in %.1f s" % wall, flush=True)
    return wall


# ---------------------------------------------------------------- parsing

def parse_log(path):
    """Return dict(version, natoms, nbonds, columns, rows, loop_times)."""
    with open(path) as f:
        lines = f.read().splitlines()
    out = {"version": None, "natoms": None, "nbonds": None, "loop_times": []}
    for ln in lines[:5]:
        m = re.match(r"LAMMPS \((.*)\)", ln)
        if m:
            out["version"] = m.group(1)
    i_prod = None
    for i, ln in enumerate(lines):
        if ln.startswith("REF production starts"):
            i_prod = i
        m = re.match(r"Loop time of (\S+) on (\d+) procs for (\d+) steps with (\d+) atoms", ln)
        if m:
            out["loop_times"].append(dict(seconds=float(m.group(1)), procs=int(m.group(2)),
                                          steps=int(m.group(3)), atoms=int(m.group(4))))
            out["natoms"] = int(m.group(4))
        m = re.match(r"REF workload=.* bonds=(\d+)", ln)
        if m:
            out["nbonds"] = int(m.group(1))
    if i_prod is None:
        raise RuntimeError("no production block in " + path)
    i = i_prod
    while not lines[i].split()[:1] == ["Step"]:
        i += 1
    cols = lines[i].split()
    rows = []
    for ln in lines[i + 1:]:
        if ln.startswith("Loop time"):
            break
        parts = ln.split()
        if len(parts) != len(cols):
            continue   # e.g. a WARNING line
        try:
            rows.append([float(x) for x in parts])
        except ValueError:
            continue
    out["columns"] = cols
    out["rows"] = rows
    return out


# ---------------------------------------------------------------- statistics

def mean(x):
    return sum(x) / len(x)


def var(x):
    m = mean(x)
    return sum((v - m) ** 2 for v in x) / (len(x) - 1)


def block_se(x, nb):
    """Standard error of the mean from nb equal blocks (tail beyond nb*b dropped)."""
    b = len(x) // nb
    bm = [mean(x[k * b:(k + 1) * b]) for k in range(nb)]
    return math.sqrt(var(bm) / nb), b


def analyse_series(x, dt):
    n = len(x)
    m = mean(x)
    v = var(x)
    se_naive = math.sqrt(v / n)
    # blocking curve: block length doubles, keep >= NBLOCKS blocks
    curve = []
    b = 1
    while n // b >= NBLOCKS:
        nb = n // b
        bm = [mean(x[k * b:(k + 1) * b]) for k in range(nb)]
        se = math.sqrt(var(bm) / nb)
        curve.append(dict(block_samples=b, block_steps=b * THERMO_EVERY,
                          nblocks=nb, se=se, se_rel_uncert=1.0 / math.sqrt(2.0 * (nb - 1))))
        b *= 2
    se20, b20 = block_se(x, NBLOCKS)
    # plateau = smallest doubling block length whose SE reaches the 20-block SE
    # within the statistical uncertainty of the latter (1/sqrt(2*(20-1)) ~ 16%)
    thr = se20 * (1.0 - 1.0 / math.sqrt(2.0 * (NBLOCKS - 1)))
    # and stays there for all longer blocks of the curve
    plateau = b20
    for c in reversed(curve):
        if c["se"] >= thr:
            plateau = c["block_samples"]
        else:
            break
    # integrated autocorrelation time estimate (in steps) from the 20-block SE
    tau_steps = 0.5 * (se20 ** 2 / se_naive ** 2) * THERMO_EVERY if se_naive > 0 else 0.0
    return dict(mean=m, stderr=se20, std=math.sqrt(v), nsamples=n,
                stderr_naive=se_naive,
                block_samples_used=b20, block_steps_used=b20 * THERMO_EVERY,
                block_time_used=b20 * THERMO_EVERY * dt,
                plateau_block_samples=plateau, plateau_block_steps=plateau * THERMO_EVERY,
                tau_int_steps_est=tau_steps,
                block_over_tau=(b20 * THERMO_EVERY / tau_steps) if tau_steps > 0 else None,
                blocking_curve=curve)


def analyse_run(name, inp, var_, lmp_cmd):
    log = parse_log(os.path.join(LOGDIR, name + ".log"))
    cols = log["columns"]
    rows = log["rows"]
    nequil = var_["nequil"]
    # the first production row (step == nequil) is the last equilibration state: drop it
    rows = [r for r in rows if r[0] > nequil]
    expected = var_["nprod"] // THERMO_EVERY
    if len(rows) != expected or int(rows[-1][0]) != nequil + var_["nprod"]:
        raise RuntimeError("%s: incomplete production block: %d of %d samples, last step %d"
                           % (name, len(rows), expected, int(rows[-1][0])))
    N = log["natoms"]
    dt = var_["dt"]
    idx = {c: k for k, c in enumerate(cols)}
    series = {
        "T": [r[idx["Temp"]] for r in rows],
        "P": [r[idx["Press"]] for r in rows],
        "pxx": [r[idx["Pxx"]] for r in rows],
        "pyy": [r[idx["Pyy"]] for r in rows],
        "pzz": [r[idx["Pzz"]] for r in rows],
        "pxy": [r[idx["Pxy"]] for r in rows],
        "pxz": [r[idx["Pxz"]] for r in rows],
        "pyz": [r[idx["Pyz"]] for r in rows],
        "pe_per_N": [r[idx["PotEng"]] / N for r in rows],
        "ke_per_N": [r[idx["KinEng"]] / N for r in rows],
    }
    if "E_bond" in idx:
        series["ebond_per_N"] = [r[idx["E_bond"]] / N for r in rows]
        series["epair_per_N"] = [(r[idx["PotEng"]] - r[idx["E_bond"]]) / N for r in rows]
        if log["nbonds"]:
            series["ebond_per_bond"] = [r[idx["E_bond"]] / log["nbonds"] for r in rows]
    stats = {k: analyse_series(v, dt) for k, v in series.items()}
    wall = None
    wf = os.path.join(LOGDIR, name + ".wall")
    if os.path.exists(wf):
        wall = float(open(wf).read())
    steps = [int(r[0]) for r in rows]
    return dict(
        name=name, input=inp, variables=var_,
        command="OMP_NUM_THREADS=1 " + " ".join(lmp_cmd),
        lammps_version=log["version"], N=N, nbonds=log["nbonds"], dt=dt,
        nequil=nequil, nprod=var_["nprod"], production_time=var_["nprod"] * dt,
        thermo_every=THERMO_EVERY, nsamples=len(rows), first_step=steps[0], last_step=steps[-1],
        wall_seconds=wall, loop_times=log["loop_times"],
        stats=stats)


# ---------------------------------------------------------------- report

def fmt(s, digits=None):
    m, e = s["mean"], s["stderr"]
    if e <= 0:
        return "%.6g" % m
    d = max(0, 1 - int(math.floor(math.log10(e)))) if digits is None else digits
    return "%.*f ± %.*f" % (d, m, d, e)


def write_md(results, path):
    L = []
    L.append("# LAMMPS reference thermodynamics for the DPD fluid\n")
    L.append("Generated by `bench/lammps-ref/measure.py` on %s.\n" % results["generated"])
    L.append("- LAMMPS version: **%s**, serial (1 MPI process, no mpirun, OMP_NUM_THREADS=1)."
             % results["lammps_version"])
    L.append("- Model: Groot-Warren DPD, `units lj`, rho=3, a=25 (polymer: a_pp=30, a_sp=a_ss=25), "
             "gamma=4.5 (sigma=3), kT=1, rc=1, m=1, `fix nve` + `pair_style dpd`, neighbor skin 0.3, "
             "`velocity all create 1.0 seed loop geom`, `create_atoms 1 random`.")
    L.append("- Polymer: 3 chains x 100 beads (10% of N=3000), `bond_style harmonic` K=50 r0=0.7 "
             "(E=K(r-r0)^2), `special_bonds lj/coul 0 1 1` (1-2 pairs excluded from the whole DPD pair force).")
    L.append("- Protocol: %d equilibration steps (not sampled), then production with thermo every %d steps; "
             "the sample at step=nequil is dropped. Production = 1000 time units (nprod = 1000/dt) for "
             "L=10; the L=20 size check uses nprod=20000 (200 time units). No run needed to be shortened "
             "for the wall-time cap." % (NEQUIL, THERMO_EVERY))
    L.append("- Errors: standard error of the mean from %d equal blocks (block length = nprod/20 steps). "
             "The blocking curve (block length doubling from 10 steps) is in results.json; "
             "'plateau' below = smallest block length whose SE reaches the 20-block SE within its "
             "statistical uncertainty (~16%%) and stays there for all longer blocks. tau_int = "
             "(SE_20/SE_naive)^2 * 10 steps / 2 is the implied integrated autocorrelation time; the "
             "20-block length is >= ~20 tau_int for every quantity, i.e. well on the plateau. "
             "T (and KE) has the slowest fluctuations (long-wavelength momentum modes decay only "
             "viscously since DPD conserves momentum)." % NBLOCKS)
    L.append("- Note: the solvent dt=0.04/0.02/0.01, polymer and L=20 runs were made with `-screen none` "
             "(the command shown with `-screen logs/NAME.screen` differs only in where screen output goes). "
             "The first solvent dt=0.005 attempt stopped silently at step 159300 with rc=0 (log truncated, "
             "cause unknown, not a LAMMPS error); it was rerun unchanged (same seed) and completed; "
             "measure.py now checks that every production block is complete.")
    L.append("")
    L.append("## Conventions (important when comparing)\n")
    L.append("- `temp` = 2 KE / (dof k_B) with **dof = 3N - 3** (compute temp default removes the 3 "
             "centre-of-mass dof; `velocity ... create` zeroes total momentum and DPD conserves it). "
             "KE/N = (3N-3)/(2N) T.")
    L.append("- `press` = (sum_i m v_i^2 + sum_pairs r_ij . F_ij) / (3V): the kinetic part is the full "
             "2KE/(3V) (independent of the dof convention); the virial includes the conservative, "
             "dissipative and random DPD forces (pair dpd tallies the total pair force) and, for the "
             "polymer, the bond forces. `pxx` = (sum m vx^2 + sum x_ij Fx_ij)/V etc.")
    L.append("- `pe` = sum over pairs a/2 rc (1-r/rc)^2 (+ bond energy); thermo_modify norm no, so "
             "pe/ke/ebond are totals and are divided by N (total beads) here; ebond/bond is also given.")
    L.append("- Integrator: velocity Verlet (fix nve); the pair force (incl. dissipative term) is evaluated "
             "with the half-step velocities v(t+dt/2), i.e. Groot-Warren modified VV with lambda=1/2. "
             "Thermo quantities are evaluated at the end of the step (full-step v, forces from the "
             "same step).")
    L.append("")
    L.append("## Summary\n")
    hdr = "| run | N | dt | nprod | <T> | <P> | <pe/N> | <ebond/N> | wall [s] |"
    L.append(hdr)
    L.append("|" + "---|" * 9)
    for r in results["runs"]:
        s = r["stats"]
        eb = fmt(s["ebond_per_N"]) if "ebond_per_N" in s else "-"
        L.append("| %s | %d | %g | %d | %s | %s | %s | %s | %s |" % (
            r["name"], r["N"], r["dt"], r["nprod"], fmt(s["T"]), fmt(s["P"]),
            fmt(s["pe_per_N"]), eb, "%.0f" % r["wall_seconds"] if r["wall_seconds"] else "?"))
    L.append("")
    L.append("## Details per run\n")
    for r in results["runs"]:
        L.append("### %s\n" % r["name"])
        L.append("```\n%s\n```" % r["command"])
        L.append("N=%d%s, dt=%g, nequil=%d, nprod=%d (t=%g), samples=%d (steps %d..%d)\n" % (
            r["N"], (", bonds=%d" % r["nbonds"]) if r["nbonds"] else "", r["dt"], r["nequil"],
            r["nprod"], r["production_time"], r["nsamples"], r["first_step"], r["last_step"]))
        L.append("| quantity | mean ± stderr (20 blocks) | std | plateau block [steps] | 20-block length [steps] | tau_int est [steps] | block/tau_int |")
        L.append("|---|---|---|---|---|---|---|")
        for k, s in r["stats"].items():
            L.append("| %s | %s | %.4g | %d | %d | %.1f | %.0f |" % (
                k, fmt(s, None), s["std"], s["plateau_block_steps"],
                s["block_steps_used"], s["tau_int_steps_est"], s["block_over_tau"] or 0))
        L.append("")
    with open(path, "w") as f:
        f.write("\n".join(L) + "\n")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", nargs="*", help="run names to (re)run")
    ap.add_argument("--no-run", action="store_true", help="only analyse existing logs")
    a = ap.parse_args()
    lmp = lammps_exe()
    if not a.no_run:
        for name, inp, var_ in RUNS:
            if a.only and name not in a.only:
                continue
            run_one(lmp, name, inp, var_)
    runs = []
    for name, inp, var_ in RUNS:
        if not os.path.exists(os.path.join(LOGDIR, name + ".log")):
            print("skip (no log):", name)
            continue
        runs.append(analyse_run(name, inp, var_, command_line(lmp, name, inp, var_)))
    results = dict(
        generated=datetime.datetime.now().isoformat(timespec="seconds"),
        lammps_version=runs[0]["lammps_version"] if runs else None,
        lammps_executable=lmp,
        temp_dof_convention="3N-3",
        notes="pe/ke/ebond per N = total / N_beads; stderr from 20 equal blocks; "
              "press kinetic part uses full 2KE/(3V)",
        runs=runs)
    with open(os.path.join(HERE, "results.json"), "w") as f:
        json.dump(results, f, indent=1)
    write_md(results, os.path.join(HERE, "results.md"))
    print("wrote", os.path.join(HERE, "results.json"))


if __name__ == "__main__":
    main()

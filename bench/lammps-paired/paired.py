"""LAMMPS and biofilm run by run, alternating, on the benchmark workloads (the fairest ratio on a
noisy host: each pair of runs sees about the same load).

Usage: [LMODE=mpi2|omp2] [CASES=solvent20,solvent40,polymer20] python3 bench/lammps-paired/paired.py [ROUNDS] [BIOFILM_BINARY...]
A binary written mpi2:PATH runs as `mpirun -np 2 PATH bench ... --threads 1` (a build with
`--features mpi`, under the system's Open MPI), the others `--threads 2`.
Needs the LAMMPS that `bench/lammps/run_all.sh` installs (~/.cache/biofilm-bench) and its
polymer data files. LAMMPS runs `mpirun -np 2` (LMODE=omp2: one rank with 2 OpenMP threads), ours
`--threads 2`; 200 warm-up steps each. CASES picks workloads (default all three).
"""
import json, os, re, subprocess, sys, time
LMP = os.path.expanduser("~/.cache/biofilm-bench/lammps-venv/bin/lmp")
MPI = os.path.expanduser("~/.cache/biofilm-bench/lammps-venv/bin/mpirun")
IN = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "lammps")
DATA = os.path.expanduser("~/.cache/biofilm-bench/lammps/data")
LOG = "/tmp/biofilm-paired/log.lammps"
os.makedirs(os.path.dirname(LOG), exist_ok=True)
cases = [c for c in [("solvent", 20, 2000), ("solvent", 40, 400), ("polymer", 20, 2000)] if os.environ.get("CASES", "all") == "all" or f"{c[0]}{c[1]}" in os.environ["CASES"].split(",")]
rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 3
bins = sys.argv[2:] or ["target/release/biofilm"]
MODE = os.environ.get("LMODE", "mpi2")  # mpi2: 2 MPI ranks; omp2: 1 rank, 2 OpenMP threads
def lammps(w, L, n, rep):
    args = [LMP, "-in", f"{IN}/in.{w}", "-log", LOG, "-screen", "none", "-nocite",
            "-var", "L", str(L), "-var", "nwarm", "200", "-var", "nsteps", str(n), "-var", "seed", str(4928459 + rep)]
    if w != "solvent":
        args += ["-var", "data", f"{DATA}/polymer_L{L}.data"]
    if MODE == "omp2":
        args = args[:1] + ["-sf", "omp", "-pk", "omp", "2"] + args[1:]
        env = dict(os.environ, OMP_NUM_THREADS="2")
    else:
        args = [MPI, "-np", "2"] + args
        env = dict(os.environ, OMP_NUM_THREADS="1")
    subprocess.run(args, env=env, cwd=os.path.dirname(LOG), check=True, stdout=subprocess.DEVNULL)
    txt = open(LOG).read()
    m = re.findall(r"Loop time of ([\d.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", txt)[-1]
    return int(m[3]) * int(m[2]) / float(m[0])
def ours(b, w, L, n):
    if b.startswith("mpi2:"):
        env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
        cmd = ["mpirun", "-np", "2", b[5:], "bench", w, "--box", str(L), "--steps", str(n), "--threads", "1"]
    else:
        env, cmd = os.environ, [b, "bench", w, "--box", str(L), "--steps", str(n), "--threads", "2"]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env).stdout
    return json.loads(out)["atom_steps_per_s"]
for w, L, n in cases:
    for rep in range(rounds):
        l = lammps(w, L, n, rep)
        row = [f"{time.strftime('%H:%M:%S')} {w} L={L} round {rep}: LAMMPS {MODE} {l/1e6:.2f} M"]
        for b in bins:
            o = ours(b, w, L, n)
            row.append(f"{b.split(':')[0] if b.startswith('mpi2:') else ''}{os.path.basename(b)} {o/1e6:.2f} M ({o/l:.2f}x)")
        print(", ".join(row), flush=True)

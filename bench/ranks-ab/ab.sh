#!/usr/bin/env bash
# Two ranks against two threads, and one MPI build against another, run by run, alternating:
# each round runs `mpirun -np 2 OLD`, `mpirun -np 2 NEW` (both `--threads 1`) and `NEW
# --threads 2` on `bench solvent --box 40 --steps 300`, and prints the three rates and their
# ratios (the per-round ratios are what a noisy host leaves comparable).
# Usage: ROUNDS=8 bash bench/ranks-ab/ab.sh OLD_BINARY NEW_BINARY   (builds with --features mpi)
set -euo pipefail
old=$1 new=$2
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
rate() { "$@" 2>/dev/null | grep -E '"atom_steps_per_s"' | tr -dc '0-9.'; }
for i in $(seq 1 "${ROUNDS:-8}"); do
    a=$(rate mpirun -np 2 --bind-to core "$old" bench solvent --box 40 --threads 1 --steps 300)
    b=$(rate mpirun -np 2 --bind-to core "$new" bench solvent --box 40 --threads 1 --steps 300)
    t=$(rate "$new" bench solvent --box 40 --threads 2 --steps 300)
    python3 -c "a, b, t = $a, $b, $t; print(f'$i old {a/1e6:.2f} new {b/1e6:.2f} threads {t/1e6:.2f}  new/old {b/a:.3f} new/threads {b/t:.3f} old/threads {a/t:.3f}')"
done

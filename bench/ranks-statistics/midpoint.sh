#!/usr/bin/env bash
# The long step (shardlow-midpoint, dt = 0.04, 8 bond substeps) in one process against 2 MPI
# ranks, statistically: the small biofilm of .ci/mpi/small-biofilm.toml with the default
# kinetics (τ_G = 2, ν = 20), 20 τ0 of equilibration and 100 τ0 of production, four seeds in
# one process (1–4) and four others on 2 ranks (5–8); prints the steady-state means of N_pp,
# N_pb, T and x with the error of the replicas' scatter and the z of their difference. About 2
# minutes on 2 cores. Usage: bash bench/ranks-statistics/midpoint.sh MPI_BIOFILM_BINARY [DIR]
set -euo pipefail
bin=$(realpath "${1:?the biofilm binary of a build with --features mpi}")
dir=${2:-$(mktemp -d)}
here=$(cd "$(dirname "$0")/../.." && pwd)
mkdir -p "$dir/runs"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
sed -e 's/^integrator = .*/integrator = "shardlow-midpoint"/' -e 's/^dt = .*/dt = 0.04/' \
    -e 's/^bond_substeps = .*/bond_substeps = 8/' -e 's/^skin = .*/skin = 0.45/' -e '/^tau_g/d' \
    -e '/^attempt_frequency/d' -e 's/^equilibration = .*/equilibration = 20.0/' \
    -e 's/^production = .*/production = 100.0/' -e 's/^thermo_every = .*/thermo_every = 0.2/' \
    -e 's/^checkpoint_every = .*/checkpoint_every = 20.0/' -e 's/^trajectory_every = .*/trajectory_every = 20.0/' \
    "$here/.ci/mpi/small-biofilm.toml" > "$dir/base.toml"
for s in 1 2 3 4; do
    sed "s/^threads = .*/threads = 1\nseed = $s/" "$dir/base.toml" > "$dir/one$s.toml"
    sed "s/^threads = .*/threads = 1\nseed = $((s + 4))/" "$dir/base.toml" > "$dir/two$s.toml"
    "$bin" run "$dir/one$s.toml" --out "$dir/runs/one$s" --quiet > /dev/null 2>&1 &
    mpirun --oversubscribe -np 2 "$bin" run "$dir/two$s.toml" --out "$dir/runs/two$s" --quiet > /dev/null 2>&1
    wait
done
python3 - "$dir" <<'PY'
import json, statistics as st, sys
d = sys.argv[1]
for k in ("n_pp", "n_pb", "temperature", "x"):
    m = {}
    for g in ("one", "two"):
        v = [json.load(open(f"{d}/runs/{g}{s}/summary.json"))["steady"][k]["mean"] for s in (1, 2, 3, 4)]
        m[g] = (st.mean(v), st.stdev(v) / 2)
    (a, ea), (b, eb) = m["one"], m["two"]
    print(f"{k}: one process {a:.4f} ± {ea:.4f}, 2 ranks {b:.4f} ± {eb:.4f}, z = {(a - b) / (ea**2 + eb**2) ** 0.5:+.2f}")
PY

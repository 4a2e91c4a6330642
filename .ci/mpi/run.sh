#!/usr/bin/env bash
# The MPI build and its checks: installs Open MPI from Debian (libopenmpi-dev and libclang-dev
# to build rsmpi, openmpi-bin for mpirun), builds with `--features mpi` in the default target
# directory (the third-party crates built for the tests are reused: only rsmpi and our own
# crates are compiled again), copies the two programs to target/mpi-bin (the next plain build
# puts its own `biofilm` back in target/release), and runs the domain decomposition's checks
# under mpirun on 1, 2, 3 and 4 ranks (oversubscribing the cores): solvent, polymer, rigid rods,
# rods under shear, a state moved between rank counts; then the CLI's bench, and `biofilm run`
# on 2 ranks and killed on 2 and resumed on 3 against the same run in one process.
set -euo pipefail
cd "$(dirname "$0")/../.."
bash .ci/mpi/install.sh
# Open MPI refuses to start as root without these (CI runs as root).
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
cargo build --release -p biofilm-engine --features mpi --example mpi_check
cargo build --release -p biofilm-cli --features mpi
mkdir -p target/mpi-bin
cp target/release/examples/mpi_check target/release/biofilm target/mpi-bin/
check=target/mpi-bin/mpi_check
for n in 1 2 3 4; do
    mpirun --oversubscribe -np "$n" "$check"
done
mpirun --oversubscribe -np 4 "$check" 2x2x1
mpirun --oversubscribe -np 3 "$check" 3x1x1
# A run stopped on 2 ranks resumes on 2 (bit for bit), 3 and 1 ranks.
state=$(mktemp -d)/state.json
mpirun --oversubscribe -np 2 "$check" --write-state "$state"
for n in 2 3 1; do
    mpirun --oversubscribe -np "$n" "$check" --resume "$state"
done
# The CLI under mpirun: rank 0 prints one JSON object.
out=$(mpirun --oversubscribe -np 2 target/mpi-bin/biofilm bench polymer --box 12 --steps 50 --warmup 10)
echo "$out" | grep -q '"ranks": 2' || { echo "bench under mpirun did not report 2 ranks: $out"; exit 1; }
out=$(mpirun --oversubscribe -np 2 target/mpi-bin/biofilm bench biofilm --steps 250 --warmup 5)
echo "$out" | grep -q '"kinetics_fraction"' || { echo "the biofilm bench under mpirun ran no kinetics: $out"; exit 1; }
# `biofilm run` under mpirun writes what one process writes: the same samples of N_pp and N_pb
# and the same crosslink events (T and P agree to the last printed digit or so: the forces are
# summed in another order; crates/model/tests/integration/run_on_ranks.rs checks them).
bin=target/mpi-bin/biofilm
runs=$(mktemp -d)
"$bin" run .ci/mpi/small-biofilm.toml --out "$runs/one" --quiet > /dev/null
mpirun --oversubscribe -np 2 "$bin" run .ci/mpi/small-biofilm.toml --out "$runs/two" --quiet > /dev/null
mpirun --oversubscribe -np 2 "$bin" run .ci/mpi/small-biofilm.toml --out "$runs/moved" --quiet --stop-after 270
mpirun --oversubscribe -np 3 "$bin" run --resume "$runs/moved" --quiet --ranks-grid 1x1x3 > /dev/null
# For a fixed grid, the thread count per rank changes no bit of the output.
sed 's/^threads = 1/threads = 2/' .ci/mpi/small-biofilm.toml > "$runs/threads2.toml"
mpirun --oversubscribe -np 2 "$bin" run "$runs/threads2.toml" --out "$runs/two-threads2" --quiet > /dev/null
for f in timeseries.csv events.csv trajectory.gsd; do
    cmp "$runs/two/$f" "$runs/two-threads2/$f" || { echo "2 ranks: $f differs between 1 and 2 threads per rank"; exit 1; }
done
grep -q '"ranks": 3' "$runs/moved/version.json" || { echo "the resumed run did not run on 3 ranks"; exit 1; }
for r in two moved; do
    cmp <(cut -d, -f1,8,9,13 "$runs/one/timeseries.csv") <(cut -d, -f1,8,9,13 "$runs/$r/timeseries.csv") \
        || { echo "biofilm run under mpirun ($r): N_pp, N_pb differ from one process"; exit 1; }
    cmp <(cut -d, -f2-5 "$runs/one/events.csv") <(cut -d, -f2-5 "$runs/$r/events.csv") \
        || { echo "biofilm run under mpirun ($r): crosslink events differ from one process"; exit 1; }
    [ -f "$runs/$r/summary.json" ] || { echo "biofilm run under mpirun ($r) wrote no summary"; exit 1; }
done
# The accurate integration (shardlow-midpoint with bond substeps: the sweep in colour stages
# across ranks, the substeps' ghost refreshes) under mpirun: a fixed grid gives the same bytes
# on 1 and 2 threads per rank, and a run killed on 2 ranks resumes on 2 byte for byte.
sed -e 's/^integrator = .*/integrator = "shardlow-midpoint"/' -e 's/^dt = .*/dt = 0.025/' \
    -e 's/^bond_substeps = .*/bond_substeps = 4/' -e 's/^skin = .*/skin = 0.45/' \
    .ci/mpi/small-biofilm.toml > "$runs/midpoint.toml"
sed 's/^threads = 1/threads = 2/' "$runs/midpoint.toml" > "$runs/midpoint-threads2.toml"
mpirun --oversubscribe -np 2 "$bin" run "$runs/midpoint.toml" --out "$runs/mid" --quiet > /dev/null
mpirun --oversubscribe -np 2 "$bin" run "$runs/midpoint-threads2.toml" --out "$runs/mid-threads2" --quiet > /dev/null
mpirun --oversubscribe -np 2 "$bin" run "$runs/midpoint.toml" --out "$runs/mid-moved" --quiet --stop-after 108
mpirun --oversubscribe -np 2 "$bin" run --resume "$runs/mid-moved" --quiet > /dev/null
for r in mid-threads2 mid-moved; do
    for f in timeseries.csv events.csv trajectory.gsd; do
        cmp "$runs/mid/$f" "$runs/$r/$f" || { echo "midpoint on 2 ranks ($r): $f differs"; exit 1; }
    done
done
grep -q '"integrator": "shardlow-midpoint"\|integrator = "shardlow-midpoint"' "$runs/mid/config.toml" \
    || { echo "the midpoint run did not record its integrator"; exit 1; }
# An error on the ranks (here: the directory already holds a run) ends every rank with a message
# instead of leaving them waiting on each other.
if err=$(timeout 120 mpirun --oversubscribe -np 2 "$bin" run .ci/mpi/small-biofilm.toml --out "$runs/two" --quiet 2>&1); then
    echo "biofilm run under mpirun over a finished run did not fail"; exit 1
fi
echo "$err" | grep -q "already holds a run" || { echo "no error message from the ranks: $err"; exit 1; }
# A finished run on 2 ranks lengthened on 3 (from the checkpoint of its last step).
mpirun --oversubscribe -np 3 "$bin" run --resume "$runs/two" --production 6 --quiet > /dev/null
grep -q '"steps": 700' "$runs/two/summary.json" || { echo "the run lengthened under mpirun did not reach 7 τ0"; exit 1; }
# One sweep replica under mpirun (what `biofilm sweep --emit-slurm --tasks-per-point N` starts
# with srun) gives the replica a one-process sweep gives.
"$bin" sweep .ci/mpi/small-sweep.toml --out "$runs/sweep-ranks" --emit-slurm --tasks-per-point 2 > /dev/null
mpirun --oversubscribe -np 2 "$bin" sweep .ci/mpi/small-sweep.toml --out "$runs/sweep-ranks" --point 1 --replica 0 --quiet
"$bin" sweep .ci/mpi/small-sweep.toml --out "$runs/sweep-one" --point 1 --quiet --jobs 1 > /dev/null
cmp <(cut -d, -f1,8,9 "$runs/sweep-one/runs/p0001-r00/timeseries.csv") \
    <(cut -d, -f1,8,9 "$runs/sweep-ranks/runs/p0001-r00/timeseries.csv") \
    || { echo "a sweep replica under mpirun differs from the one-process sweep's"; exit 1; }
grep -q '"ranks": 2' "$runs/sweep-ranks/runs/p0001-r00/version.json" || { echo "the replica did not run on 2 ranks"; exit 1; }
echo "MPI checks passed"

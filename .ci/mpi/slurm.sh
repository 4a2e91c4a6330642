#!/usr/bin/env bash
# `biofilm run --emit-slurm --tasks 2` on the one-node Slurm cluster of .ci/slurm/start.sh, with
# the MPI build of .ci/mpi/run.sh: the emitted job, submitted with `sbatch --wait`, runs the small
# biofilm on 2 MPI ranks started by `srun --mpi=pmix`, and gives the samples of N_pp and N_pb of
# the same run in one process. Then a resubmission of the finished job does nothing, and a sweep
# emitted with --tasks-per-point 2 runs each replica on 2 ranks.
set -euo pipefail
cd "$(dirname "$0")/../.."
bin="$(pwd)/target/mpi-bin/biofilm"
runs=$(mktemp -d -p "$(pwd)/target")
"$bin" run .ci/mpi/small-biofilm.toml --out "$runs/one" --quiet > /dev/null
"$bin" run .ci/mpi/small-biofilm.toml --out "$runs/slurm" --emit-slurm --tasks 2
name="biofilm-ci-mpi-$$"
# Submits the emitted script $1 and waits (at most 300 s); on failure shows its Slurm logs.
submit() {
    local dir
    dir=$(dirname "$1")
    if ! timeout 300 sbatch --wait --job-name "$name" "$1"; then
        scancel --name "$name" || true
        cat "$dir"/slurm-*.out || true
        echo "$1 failed or did not finish within 300 s"
        exit 1
    fi
}
submit "$runs/slurm/run.slurm"
grep -q '"ranks": 2' "$runs/slurm/version.json" || { echo "the Slurm job did not run on 2 MPI ranks"; exit 1; }
cmp <(cut -d, -f1,8,9 "$runs/one/timeseries.csv") <(cut -d, -f1,8,9 "$runs/slurm/timeseries.csv") \
    || { echo "the run on 2 ranks under Slurm differs from the one-process run"; exit 1; }
submit "$runs/slurm/run.slurm"
grep -q "the run has finished" "$runs"/slurm/slurm-*.out || { echo "the resubmitted job did not see the run finished"; exit 1; }
# A sweep emitted with --tasks-per-point 2 (.ci/mpi/small-sweep.toml): each replica runs on 2
# MPI ranks and gives the one-process sweep's samples of N_pp and N_pb.
"$bin" sweep .ci/mpi/small-sweep.toml --out "$runs/sweep" --emit-slurm --tasks-per-point 2
submit "$runs/sweep/sweep.slurm"
"$bin" sweep .ci/mpi/small-sweep.toml --out "$runs/sweep-one" --quiet --jobs 1 > /dev/null
for run in p0000-r00 p0001-r00; do
    grep -q '"ranks": 2' "$runs/sweep/runs/$run/version.json" || { echo "sweep run $run did not run on 2 ranks"; exit 1; }
    cmp <(cut -d, -f1,8,9 "$runs/sweep-one/runs/$run/timeseries.csv") <(cut -d, -f1,8,9 "$runs/sweep/runs/$run/timeseries.csv") \
        || { echo "sweep run $run on 2 ranks under Slurm differs from the one-process sweep"; exit 1; }
done
rm -rf "$runs"
echo "MPI under Slurm passed"

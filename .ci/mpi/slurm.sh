#!/usr/bin/env bash
# `biofilm run --emit-slurm --tasks 2` on the one-node Slurm cluster of .ci/slurm/start.sh, with
# the MPI build of .ci/mpi/run.sh: the emitted job, submitted with `sbatch --wait`, runs the small
# biofilm on 2 MPI ranks started by `srun --mpi=pmix`, and gives the samples of N_pp and N_pb of
# the same run in one process. Then a resubmission of the finished job does nothing.
set -euo pipefail
cd "$(dirname "$0")/../.."
bin="$(pwd)/target/mpi/release/biofilm"
runs=$(mktemp -d -p "$(pwd)/target")
"$bin" run .ci/mpi/small-biofilm.toml --out "$runs/one" --quiet > /dev/null
"$bin" run .ci/mpi/small-biofilm.toml --out "$runs/slurm" --emit-slurm --tasks 2
name="biofilm-ci-mpi-$$"
if ! timeout 300 sbatch --wait --job-name "$name" "$runs/slurm/run.slurm"; then
    scancel --name "$name" || true
    cat "$runs"/slurm/slurm-*.out || true
    echo "the emitted MPI job failed or did not finish within 300 s"
    exit 1
fi
grep -q '"ranks": 2' "$runs/slurm/version.json" || { echo "the Slurm job did not run on 2 MPI ranks"; exit 1; }
cmp <(cut -d, -f1,8,9 "$runs/one/timeseries.csv") <(cut -d, -f1,8,9 "$runs/slurm/timeseries.csv") \
    || { echo "the run on 2 ranks under Slurm differs from the one-process run"; exit 1; }
timeout 120 sbatch --wait --job-name "$name" "$runs/slurm/run.slurm"
grep -q "the run has finished" "$runs"/slurm/slurm-*.out || { echo "the resubmitted job did not see the run finished"; exit 1; }
rm -rf "$runs"
echo "MPI under Slurm passed"

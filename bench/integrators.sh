#!/bin/bash
# Velocity Verlet against the Shardlow sweep on solvent 24 000, side by side: three alternating
# rounds at dt = 0.01, 0.02 (skin 0.3) and 0.04 (skin 0.45), on 1 and 2 threads. Prints
# "threads dt skin integrator round M-atom-steps/s steps-per-rebuild T kernel" per run.
# Usage: bash bench/integrators.sh [path/to/biofilm]   (default target/release/biofilm)
B=${1:-target/release/biofilm}
for threads in 1 2; do
  for dt in 0.01 0.02 0.04; do
    skin=0.3; [ "$dt" = 0.04 ] && skin=0.45
    steps=$(python3 -c "print(int(4/$dt))")
    for r in 1 2 3; do
      for integ in velocity-verlet shardlow; do
        "$B" bench solvent --box 20 --dt "$dt" --skin "$skin" --threads "$threads" --integrator "$integ" \
          --steps "$steps" --warmup 300 2>/dev/null | python3 -c "import json,sys; d=json.load(sys.stdin); print('$threads', '$dt', '$skin', '$integ', '$r', round(d['atom_steps_per_s']/1e6,3), round(d['steps_per_rebuild'],2), round(d['temperature'],4), d['kernels']['pair'])"
      done
    done
  done
done

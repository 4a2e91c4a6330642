#!/usr/bin/env bash
# What the bacteria's excluded-volume core costs: `bench biofilm` at the paper's composition
# (`--composition paper`, box near BOX, default 16) at the presets' long step (shardlow-midpoint,
# dt = 0.04, 8 bond substeps, skin 0.45) on 2 threads, with `--core wall` and `--core none`
# alternating run by run (the order flips every round), and the per-round ratio of the rates.
# Prints one line per round and the medians.
# Usage: ROUNDS=5 STEPS=2000 BOX=16 bash bench/core-cost/ab.sh [BINARY]
set -euo pipefail
exe=${1:-target/release/biofilm}
rate() {
    "$exe" bench biofilm --composition paper --box "${BOX:-16}" --threads 2 --dt 0.04 \
        --integrator shardlow-midpoint --bond-substeps 8 --skin 0.45 --steps "${STEPS:-2000}" \
        --warmup 200 --core "$1" 2>/dev/null | grep -E '"atom_steps_per_s"' | tr -dc '0-9.'
}
lscpu | grep -m1 'Model name'
ratios=()
for i in $(seq 1 "${ROUNDS:-5}"); do
    if (( i % 2 )); then w=$(rate wall); n=$(rate none); else n=$(rate none); w=$(rate wall); fi
    line=$(python3 -c "w, n = $w, $n; print(f'{w/1e6:.4f} {n/1e6:.4f} {w/n:.4f}')")
    echo "round $i: wall, none (10^6 bead-steps/s), wall/none: $line"
    ratios+=("$line")
done
printf '%s\n' "${ratios[@]}" | python3 -c "
import sys, statistics as s
rows = [list(map(float, l.split())) for l in sys.stdin]
print('median: wall %.4f, none %.4f (10^6 bead-steps/s); wall/none per round %.4f (range %.4f-%.4f)' % (
    s.median(r[0] for r in rows), s.median(r[1] for r in rows), s.median(r[2] for r in rows),
    min(r[2] for r in rows), max(r[2] for r in rows)))"

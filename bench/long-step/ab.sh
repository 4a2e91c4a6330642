#!/usr/bin/env bash
# The long step against velocity Verlet, phase by phase: `bench biofilm` at the paper's
# composition (`--composition paper`, box near BOX, default 20) on THREADS threads (default 2),
# velocity Verlet at dt = 0.01 (skin 0.3, the bench defaults) and the presets' long step
# (shardlow-midpoint, dt = 0.04, SUBSTEPS bond substeps (default 8), skin 0.45), alternating
# run by run for each binary given (the order flips every round). Prints, per run, the τ0 per
# second and the milliseconds per step in each phase (`phase_ms_per_step` of the JSON), then the
# medians and the ratio of the long step's τ0 per second to velocity Verlet's.
# Usage: ROUNDS=3 BOX=20 THREADS=2 bash bench/long-step/ab.sh [BINARY ...]
set -euo pipefail
exes=("$@")
[ ${#exes[@]} -gt 0 ] || exes=(target/release/biofilm)
box=${BOX:-20}
threads=${THREADS:-2}
# Steps: about a second or more of timed work on 2 cores at box 20, fewer at larger boxes.
vv_steps=${VV_STEPS:-800}
long_steps=${LONG_STEPS:-300}
run() { # exe integrator
    local exe=$1 what=$2
    if [ "$what" = vv ]; then
        "$exe" bench biofilm --composition paper --box "$box" --threads "$threads" \
            --steps "$vv_steps" --warmup 100 2>/dev/null
    else
        "$exe" bench biofilm --composition paper --box "$box" --threads "$threads" --dt 0.04 \
            --integrator shardlow-midpoint --bond-substeps "${SUBSTEPS:-8}" --skin 0.45 \
            --steps "$long_steps" --warmup 25 2>/dev/null
    fi
}
lscpu | grep -m1 'Model name'
out=$(mktemp)
for r in $(seq 1 "${ROUNDS:-3}"); do
    order=(vv long)
    (( r % 2 )) || order=(long vv)
    for exe in "${exes[@]}"; do
        for what in "${order[@]}"; do
            run "$exe" "$what" | python3 -c "
import json, sys
d = json.load(sys.stdin)
p = d.get('phase_ms_per_step') or {}
rate = d['steps'] * d['dt'] / d['wall_s']
phases = ' '.join(f'{k} {v:.3f}' for k, v in p.items())
print(f'$exe $what round $r: {rate:.4f} tau0/s, {d[\"n_beads\"]} beads, steps/rebuild {d[\"steps_per_rebuild\"]:.2f}; ms/step: {phases}')
" | tee -a "$out"
        done
    done
done
python3 - "$out" <<'PY'
import re, statistics, sys
rows = {}
for line in open(sys.argv[1]):
    m = re.match(r'(\S+) (vv|long) round \d+: ([0-9.]+) tau0/s', line)
    rows.setdefault((m[1], m[2]), []).append(float(m[3]))
for exe in dict.fromkeys(k[0] for k in rows):
    vv, lg = statistics.median(rows[(exe, 'vv')]), statistics.median(rows[(exe, 'long')])
    print(f'{exe}: median tau0/s velocity Verlet {vv:.4f}, long step {lg:.4f}, ratio {lg / vv:.3f}')
PY
rm -f "$out"

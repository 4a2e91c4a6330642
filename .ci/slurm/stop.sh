#!/usr/bin/env bash
# Stops the daemons that .ci/slurm/start.sh started (slurmd, slurmctld, munged), by their pid files.
set -uo pipefail
for pidfile in /run/slurmd.pid /run/slurmctld.pid /run/munge/munged.pid; do
    [ -f "$pidfile" ] || continue
    pid="$(cat "$pidfile")"
    kill -0 "$pid" 2>/dev/null || continue
    kill "$pid"
    for _ in $(seq 1 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
    kill -0 "$pid" 2>/dev/null && echo "stop.sh: $pidfile ($pid) still running" >&2
done
exit 0

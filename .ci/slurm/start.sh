#!/usr/bin/env bash
# Starts a one-node Slurm cluster on this machine (Debian 12, as root, no systemd needed): installs
# slurm-wlm and munge if missing, creates the munge key if missing, starts munged, writes
# /etc/slurm/slurm.conf from slurm.conf.in for this host, starts slurmctld and slurmd, and waits
# until the node is up. Idempotent: what already runs with this configuration is left alone.
# Used by .ci/run for crates/cli/tests/integration/slurm.rs; stop it again with .ci/slurm/stop.sh.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
wait_s="${SLURM_START_WAIT_S:-60}"

[ "$(id -u)" = 0 ] || { echo "start.sh: must run as root" >&2; exit 1; }

diagnostics() {
    echo "---- sinfo / scontrol show node" >&2
    sinfo -N -l 2>&1 | sed 's/^/  /' >&2 || true
    sinfo -R 2>&1 | sed 's/^/  /' >&2 || true
    scontrol show node 2>&1 | sed 's/^/  /' >&2 || true
    for f in /var/log/munge/munged.log /var/log/slurm/slurmctld.log /var/log/slurm/slurmd.log; do
        echo "---- tail $f" >&2
        tail -n 30 "$f" 2>&1 | sed 's/^/  /' >&2 || true
    done
}
fail() {
    echo "start.sh: $*" >&2
    diagnostics
    exit 1
}

# 1. Packages (slurm-wlm brings slurmctld, slurmd and slurm-client).
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v sbatch >/dev/null \
    || ! command -v munged >/dev/null; then
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -q
    apt-get install -y -q --no-install-recommends slurm-wlm munge
fi
echo "start.sh: $(slurmd -V), $(munged -V 2>&1 | awk "{print \$1}")"

# 2. munge: key and daemon.
key=/etc/munge/munge.key
if [ ! -s "$key" ]; then
    mkdir -p /etc/munge
    mungekey --create --keyfile="$key"
fi
chown munge:munge /etc/munge "$key"
chmod 700 /etc/munge
chmod 400 "$key"
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    install -d -o munge -g munge -m 755 /run/munge
    install -d -o munge -g munge -m 700 /var/lib/munge /var/log/munge
    runuser -u munge -- /usr/sbin/munged
    for _ in $(seq 1 50); do
        munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break
        sleep 0.2
    done
    munge -n | unmunge >/dev/null || fail "munged does not answer"
fi

# 3. slurm.conf for this host.
node="$(hostname -s)"
hw="$(slurmd -C | head -n 1 | sed 's/^NodeName=[^ ]* //')"
case "$hw" in *CPUs=*RealMemory=*) ;; *) fail "unexpected \`slurmd -C\` output: $hw" ;; esac
conf=/etc/slurm/slurm.conf
mkdir -p /etc/slurm
new="$(sed -e "s/@NODE@/$node/g" -e "s/@NODE_HW@/$hw/" "$here/slurm.conf.in")"
if [ -f "$conf" ] && ! grep -q '^ClusterName=biofilm-ci$' "$conf" && [ "${SLURM_START_FORCE:-0}" != 1 ]; then
    echo "start.sh: $conf is not ours (no ClusterName=biofilm-ci); not overwriting it" \
        "(SLURM_START_FORCE=1 to replace it)" >&2
    exit 1
fi
changed=0
if [ ! -f "$conf" ] || [ "$(cat "$conf")" != "$new" ]; then
    printf '%s\n' "$new" >"$conf"
    changed=1
fi
mkdir -p /var/spool/slurmctld /var/spool/slurmd /var/log/slurm

# 4. The daemons (as root, daemonised by themselves). A daemon that runs with an older
# configuration is restarted.
running() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }
stop() {
    if running "$1"; then
        local pid
        pid="$(cat "$1")"
        kill "$pid"
        for _ in $(seq 1 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
    fi
}
if [ "$changed" = 1 ]; then
    stop /run/slurmd.pid
    stop /run/slurmctld.pid
fi
if ! running /run/slurmctld.pid; then
    slurmctld || fail "slurmctld did not start"
fi
for _ in $(seq 1 50); do
    scontrol ping 2>/dev/null | grep -q 'is UP' && break
    sleep 0.2
done
scontrol ping | grep -q 'is UP' || fail "slurmctld does not answer"
if ! running /run/slurmd.pid; then
    slurmd -N "$node" || fail "slurmd did not start"
fi

# 5. Wait for the node: idle, or busy with jobs (a node that is down, drained or not responding,
# shown with a trailing `*`, is not ready).
start=$SECONDS
while :; do
    state="$(sinfo -h -n "$node" -o %T 2>/dev/null || true)"
    case "$state" in
        idle | mixed | allocated | completing) break ;;
    esac
    [ $((SECONDS - start)) -lt "$wait_s" ] || fail "node $node is '${state:-unknown}' after ${wait_s} s"
    sleep 1
done
echo "start.sh: node $node is $state ($hw); partition debug"

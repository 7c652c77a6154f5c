#!/bin/bash
# End-to-end check of the service under a real scheduler: brings up a single-node Slurm on this
# machine (Debian slurm-wlm + munge, as root), starts `phevlab serve` on loopback, submits a
# campaign (default campaigns/quick.yaml) through the REST API, runs two Slurm array tasks of
# pilot workers (pilot.sbatch) as the only workers, checks every output file against the
# embedded run (`phevlab run`), and stops every daemon it started.
#
#   deploy/slurm/e2e.sh [campaign.yaml]      (from the repository root; needs curl)
#
# Prints "SKIP: <reason>" and exits 0 where it cannot run (not root, no packages, no curl).
set -euo pipefail

CAMPAIGN="${1:-campaigns/quick.yaml}"
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$ROOT"
BIN="${PHEVLAB_BIN:-$ROOT/target/release/phevlab}"

skip() { echo "SKIP: $*"; exit 0; }
[ "$(id -u)" -eq 0 ] || skip "single-node Slurm needs root"
command -v curl >/dev/null || skip "curl is not installed"
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    if [ "${PHEVLAB_E2E_INSTALL:-1}" = 1 ] && command -v apt-get >/dev/null; then
        echo "installing slurm-wlm and munge"
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null
    fi
    command -v slurmctld >/dev/null || skip "slurm-wlm is not installed"
    command -v munged >/dev/null || skip "munge is not installed"
fi
[ -f "$CAMPAIGN" ] || { echo "no campaign file $CAMPAIGN" >&2; exit 1; }
if [ ! -x "$BIN" ]; then
    cargo build --release -p phevlab
fi

SCRATCH="$(mktemp -d /tmp/phevlab-slurm-e2e.XXXXXX)"
HOST="$(hostname -s)"
STARTED_MUNGE=0
SERVER_PID=""
cleanup() {
    set +e
    [ -n "${JOBID:-}" ] && SLURM_CONF="$SCRATCH/slurm.conf" scancel "$JOBID" 2>/dev/null
    [ -n "$SERVER_PID" ] && kill "$SERVER_PID" 2>/dev/null && wait "$SERVER_PID" 2>/dev/null
    for d in slurmd slurmctld; do
        [ -f "$SCRATCH/$d.pid" ] && kill "$(cat "$SCRATCH/$d.pid")" 2>/dev/null
    done
    if [ "$STARTED_MUNGE" = 1 ] && [ -f /run/munge/munged.pid ]; then
        kill "$(cat /run/munge/munged.pid)" 2>/dev/null
    fi
    sleep 1
    if [ "${PASSED:-0}" = 1 ]; then
        rm -rf "$SCRATCH"
        echo "stopped the daemons this script started"
    else
        echo "stopped the daemons this script started (logs kept in $SCRATCH)"
    fi
}
trap cleanup EXIT

# munge: a key, and munged running as user munge.
if [ ! -f /etc/munge/munge.key ]; then
    mungekey -c -f -k /etc/munge/munge.key
    chown munge:munge /etc/munge/munge.key
    chmod 400 /etc/munge/munge.key
fi
if ! pgrep -x munged >/dev/null; then
    mkdir -p /run/munge && chown munge:munge /run/munge
    runuser -u munge -- /usr/sbin/munged
    STARTED_MUNGE=1
fi

# slurm.conf: one node (this host), one partition, every path in the scratch folder.
CPUS="$(nproc)"
MEM_MB="$(awk '/MemTotal/ {print int($2 / 1024 * 0.8)}' /proc/meminfo)"
mkdir -p "$SCRATCH/state" "$SCRATCH/spool"
cat > "$SCRATCH/slurm.conf" <<CONF
ClusterName=phevlab-e2e
SlurmctldHost=$HOST
SlurmUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
StateSaveLocation=$SCRATCH/state
SlurmdSpoolDir=$SCRATCH/spool
SlurmctldPidFile=$SCRATCH/slurmctld.pid
SlurmdPidFile=$SCRATCH/slurmd.pid
SlurmctldLogFile=$SCRATCH/slurmctld.log
SlurmdLogFile=$SCRATCH/slurmd.log
SlurmctldPort=6817
SlurmdPort=6818
MpiDefault=none
SchedulerType=sched/backfill
NodeName=$HOST CPUs=$CPUS RealMemory=$MEM_MB State=UNKNOWN
PartitionName=e2e Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$SCRATCH/slurm.conf"
T0=$(date +%s)
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF"
for _ in $(seq 1 60); do
    sinfo -h -o %T 2>/dev/null | grep -qE '^(idle|mixed|allocated)' && break
    sleep 1
done
sinfo -h -o %T | grep -qE '^(idle|mixed|allocated)' || { echo "slurm did not come up"; cat "$SCRATCH"/slurm*.log; exit 1; }
echo "single-node slurm up in $(( $(date +%s) - T0 )) s: $(sinfo -h -o '%P %D %T %c')"

# The coordinator on loopback (no tokens: loopback only).
PORT="$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])' 2>/dev/null || echo 18080)"
URL="http://127.0.0.1:$PORT"
RUST_LOG=warn "$BIN" serve --db "$SCRATCH/queue.sqlite" --listen "127.0.0.1:$PORT" > "$SCRATCH/serve.out" 2>&1 &
SERVER_PID=$!
for _ in $(seq 1 50); do curl -sf "$URL/healthz" >/dev/null && break; sleep 0.2; done
CREATED="$(curl -sf -X POST -H 'content-type: application/yaml' --data-binary @"$CAMPAIGN" "$URL/v1/campaigns")"
ID="$(echo "$CREATED" | sed -n 's/.*"id":\([0-9]*\).*/\1/p')"
echo "submitted $CAMPAIGN: $CREATED"

# Two array tasks of pilot workers: the only workers of this campaign.
T1=$(date +%s)
JOBID="$(PHEVLAB_COORDINATOR="$URL" PHEVLAB_BIN="$BIN" PHEVLAB_IDLE_EXIT_S=5 \
    sbatch --parsable --array=0-1 --cpus-per-task=1 --chdir="$SCRATCH" \
    --output="$SCRATCH/pilot-%A_%a.out" deploy/slurm/pilot.sbatch)"
echo "sbatch job array $JOBID"
STATE=""
for _ in $(seq 1 1800); do
    STATUS="$(curl -sf "$URL/v1/campaigns/$ID")"
    STATE="$(echo "$STATUS" | sed -n 's/.*"state":"\([a-z]*\)".*/\1/p')"
    case "$STATE" in done|failed|cancelled) break ;; esac
    sleep 1
done
echo "campaign $ID $STATE after $(( $(date +%s) - T1 )) s: $STATUS"
[ "$STATE" = done ] || { echo "FAIL: campaign ended $STATE"; exit 1; }
for _ in $(seq 1 60); do [ -z "$(squeue -h -j "$JOBID" 2>/dev/null)" ] && break; sleep 1; done
for f in "$SCRATCH"/pilot-*.out; do echo "$(basename "$f"): $(tail -n 1 "$f")"; done

# The same campaign embedded, and every output file compared byte for byte.
"$BIN" run "$CAMPAIGN" --out "$SCRATCH/embedded" > "$SCRATCH/embedded.out" 2>&1 \
    || { cat "$SCRATCH/embedded.out"; exit 1; }
FILES="$(curl -sf "$URL/v1/campaigns/$ID/files" | tr -d '[]"' | tr ',' ' ')"
N=0
for f in $FILES; do
    mkdir -p "$(dirname "$SCRATCH/slurm-out/$f")"
    curl -sf "$URL/v1/campaigns/$ID/files/$f" -o "$SCRATCH/slurm-out/$f"
    cmp -s "$SCRATCH/slurm-out/$f" "$SCRATCH/embedded/$f" || { echo "FAIL: $f differs from the embedded run"; exit 1; }
    N=$((N + 1))
done
[ "$N" -gt 0 ] || { echo "FAIL: no output files"; exit 1; }
PASSED=1
echo "PASS: $N output files from two Slurm array tasks identical to the embedded run"

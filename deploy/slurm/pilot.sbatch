#!/bin/bash
# A job array of pilot workers: each array task is one `phevlab work` that pulls jobs from the
# coordinator until the queue has been empty for PHEVLAB_IDLE_EXIT_S seconds. One allocation
# serves many jobs (no scheduler round trip per job). At the time limit Slurm sends SIGTERM: the
# worker finishes its job within --grace-s or releases it to the queue, losing nothing.
#
#   PHEVLAB_COORDINATOR=http://coordinator:8080 PHEVLAB_WORKER_TOKEN=... \
#     sbatch --array=0-15 --cpus-per-task=4 deploy/slurm/pilot.sbatch
#
#SBATCH --job-name=phevlab-pilot
#SBATCH --array=0-1
#SBATCH --cpus-per-task=1
#SBATCH --time=04:00:00
#SBATCH --output=phevlab-pilot-%A_%a.out
set -euo pipefail
: "${PHEVLAB_COORDINATOR:?set PHEVLAB_COORDINATOR to the coordinator URL}"
exec "${PHEVLAB_BIN:-phevlab}" work \
    --coordinator "$PHEVLAB_COORDINATOR" \
    --threads "${SLURM_CPUS_PER_TASK:-1}" \
    --idle-exit-s "${PHEVLAB_IDLE_EXIT_S:-30}" \
    --grace-s "${PHEVLAB_GRACE_S:-20}"

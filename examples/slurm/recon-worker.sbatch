#!/usr/bin/env bash
# One recon worker on a Slurm node, against the lab's shared Redis and artifact store.
#
#   sbatch --export=ALL,REDIS_URL=redis://head:6379/0,RECON_DATA_DIR=/shared/recon \
#          examples/slurm/recon-worker.sbatch
#   sbatch --array=1-8 ...      # eight nodes' worth of workers
#
# The worker takes jobs from the queue until the allocation ends (or after
# RECON_WORKER_MAX_JOBS jobs, or with RECON_WORKER_BURST=1 once the queue is empty). Slurm's
# SIGTERM ahead of the time limit (--signal below) lets it stop between jobs; a job cut off
# mid-run is not lost: its heartbeat lapses and the service queues it again once.
#SBATCH --job-name=recon-worker
#SBATCH --cpus-per-task=8
#SBATCH --mem=32G
#SBATCH --time=08:00:00
#SBATCH --signal=TERM@120
#SBATCH --output=recon-worker-%j.log
set -euo pipefail

: "${REDIS_URL:?set REDIS_URL to the shared Redis, e.g. redis://head:6379/0}"
if [[ -z "${RECON_STORE_URL:-}" ]]; then
    : "${RECON_DATA_DIR:?set RECON_DATA_DIR to the store every node mounts (or RECON_STORE_URL)}"
fi
# a node-local compile cache: JAX compiles each shape once per node, not once per job
export RECON_JAX_CACHE_DIR="${RECON_JAX_CACHE_DIR:-${TMPDIR:-/tmp}/recon-jax-cache-$USER}"
# one JAX process per allocation: let it use the allocation's cores, and no more
export XLA_FLAGS="${XLA_FLAGS:-} --xla_cpu_multi_thread_eigen=true"
export OMP_NUM_THREADS="${SLURM_CPUS_PER_TASK:-${OMP_NUM_THREADS:-1}}"

args=(worker --device "${RECON_WORKER_DEVICE:-auto}")
if [[ "${RECON_WORKER_BURST:-0}" == 1 ]]; then
    args+=(--burst)
fi
# RECON: how to run recon here (an installed `recon`, or e.g. "/path/venv/bin/python -m recon_cli.main")
read -r -a recon <<< "${RECON:-recon}"
echo "recon-worker: $(hostname) on ${REDIS_URL##*@} (store ${RECON_STORE_URL:-$RECON_DATA_DIR})"
exec "${recon[@]}" "${args[@]}"

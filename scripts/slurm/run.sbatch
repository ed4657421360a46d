#!/bin/bash
# A multiscale run as a SLURM job that goes on where the last one stopped.
#
#   sbatch [SLURM options] scripts/slurm/run.sbatch OUT DEMO [demo options...]
#   e.g. sbatch --nodes 5 --ntasks-per-node 8 --cpus-per-task 2 --time 02:00:00 \
#            scripts/slurm/run.sbatch runs/triaxial_paper demos/triaxial.py --paper
#
# Submitted from a clone of this repository on a shared file system, set up on every node by
# scripts/setup.sh (or the Docker image's packages).  One MPI rank per task; each rank starts
# --cpus-per-task RVE workers (YADE processes), its own children on its node, so only MPI crosses
# nodes; OUT and the prepared RVEs (FEMXDEM_CACHE, default .cache/femxdem in the submission folder)
# are on the shared file system.
#
# A job that reaches its time limit is killed; the checkpoints by wall time (--checkpoint-minutes,
# here CHECKPOINT_MINUTES, default 20) keep what it lost below that.  Submitting the same line again
# continues from OUT's last complete checkpoint (--resume; the same number of tasks), starts afresh
# if the last job stopped before its first complete checkpoint, and does nothing once the run has
# finished (OUT/timing.json written).  RESUBMIT=1 queues the next job itself (afterany: this one,
# with this job's nodes, tasks, cpus, time limit, partition and account) until the run has finished,
# a job fails for another reason than its time limit, or a job ends where the last one resumed
# (a time limit too short for one step and its checkpoint: exit 3).
#
# Environment: CHECKPOINT_MINUTES; CHECKPOINT_EVERY (checkpoint every N steps instead: a run whose
# steps take seconds, as in tests); MPIRUN (default: mpirun, which reads the allocation from SLURM);
# RESUBMIT; FEMXDEM_CACHE.
#SBATCH --job-name=femxdem
#SBATCH --ntasks-per-node=8
#SBATCH --cpus-per-task=2
#SBATCH --time=04:00:00
#SBATCH --output=%x-%j.out
set -u
if [ $# -lt 2 ]; then
    echo "usage: sbatch scripts/slurm/run.sbatch OUT DEMO [demo options...]" >&2
    exit 2
fi
out=$1 demo=$2
shift 2
cd "${SLURM_SUBMIT_DIR:-.}" || exit 2
root=$(cd "$(dirname "$demo")/.." && pwd)
if [ ! -f "$demo" ] || [ ! -x "$root/scripts/py" ]; then
    echo "error: DEMO $demo: not a demo of a checkout with scripts/py" >&2
    exit 2
fi
if [ -f "$out/timing.json" ]; then
    echo "$out: the run has finished (timing.json); nothing to do"
    exit 0
fi
ranks=${SLURM_NTASKS:-1}
per_node=${SLURM_NTASKS_PER_NODE:-$ranks}
per_node=${per_node%%(*}  # (a count; SLURM_TASKS_PER_NODE's form, e.g. "8(x5)", taken too)
workers=${SLURM_CPUS_PER_TASK:-1}
mpirun=${MPIRUN:-mpirun}
export FEMXDEM_CACHE=${FEMXDEM_CACHE:-$PWD/.cache/femxdem}  # the prepared RVEs, read by every node's workers
if [ -n "${CHECKPOINT_EVERY:-}" ]; then
    cadence=(--checkpoint-every "$CHECKPOINT_EVERY")
else
    cadence=(--checkpoint-minutes "${CHECKPOINT_MINUTES:-20}")
fi
last=$(ls -d "$out"/checkpoints/step_*/COMPLETE 2> /dev/null | sort | tail -n 1)
if [ -n "$last" ]; then
    step=$(basename "$(dirname "$last")")
    if [ "$(cat "$out/logs/slurm_resumed_from" 2> /dev/null)" = "$step" ]; then
        echo "error: the last job resumed $out from $step too and ended before another checkpoint: give the" \
             "job more time (or a shorter CHECKPOINT_MINUTES)" >&2
        exit 3
    fi
    mkdir -p "$out/logs" && echo "$step" > "$out/logs/slurm_resumed_from"
    run=(--resume "$out" --workers "$workers" "${cadence[@]}")  # its own options, from OUT/config.json
    echo "resuming $out"
elif [ -f "$out/config.json" ]; then  # a job that stopped before its first complete checkpoint
    run=(--out "$out" --overwrite --workers "$workers" "${cadence[@]}" "$@")
    echo "starting $out again (no complete checkpoint)"
else
    run=(--out "$out" --workers "$workers" "${cadence[@]}" "$@")
fi
next=""
if [ "${RESUBMIT:-0}" = 1 ] && [ -n "${SLURM_JOB_ID:-}" ]; then
    # queued behind this job with its shape; it starts whatever this job's end, and does nothing once the run
    # has finished
    shape=(--nodes "${SLURM_JOB_NUM_NODES:-1}" --ntasks "$ranks" --ntasks-per-node "$per_node"
           --cpus-per-task "$workers" --job-name "${SLURM_JOB_NAME:-femxdem}")
    limit=$(squeue -h -j "$SLURM_JOB_ID" -o %l 2> /dev/null)
    [ -n "$limit" ] && shape+=(--time "$limit")
    [ -n "${SLURM_JOB_PARTITION:-}" ] && shape+=(--partition "$SLURM_JOB_PARTITION")
    [ -n "${SLURM_JOB_ACCOUNT:-}" ] && shape+=(--account "$SLURM_JOB_ACCOUNT")
    next=$(sbatch --parsable --dependency="afterany:$SLURM_JOB_ID" --export=ALL "${shape[@]}" "$0" "$out" "$demo" "$@")
fi
# the ranks' workers are their own children: a rank and its workers share the rank's node
export OMP_NUM_THREADS=1
$mpirun -n "$ranks" --map-by "ppr:$per_node:node" --bind-to none "$root/scripts/py" "$demo" "${run[@]}"
code=$?
if [ $code -ne 0 ] && [ -n "$next" ] && command -v scancel > /dev/null; then
    scancel "${next%%;*}" 2> /dev/null  # a failure that is not the time limit (that kills this script too): end the chain
fi
exit $code

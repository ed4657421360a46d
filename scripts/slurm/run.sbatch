#!/bin/bash
# A multiscale run as a SLURM job that goes on where the last one stopped.
#
#   sbatch [SLURM options] scripts/slurm/run.sbatch OUT DEMO [demo options...]
#   e.g. sbatch --nodes 5 --ntasks-per-node 8 --cpus-per-task 2 --time 02:00:00 \
#            scripts/slurm/run.sbatch runs/triaxial_paper demos/triaxial.py --paper
#
# Submitted from a clone of this repository on a shared file system, set up on every node by
# scripts/setup.sh (or the Docker image's packages).  One MPI rank per task; each rank starts
# --cpus-per-task RVE workers (YADE processes) on its own node, so only MPI crosses nodes, and the
# ranks' checkpoints go to OUT on the shared file system.
#
# A job that reaches its time limit is killed; the checkpoints by wall time (--checkpoint-minutes,
# here CHECKPOINT_MINUTES, default 20) keep what it lost below that.  Submitting the same line again
# continues from OUT's last complete checkpoint (--resume; the same number of tasks), and a job whose
# run has finished (OUT/timing.json written) does nothing.  RESUBMIT=1 queues the next job itself
# (afterany: this one), until the run has finished or a job fails for another reason than its time.
#
# Environment: CHECKPOINT_MINUTES; CHECKPOINT_EVERY (checkpoint every N steps instead: a run whose
# steps take seconds, as in tests); MPIRUN (default: mpirun, which reads the allocation from SLURM);
# RESUBMIT.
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
per_node=${per_node%%(*}  # SLURM writes e.g. "8(x5)"
workers=${SLURM_CPUS_PER_TASK:-1}
mpirun=${MPIRUN:-mpirun}
if ls "$out"/checkpoints/step_*/COMPLETE > /dev/null 2>&1; then
    run=(--resume "$out" --workers "$workers")  # its own options, from OUT/config.json
    echo "resuming $out"
else
    if [ -n "${CHECKPOINT_EVERY:-}" ]; then
        run=(--out "$out" --workers "$workers" --checkpoint-every "$CHECKPOINT_EVERY" "$@")
    else
        run=(--out "$out" --workers "$workers" --checkpoint-minutes "${CHECKPOINT_MINUTES:-20}" "$@")
    fi
fi
if [ "${RESUBMIT:-0}" = 1 ] && [ -n "${SLURM_JOB_ID:-}" ]; then
    # queued behind this job; it starts whatever this job's end, and stops the chain once the run has finished
    sbatch --dependency="afterany:$SLURM_JOB_ID" --export=ALL "$0" "$out" "$demo" "$@" > /dev/null
fi
# the ranks' workers are their own children: a rank and its workers share the rank's node
export OMP_NUM_THREADS=1
$mpirun -n "$ranks" --map-by "ppr:$per_node:node" --bind-to none "$root/scripts/py" "$demo" "${run[@]}"
code=$?
if [ $code -ne 0 ] && [ "${RESUBMIT:-0}" = 1 ] && [ -n "${SLURM_JOB_ID:-}" ] && command -v scancel > /dev/null; then
    # a failure that is not the time limit (that kills this script too): end the chain
    scancel --name "$SLURM_JOB_NAME" --state PENDING --user "$USER" 2> /dev/null
fi
exit $code

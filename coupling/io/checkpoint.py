"""Checkpoints of a run: complete or ignored, pruned to the last few.

``OUT/checkpoints/step_KKKKK/`` holds ``states/rve_<cell>_<point>.xml.bz2`` (every
converged RVE), ``fem_rank<R>.npz`` (per rank: displacement, mesh coordinates,
converged stress and tangent, the solver's modulus, accumulated deviatoric strain, micro state and the
history of the written fields), ``run.json`` (step and response rows) and
``COMPLETE``, written last (after every file is fsynced), so a killed run leaves
either a whole checkpoint or a folder without ``COMPLETE`` that is ignored.  (The RVE
farm keeps pointing at these state files to recover faulty workers.)
"""
import glob
import json
import os
import shutil

import numpy as np

from yade_rve.file_io import atomic_write_text

PREFIX = "step_"
WRITE_SECONDS = 0.35  # measured cost of one 400-disc .xml.bz2 state, for the first checkpoint's estimate


class Policy:
    """When to checkpoint: every ``every`` steps and at the last (``every`` = 0: never), or by default by wall
    time: once ``minutes`` have passed since the start or the last checkpoint and 20 x that checkpoint's
    cost (before the first: its estimate from ``states`` files over ``writers`` processes), so that
    checkpoints take at most 5 % of a run.  The decision is rank 0's, broadcast over ``comm``."""

    def __init__(self, every, minutes, states, writers, comm):
        import time
        self.every, self.interval, self.comm, self.clock = every, 60.0 * minutes, comm, time.monotonic
        self.cost = WRITE_SECONDS * states / max(writers, 1)
        self.since = self.clock()

    def due(self, k, last):
        if self.every is not None:
            return bool(self.every) and (k % self.every == 0 or last)
        wait = max(self.interval, 20.0 * self.cost)
        return bool(self.comm.bcast(self.clock() - self.since >= wait, root=0))

    def affordable(self):
        """Whether a checkpoint outside the schedule (the last converged step, before a step is cut) may be
        written now: with a forced step interval always, never with ``every`` = 0, and by default when 20 x
        the last checkpoint's cost has passed since it (checkpoints stay within 5 % of the run)."""
        if self.every is not None:
            return bool(self.every)
        return bool(self.comm.bcast(self.clock() - self.since >= 20.0 * self.cost, root=0))

    def done(self, seconds):
        self.cost = self.comm.bcast(seconds, root=0)
        self.since = self.clock()


def folder(out, k):
    return os.path.join(out, "checkpoints", f"{PREFIX}{k:05d}")


def save(out, k, solver, history, rows, keep):
    """Write the checkpoint of converged step k (collective): the solver's state (``solver.saved_state()``, its
    RVEs' files, the written fields' ``history``) and the response ``rows``; prune to the ``keep`` newest."""
    comm = solver.comm
    tmp = folder(out, k)
    if comm.rank == 0:
        if os.path.exists(os.path.join(tmp, "COMPLETE")):
            os.remove(os.path.join(tmp, "COMPLETE"))
        os.makedirs(tmp, exist_ok=True)
    comm.barrier()
    solver.farm.save_states(os.path.join(tmp, "states"))
    arrays = solver.saved_state()
    for i, (t, u, cells) in enumerate(history):
        arrays[f"h{i}_t"] = np.array(t)
        arrays[f"h{i}_u"] = u
        arrays.update({f"h{i}_c_{n}": v for n, v in cells.items()})
    path = os.path.join(tmp, f"fem_rank{comm.rank}.npz")
    with open(path, "wb") as f:
        np.savez(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    comm.barrier()
    if comm.rank == 0:
        atomic_write_text(os.path.join(tmp, "run.json"), json.dumps(dict(step=k, ranks=comm.size, rows=rows),
                                                                    default=float))
        atomic_write_text(os.path.join(tmp, "COMPLETE"), "ok\n")
        done = completed(out)
        for old in done[:-keep] if keep > 0 else []:
            shutil.rmtree(old[1], ignore_errors=True)
    comm.barrier()


def completed(out):
    """[(step, folder)] of the complete checkpoints of ``out``, oldest first."""
    found = []
    for d in glob.glob(os.path.join(out, "checkpoints", PREFIX + "*")):
        if not os.path.exists(os.path.join(d, "COMPLETE")):
            continue
        found.append((int(os.path.basename(d)[len(PREFIX):]), d))
    return sorted(found)


def load(ck, rank):
    """(run.json dict, this rank's arrays, field history) of checkpoint folder ``ck``."""
    run = json.load(open(os.path.join(ck, "run.json")))
    with np.load(os.path.join(ck, f"fem_rank{rank}.npz")) as z:
        data = {k: z[k] for k in z.files}
    history, i = [], 0
    while f"h{i}_t" in data:
        pre = f"h{i}_c_"
        cells = {k[len(pre):]: v for k, v in data.items() if k.startswith(pre)}
        history.append((float(data[f"h{i}_t"]), data[f"h{i}_u"], cells))
        i += 1
    return run, data, history


def state_files(ck, gps):
    """{gp: RVE state file} of checkpoint ``ck`` for the Gauss points ``gps``."""
    from yade_rve.exchange import state_file_name
    return {(int(c), int(k)): os.path.join(ck, "states", state_file_name((c, k))) for c, k in gps}

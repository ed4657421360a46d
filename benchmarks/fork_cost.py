"""What a fork trial costs: DEM steps in a fork of a worker against the same steps in the worker itself.

The persistent worker (yade_rve.worker, ``--trials fork``) runs every RVE evaluation in a fork of the process
that holds the converged scenes, so a trial's DEM steps write to memory the fork shares with its parent:
each page is copied on its first write.  This measures that cost where it matters, on a worker's share of
the paper scale: 256 RVEs of the paper's 400 discs in one process, 10 DEM steps each (a continued
evaluation's tail at the demos' DEM rate, 3e-5), at a biaxial strain rate.  Per repeat, one after another:

* **in place**: the next 10 steps of every RVE in the holding process itself (its scenes stepped before);
* **fork**: the first 10 steps of every RVE in a fork of it;
* **fork, prefaulted**: the same after copying the fork's private writable memory in one call
  (``madvise(MADV_POPULATE_WRITE)``, Linux >= 5.14), its time included: are the page faults the cost, or
  the copying?

Fifteen repeats, the cases alternating (the machine is shared: compare within a repeat).  One process (and
its forks), about a minute and a half, about 1 GB of memory.  Writes benchmarks/results/fork_cost.csv and fork_cost.png.

Usage: scripts/py benchmarks/fork_cost.py [RVES] [STEPS] [REPEATS]
"""
import ctypes
import os
import sys
import time

import numpy as np

from runner import write_figure, write_rows

MADV_POPULATE_WRITE = 23  # linux/mman.h
CASES = ("in place", "fork", "fork, prefaulted")


def private_writable():
    """(address, length) of this process's private writable anonymous mappings (heap included)."""
    out = []
    with open("/proc/self/maps") as f:
        for line in f:
            parts = line.split()
            if parts[1] == "rw-p" and (len(parts) < 6 or parts[5] == "[heap]"):
                a, b = (int(x, 16) for x in parts[0].split("-"))
                out.append((a, b - a))
    return out


def prefault():
    """Copy this process's private writable memory now (MADV_POPULATE_WRITE); the bytes done (0 if the
    kernel does not know the advice)."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.madvise.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
    return sum(size for a, size in private_writable() if libc.madvise(a, size, MADV_POPULATE_WRITE) == 0)


def step_all(rves, steps):
    """Seconds to run ``steps`` DEM steps of every RVE at a biaxial rate (0.1 % axial compression,
    0.03 % lateral extension per 34 steps)."""
    from yade_rve.yade_env import O, Matrix3
    from yade_rve import deformation
    t0 = time.perf_counter()
    for r in rves:
        O.switchToScene(r._scene)
        O.cell.velGrad = Matrix3(3e-4 / 34 / O.dt, 0, 0, 0, -1e-3 / 34 / O.dt, 0, 0, 0, 0)
        deformation._steps(steps)
    return time.perf_counter() - t0


def in_fork(rves, steps, prefaulted):
    """(seconds for the steps, prefault included; prefault seconds; bytes prefaulted) in a fork."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        t0 = time.perf_counter()
        done = prefault() if prefaulted else 0
        tp = time.perf_counter() - t0
        ts = step_all(rves, steps)
        os.write(w, f"{tp + ts} {tp} {done}".encode())
        os._exit(0)
    os.close(w)
    with os.fdopen(r) as f:
        total, tp, done = f.read().split()
    os.waitpid(pid, 0)
    return float(total), float(tp), int(done)


def main(n=256, steps=10, repeats=15):
    from coupling.rve_files import prepared_rve
    from yade_rve.rve import RVE
    from yade_rve.scene_strings import scene_string
    state = scene_string(prepared_rve(400, 1e5, 1))
    rves = [RVE(state, strain_per_step=3e-5, own_scene=True, snapshots=False) for _ in range(n)]
    step_all(rves, steps)  # the holder's scenes have been stepped, as a worker's are after a commit
    rows = []
    for rep in range(repeats):
        for case in CASES:
            if case == "in place":
                total, tp, done = step_all(rves, steps), 0.0, 0
            else:
                total, tp, done = in_fork(rves, steps, case == "fork, prefaulted")
            rows.append(dict(repeat=rep, case=case, rves=n, steps=steps, ms_per_rve=1e3 * total / n,
                             us_per_step=1e6 * (total - tp) / (n * steps), prefault_ms=1e3 * tp,
                             prefault_mb=done / 2 ** 20))
            print(f"repeat {rep}: {case:17s} {rows[-1]['ms_per_rve']:.2f} ms per RVE "
                  f"({rows[-1]['us_per_step']:.0f} us per DEM step"
                  + (f"; prefault {1e3 * tp:.0f} ms for {done / 2 ** 20:.0f} MB)" if tp else ")"), flush=True)
    write_rows("fork_cost.csv", rows)
    med = {c: float(np.median([r["ms_per_rve"] for r in rows if r["case"] == c])) for c in CASES}
    print("median ms per RVE for %d steps: " % steps + ", ".join(f"{c} {v:.2f}" for c, v in med.items())
          + f"; the fork's copy: {med['fork'] - med['in place']:.2f} ms per RVE and evaluation")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5.2, 3.4))
    for i, c in enumerate(CASES):
        v = [r["ms_per_rve"] for r in rows if r["case"] == c]
        ax.plot([i] * len(v), v, "o", color=f"C{i}", alpha=0.7)
        ax.plot([i - 0.25, i + 0.25], [med[c]] * 2, "k-")
    ax.set_xticks(range(len(CASES)), CASES)
    ax.set_ylim(bottom=0)
    ax.set_ylabel(f"ms per RVE for {steps} DEM steps")
    ax.set_title(f"{n} RVEs of 400 discs in one process")
    write_figure(fig, "fork_cost.png")


if __name__ == "__main__":
    main(*[int(a) for a in sys.argv[1:4]])

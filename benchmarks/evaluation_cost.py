"""Where an RVE evaluation's time goes in a persistent worker: DEM steps at the warm rate, the cache misses
after switching to the RVE's scene, the fork's page copies and the Python around the steps.

A worker's share of the paper scale: 256 RVEs of the paper's 400 discs in one process, each evaluated and
committed once (a worker after a commit), then a biaxial load step's increment (0.1 % axial compression,
0.012 % lateral extension: 35 DEM steps at the demos' DEM rate 3e-5; a continued evaluation, tail 0.25, runs
the last 11 again).  As the fork worker does it (yade_rve.worker), per repeat:

* **begin**: a fork of the holder runs every RVE's first evaluation to its branch point (26 DEM steps);
* **finish**: a fork of that finishes it (the first evaluation's answer, 9 steps);
* **continued**: another fork of the branch point runs every RVE's continued evaluation towards a corrected
  increment (11 steps; a Newton iteration after the first);
* **continued, in place**: the branch point's process runs them itself: no page to copy.

The warm rate is the time per DEM step of one RVE stepped again and again (in the branch point's process,
last).  Each case's time per RVE is split into: its DEM steps at the warm rate; the rest of its stepping
(the first steps after switching scenes: cache misses; in a fork also the copy of each page it writes;
"continued" minus "continued, in place" is the copies alone); and what is not stepping (deformation set-up,
the spin given to the discs, homogenisation, stress and tangent).  Five repeats; one process and its forks,
under a minute, about 1.5 GB.  Writes benchmarks/results/evaluation_cost.csv and evaluation_cost.png.

Usage: scripts/py benchmarks/evaluation_cost.py [RVES] [REPEATS]
"""
import json
import os
import sys
import time

import numpy as np

from runner import write_figure, write_rows

CASES = ("begin", "finish", "continued", "continued, in place")
RATE = 3e-5
STEP = np.array([[1.2e-4, 0.0], [0.0, -1e-3]])          # a biaxial load step's increment (exx, eyy)
CORRECTED = np.array([[1.3e-4, 2e-6], [2e-6, -1e-3]])   # the same after a Newton correction


def timed(rves, run):
    """(seconds, stepping seconds, DEM steps) of ``run(rve)`` over all ``rves``."""
    from yade_rve.yade_env import O
    from yade_rve import deformation
    t0, s0 = time.perf_counter(), deformation._stepping[0]
    steps = 0
    for r in rves:
        r._activate()
        i0 = O.iter
        run(r)
        steps += O.iter - i0
    return time.perf_counter() - t0, deformation._stepping[0] - s0, steps


def in_fork(fn):
    """Run ``fn()`` (returning a JSON-able value) in a fork of this process; its value."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        try:
            os.write(w, json.dumps(fn()).encode())
        finally:
            os._exit(0)
    os.close(w)
    with os.fdopen(r) as f:
        out = json.loads(f.read())
    os.waitpid(pid, 0)
    return out


def warm_us_per_step(rve, steps=200):
    """Microseconds per DEM step of one RVE stepped on (its scene in cache), at the biaxial rate."""
    from yade_rve.yade_env import O, Matrix3
    from yade_rve import deformation
    rve._activate()
    O.cell.velGrad = Matrix3(1.2e-4 / 35 / O.dt, 0, 0, 0, -1e-3 / 35 / O.dt, 0, 0, 0, 0)
    deformation._steps(20)
    t0 = time.perf_counter()
    deformation._steps(steps)
    return 1e6 * (time.perf_counter() - t0) / steps


def one_repeat(rves):
    """In a fork of the holder (the branch point's process): every case's (seconds, stepping, steps), and the
    warm rate."""
    out = {"begin": timed(rves, lambda r: r.begin(STEP))}
    out["finish"] = in_fork(lambda: timed(rves, lambda r: r.apply(STEP)))
    out["continued"] = in_fork(lambda: timed(rves, lambda r: r.apply(CORRECTED, continued=True)))
    out["continued, in place"] = timed(rves, lambda r: r.apply(CORRECTED, continued=True))
    out["warm_us"] = warm_us_per_step(rves[0])
    return out


def main(n=256, repeats=5):
    from coupling.rve_files import prepared_rve
    from yade_rve.rve import RVE
    from yade_rve.scene_strings import scene_string
    state = scene_string(prepared_rve(400, 1e5, 1))
    rves = [RVE(state, strain_per_step=RATE, own_scene=True, snapshots=False, tail=0.25) for _ in range(n)]
    for r in rves:  # a worker after its first commit: every scene evaluated once and kept
        r.apply(STEP)
        r.commit()
    rows = []
    for rep in range(repeats):
        res = in_fork(lambda: one_repeat(rves))
        warm = res["warm_us"]
        for case in CASES:
            total, stepping, steps = res[case]
            at_warm = steps * warm * 1e-6
            rows.append(dict(repeat=rep, case=case, rves=n, dem_steps_per_rve=steps / n, warm_us_per_step=warm,
                             ms_per_rve=1e3 * total / n, warm_stepping_ms=1e3 * at_warm / n,
                             cold_and_copies_ms=1e3 * (stepping - at_warm) / n,
                             not_stepping_ms=1e3 * (total - stepping) / n))
            x = rows[-1]
            print(f"repeat {rep}: {case:20s} {x['ms_per_rve']:.2f} ms per RVE ({x['dem_steps_per_rve']:.0f} DEM "
                  f"steps: {x['warm_stepping_ms']:.2f} at the warm {warm:.0f} us per step, "
                  f"{x['cold_and_copies_ms']:.2f} more stepping, {x['not_stepping_ms']:.2f} not stepping)",
                  flush=True)
    write_rows("evaluation_cost.csv", rows)
    parts = ("warm_stepping_ms", "cold_and_copies_ms", "not_stepping_ms")
    med = {c: {p: float(np.median([r[p] for r in rows if r["case"] == c])) for p in parts + ("ms_per_rve",)}
           for c in CASES}
    for c in CASES:
        m = med[c]
        print(f"median {c:20s} {m['ms_per_rve']:.2f} ms per RVE: warm stepping {m['warm_stepping_ms']:.2f}, "
              f"cold start and copies {m['cold_and_copies_ms']:.2f}, not stepping {m['not_stepping_ms']:.2f}")
    print(f"the fork's page copies in a continued evaluation: "
          f"{med['continued']['ms_per_rve'] - med['continued, in place']['ms_per_rve']:.2f} ms per RVE")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    labels = ("DEM steps at the warm rate", "more stepping: cache misses (+ page copies in a fork)",
              "not stepping: set-up, spin, stress and tangent")
    bottom = np.zeros(len(CASES))
    for i, (p, lab) in enumerate(zip(parts, labels)):
        v = np.array([med[c][p] for c in CASES])
        ax.bar(range(len(CASES)), v, bottom=bottom, color=f"C{i}", label=lab)
        bottom += v
    ax.set_xticks(range(len(CASES)), [f"{c}\n({np.median([r['dem_steps_per_rve'] for r in rows if r['case'] == c]):.0f}"
                                      " steps)" for c in CASES], fontsize=8)
    ax.set_ylabel("ms per RVE")
    ax.set_title(f"one RVE evaluation in a worker of {n} RVEs of 400 discs (median of {repeats})", fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    write_figure(fig, "evaluation_cost.png")


if __name__ == "__main__":
    main(*[int(a) for a in sys.argv[1:3]])

"""The machine's pace: microseconds per DEM step of the paper's 400-disc RVE stepped alone.

The same computation ran 1.6 times slower on some days than on others on this shared machine (benchmarks/
README.md, "The paper scale"), so a wall time alone does not say whether the code or the machine changed.  This
probe gives the machine's pace independently of the run: a fresh Debian Python process loads the prepared
400-disc RVE (the paper's, from the cache) and strains it at a biaxial rate of 2.9e-5 axial strain per DEM
step (the demos' 3e-5 DEM rate for a 0.1 % step), in blocks of ``steps`` DEM steps alternately compressed and
extended (so that the packing stays near its initial state), timing each block.  One RVE stepped again and
again stays in the processor's cache: this is the warm rate, faster than the cold stepping of a real run,
where each RVE's first steps after the others' miss the cache (benchmarks/evaluation_cost.py).

``machine_pace()`` returns {"median", "min", "max"} in microseconds per DEM step; the benchmarks that
compare runs across days (paper_scale.py) record it before and after each run.

Usage: scripts/py benchmarks/machine_pace.py [STEPS] [BLOCKS]   (prints the JSON; about 2 s)
"""
import json
import os
import subprocess
import sys
import time

import numpy as np

from runner import PY

AXIAL_PER_STEP = 1e-3 / 35   # a 0.1 % axial step in 35 DEM steps (the DEM rate 3e-5 and YADE's lag step)
LATERAL_PER_STEP = 0.12 * AXIAL_PER_STEP  # the lateral expansion that goes with it


def measure(steps=300, blocks=10):
    """In this process: microseconds per DEM step over each of ``blocks`` blocks of ``steps`` steps."""
    from coupling.rve_files import prepared_rve
    from yade_rve import deformation
    from yade_rve.rve import RVE
    from yade_rve.scene_strings import scene_string
    from yade_rve.yade_env import O, Matrix3
    rve = RVE(scene_string(prepared_rve(400, 1e5, 1)), strain_per_step=3e-5, own_scene=True, snapshots=False)
    rve._activate()
    out = []
    for b in range(blocks + 1):  # the first block warms the cache and is not counted
        sign = 1.0 if b % 2 == 0 else -1.0  # axial compression (y) with lateral expansion (x) first
        O.cell.velGrad = Matrix3(sign * LATERAL_PER_STEP / O.dt, 0, 0, 0, -sign * AXIAL_PER_STEP / O.dt, 0, 0, 0, 0)
        t0 = time.perf_counter()
        deformation._steps(steps)
        if b:
            out.append(1e6 * (time.perf_counter() - t0) / steps)
    return out


def machine_pace(steps=300, blocks=10):
    """The pace measured in a fresh process: {"median", "min", "max"} microseconds per DEM step."""
    p = subprocess.run([PY, os.path.abspath(__file__), str(steps), str(blocks)], stdout=subprocess.PIPE,
                       stderr=subprocess.PIPE, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"the machine pace probe failed ({p.returncode}):\n{p.stderr[-2000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def main():
    args = [int(a) for a in sys.argv[1:3]]
    us = measure(*args)  # (defaults: 300 steps, 10 blocks)
    print(json.dumps(dict(median=float(np.median(us)), min=float(np.min(us)), max=float(np.max(us)))))


if __name__ == "__main__":
    main()

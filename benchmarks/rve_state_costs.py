"""What a compact converged state would cost: an RVE held as a live YADE scene against one held as a string.

Issue 43 asks for at most 2.5 MB of peak memory per 1000-sphere RVE (0.8 MB per 400-disc one).  A worker holds
each RVE as a live scene (its bodies, their bounds, the real contacts and the collider's potential ones).  The
other way, the one the yade-batch path takes on disk, keeps each converged state as YADE's scene string
(``O.sceneToString()``, optionally zlib-compressed) and materialises it only to evaluate it; for the peak to
stay low, an evaluation must materialise one RVE at a time and turn its trial back into a string.  This
measures, in one process, for the paper's RVEs (400 discs, 1000 spheres: prepared as the demos do, cached):

- a live scene's memory per RVE (resident set after ``malloc_trim``, over ``COPIES`` scenes): as loaded, and
  after the DEM steps of one load step's first evaluation (0.1 % strain at the demos' rate, 3e-5 per DEM step:
  its bounds, force arrays and new contacts);
- the scene string's size, zlib level 1's size, and the times of restoring (``O.stringToScene``), serialising
  (``O.sceneToString``), compressing and decompressing one, against the load step's DEM time;
- from them, per RVE and load step, what a compact holder adds (one restore and one serialisation per
  evaluation) as a share of the load step's DEM time, at the quick defaults' evaluations and DEM work per load
  step (``PER_STEP``: benchmarks/results/quick_defaults.csv, the biaxial and the triaxial demos).

Writes benchmarks/results/rve_state_costs.csv.  Usage: scripts/py benchmarks/rve_state_costs.py   (a few
minutes, most of it preparing the 1000-sphere RVE the first time)
"""
import ctypes
import json
import os
import time
import zlib

import numpy as np

from runner import write_rows

CASES = {2: 400, 3: 1000}  # dimension: particles (the paper's RVEs)
STEPS = {2: np.array([[3e-4, 0.0], [0.0, -1e-3]]), 3: np.diag([1.5e-4, 1.5e-4, -1e-3])}  # one load step
DEM_RATE = 3e-5  # strain per DEM step (the demos')
PER_STEP = {2: (3.85, 2.12), 3: (2.95, 1.58)}  # (RVE evaluations, DEM work in evaluations) per load step
COPIES = 16
REPEATS = 5


def resident_mb():
    ctypes.CDLL("libc.so.6").malloc_trim(0)
    with open("/proc/self/status") as f:
        return next(int(l.split()[1]) for l in f if l.startswith("VmRSS:")) / 1024


def seconds(f, repeats=REPEATS):
    t0 = time.perf_counter()
    for _ in range(repeats):
        f()
    return (time.perf_counter() - t0) / repeats


def measure(dim, path):
    from yade_rve.exchange import dem_steps_for
    from yade_rve.rve import RVE
    from yade_rve.scene_strings import scene_string
    from yade_rve.yade_env import O
    state = scene_string(path)
    m0 = resident_mb()
    rves = [RVE(state, own_scene=True, snapshots=False) for _ in range(COPIES)]
    live = (resident_mb() - m0) / COPIES
    ns = dem_steps_for(STEPS[dim], DEM_RATE)
    t0 = time.perf_counter()
    for r in rves:
        r.apply(STEPS[dim])
    dem = (time.perf_counter() - t0) / COPIES
    stepped = (resident_mb() - m0) / COPIES
    O.switchToScene(rves[0]._scene)
    trial = O.sceneToString()
    packed = zlib.compress(trial, 1)
    restore = seconds(lambda: O.stringToScene(trial))
    serialise = seconds(O.sceneToString)
    compress = seconds(lambda: zlib.compress(trial, 1))
    decompress = seconds(lambda: zlib.decompress(packed))
    evaluations, work = PER_STEP[dim]
    added = evaluations * (restore + serialise) / (work * dem)
    row = dict(dim=dim, particles=len(O.bodies), live_mb_loaded=live, live_mb_stepped=stepped,
               interactions=len(O.interactions), real_interactions=O.interactions.countReal(),
               string_mb=len(trial) / 2 ** 20, zlib_mb=len(packed) / 2 ** 20, dem_steps=ns, dem_seconds=dem,
               restore_seconds=restore, serialise_seconds=serialise, compress_seconds=compress,
               decompress_seconds=decompress, evaluations_per_step=evaluations, dem_work_per_step=work,
               compact_time_share=added, restore_only_time_share=evaluations * restore / (work * dem))
    print(f"{dim}D, {row['particles']} particles: live {live:.2f} MB as loaded, {stepped:.2f} MB after a load step "
          f"({row['interactions']} interactions, {row['real_interactions']} real); string {row['string_mb']:.2f} MB "
          f"(zlib {row['zlib_mb']:.2f}); a load step's first evaluation {ns} DEM steps {dem * 1e3:.1f} ms; restore "
          f"{restore * 1e3:.1f} ms, serialise {serialise * 1e3:.1f} ms, compress {compress * 1e3:.1f} ms, "
          f"decompress {decompress * 1e3:.1f} ms: a compact holder adds {added:.0%} of a load step's DEM time "
          f"(restoring alone {row['restore_only_time_share']:.0%})", flush=True)
    return row


def main():
    from coupling.rve_files import prepared_rve
    rows = []
    for dim, particles in CASES.items():
        path = prepared_rve(particles, 1e5, dim=dim)  # each in its own process: the scenes of one do not weigh on the other
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:
            os.close(r)
            os.write(w, json.dumps({k: float(v) for k, v in measure(dim, path).items()}).encode())
            os._exit(0)
        os.close(w)
        with os.fdopen(r) as f:
            text = f.read()
        os.waitpid(pid, 0)
        rows.append(json.loads(text))
    write_rows("rve_state_costs.csv", rows)


if __name__ == "__main__":
    main()

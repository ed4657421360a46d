"""One load step of the 3D paper run on this machine (issue 43): ``demos/triaxial.py --paper --steps 1``.

The whole command with its default outputs (the checkpoint of its last step, micro output, pictures; the
pure-DEM reference off: one RVE, not part of the run's scale), 8192 RVEs of 1000 spheres on 8 x 8 x 16
twenty-node bricks, with the trials given (default ``compact``: the fork and restore trials hold a live scene
per RVE, 86 and 53 GB here, more than the machine has).  Measured: wall seconds, set-up, the step and its
checkpoint, RVE evaluations and DEM work, the peak proportional set size of the process tree
(memory_per_rve.peak_of, every 0.1 s), and from them the core-seconds per RVE load step and the whole run's
core-hours on this machine's cores against the authors' 1,700: set-up + 100 such steps without their checkpoint,
plus 5 % (the most the default checkpoint policy spends on checkpoints, coupling.io.checkpoint.Policy).

Writes benchmarks/results/paper_step_3d.csv.
Usage: scripts/py benchmarks/paper_step_3d.py [--trials compact] [--out DIR]   (about an hour on 2 cores)
"""
import argparse
import json
import os
import tempfile

from memory_per_rve import peak_of
from runner import PY, ROOT, write_rows

AUTHORS_CORE_HOURS = 1700.0  # YADE's FEMxDEM docs: the 3D rough triaxial, 8192 RVEs of 1000 spheres, 100 steps
STEPS = 100


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trials", default="compact", choices=["fork", "restore", "compact"])
    ap.add_argument("--out", help="the run's output folder (kept; default a temporary one)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        out = args.out or os.path.join(scratch, "paper")
        cmd = [PY, os.path.join(ROOT, "demos", "triaxial.py"), "--paper", "--steps", "1", "--no-reference",
               "--trials", args.trials, "--out", out, "--overwrite"]
        print(" ".join(cmd), flush=True)
        peak, most, seconds = peak_of(cmd)
        t = json.load(open(os.path.join(out, "timing.json")))
    cores = os.cpu_count()
    rves = t["gauss_points"]
    step = t["wall_seconds"] - t["setup_seconds"] - t["checkpoint_seconds"]
    core_s = step * cores / rves
    projected = 1.05 * (t["setup_seconds"] + STEPS * step) * cores / 3600
    row = dict(trials=args.trials, rves=rves, cores=cores, command_seconds=seconds, setup_seconds=t["setup_seconds"],
               step_seconds=step, checkpoint_seconds=t["checkpoint_seconds"], evaluations=t["iterations"],
               dem_work=t["dem_work_mean"], stepping_seconds=t["farm_stepping_seconds"], peak_pss_mb=peak,
               peak_mb_per_rve=peak / rves, processes=most, core_seconds_per_rve_step=core_s,
               projected_core_hours=projected, of_authors=projected / AUTHORS_CORE_HOURS)
    for k, v in row.items():
        print(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}")
    write_rows("paper_step_3d.csv", [row])


if __name__ == "__main__":
    main()

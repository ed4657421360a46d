"""The 3D cost: the rough-ended triaxial demo's time per RVE load step, against the original code's.

Runs ``demos/triaxial.py`` on its quick mesh (2 x 2 x 4 eight-node bricks, 128 Gauss points), 10 load steps of
0.1 % (the authors' 1e-4 m per step on a 0.1 m specimen), 2 workers, for each RVE size asked for (default:
the quick default's 500 spheres and the representative 1000), the whole command with its default outputs
(micro output, pictures, checkpoints by wall time; no pure-DEM reference: the rough-ended test has none).
For each: wall time, core-seconds per RVE load step (wall x cores / (RVEs x steps), every Newton iteration
included), the DEM stepping bound (time inside YADE's O.step() / workers), wall / bound, worker memory, DEM
work per step (evaluations), and the projection of ``--paper`` (8 x 8 x 16 bricks, 8192 RVEs, 100 steps)
from the measured cost per RVE load step.  The original authors report about 4.5 days on 16 processes for
their run: 7.6 core-seconds per RVE load step (``triaxialRough.py``'s documentation).

Usage: scripts/py benchmarks/triaxial_3d.py [--particles 500 1000] [--steps 10]
Writes benchmarks/results/triaxial_3d.csv.  Not a timed test.
"""
import argparse
import json
import os
import subprocess
import tempfile
import time

from runner import PY, ROOT, write_rows

ORIGINAL_CORE_SECONDS = 4.5 * 24 * 3600 * 16 / (8192 * 100)  # per RVE load step, the authors' figure
PAPER_RVES, PAPER_STEPS = 8192, 100


def run(particles, steps, work):
    out = os.path.join(work, f"n{particles}")
    cmd = [PY, os.path.join(ROOT, "demos", "triaxial.py"), "--out", out, "--overwrite", "--particles", str(particles),
           "--steps", str(steps), "--workers", "2"]
    subprocess.run([PY, "-c", f"from coupling.rve_files import prepared_rve; prepared_rve({particles}, 1e5, 1, dim=3)"],
                   check=True, cwd=ROOT)  # the RVE is prepared once (cached), not timed
    print("running", " ".join(cmd[1:]), flush=True)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(p.stdout[-3000:])
    t = json.load(open(os.path.join(out, "timing.json")))
    rves, cores = t["gauss_points"], 2
    per_step = wall * cores / (rves * steps)
    bound = t["farm_stepping_seconds"] / t["farm_workers"]
    return dict(particles=particles, rves=rves, steps=steps, command_seconds=wall, run_seconds=t["wall_seconds"],
                checkpoint_seconds=t["checkpoint_seconds"], core_seconds_per_rve_step=per_step,
                original_core_seconds_per_rve_step=ORIGINAL_CORE_SECONDS,
                fraction_of_original=per_step / ORIGINAL_CORE_SECONDS, stepping_bound_seconds=bound,
                wall_over_bound=t["wall_seconds"] / bound, evaluations=t["iterations"],
                dem_work_mean=t["dem_work_mean"], worker_rss_mb=t["farm_worker_rss_mb"],
                rss_mb_per_rve=t["farm_worker_rss_mb"] * t["farm_workers"] / rves,
                paper_core_hours=per_step * PAPER_RVES * PAPER_STEPS / 3600,
                paper_hours_on_2_cores=per_step * PAPER_RVES * PAPER_STEPS / 3600 / 2,
                paper_hours_on_80_cores=per_step * PAPER_RVES * PAPER_STEPS / 3600 / 80,
                paper_memory_gb=t["farm_worker_rss_mb"] * t["farm_workers"] / rves * PAPER_RVES / 1024)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--particles", type=int, nargs="+", default=[500, 1000])
    ap.add_argument("--steps", type=int, default=10)
    args = ap.parse_args()
    work = tempfile.mkdtemp(prefix="triaxial_3d_")
    rows = [run(n, args.steps, work) for n in args.particles]
    for r in rows:
        print(f"{r['particles']} spheres: {r['command_seconds']:.1f} s for {r['rves']} RVEs x {r['steps']} steps = "
              f"{r['core_seconds_per_rve_step']:.3f} core-s per RVE load step ({100 * r['fraction_of_original']:.1f} % "
              f"of the original's {ORIGINAL_CORE_SECONDS:.1f}); wall / stepping bound {r['wall_over_bound']:.2f}; "
              f"DEM work {r['dem_work_mean']:.2f} evaluations per step; {r['rss_mb_per_rve']:.1f} MB per RVE; "
              f"--paper projected: {r['paper_hours_on_2_cores']:.0f} h on 2 cores, "
              f"{r['paper_hours_on_80_cores']:.1f} h "
              f"on 80, {r['paper_memory_gb']:.0f} GB of worker memory")
    write_rows("triaxial_3d.csv", rows)


if __name__ == "__main__":
    main()

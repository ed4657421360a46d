"""Benchmark of the RVE farms on the P32 scenario, and the paper-scale time per load step.

P32: biaxial, 2 x 4 Q1 elements (32 Gauss points) of the default 400-disc RVE, 100 kPa, 10 load steps
of 1e-3 axial strain, with each backend (2 workers / 2 yade-batch jobs; the persistent one with its
trials forked, the default, and with scene-string restores).  For each: wall time, Newton
iterations and the split of time (DEM stepping, RVE state restore, other farm overhead: process
start-up, dispatch, state files and pipes; FEM assembly and solve); plus the DEM-only bound (summed DEM
stepping time / workers).  Paper scale (--paper-steps K > 0): the 8 x 16 mesh (512 RVEs) for K steps.

Usage: scripts/py benchmarks/farm.py [--backends persistent persistent-restore batch] [--steps 10]
       [--paper-steps 2]
Writes benchmarks/results/farm.csv and farm.png.
"""
import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(ROOT, "benchmarks", "results")


def run_case(name, opts, work):
    out = os.path.join(work, name)
    cmd = [os.path.join(ROOT, "scripts", "py"), os.path.join(ROOT, "demos", "biaxial.py"), "--out", out,
           "--overwrite", "--no-reference", "--no-micro", "--checkpoint-every", "0", *opts]
    print("running", name, " ".join(opts), flush=True)
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if p.returncode != 0:
        raise SystemExit(f"{name} failed:\n{p.stdout[-3000:]}")
    t = json.load(open(os.path.join(out, "timing.json")))
    workers = max(t.get("farm_workers", 1), 1)
    fem = t["assemble_seconds"] + t["solve_seconds"]
    dem_bound = t["farm_dem_seconds"] / workers
    row = dict(case=name, gauss_points=t["gauss_points"], steps=t["steps"], wall_seconds=t["wall_seconds"],
               iterations=t["iterations"], iterations_per_step=t["iterations"] / t["steps"],
               dem_seconds=t["farm_dem_seconds"], restore_seconds=t["farm_restore_seconds"],
               fem_seconds=fem, dem_only_bound=dem_bound, workers=workers,
               setup_seconds=t["setup_seconds"], commit_seconds=t["farm_commit_seconds"],
               worker_rss_mb=t.get("farm_worker_rss_mb", 0.0))
    row["other_farm_seconds"] = (t["farm_evaluate_seconds"] + t["farm_commit_seconds"]
                                 - (t["farm_dem_seconds"] + t["farm_restore_seconds"]) / workers)
    row["wall_over_bound"] = row["wall_seconds"] / dem_bound
    row["checkpoint_seconds"] = t["checkpoint_seconds"]
    row["seconds_per_step"] = (row["wall_seconds"] - row["setup_seconds"] - t["checkpoint_seconds"]) / t["steps"]
    print("  " + ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()),
          flush=True)
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--backends", nargs="*", default=["persistent", "persistent-restore", "batch"],
                    help="persistent (trials by fork), persistent-restore (scene-string restores), batch")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--batch-steps", type=int, default=3, help="steps for the (slow) batch backend")
    ap.add_argument("--paper-steps", type=int, default=2)
    ap.add_argument("--plot-only", action="store_true", help="redraw farm.png from farm.csv")
    args = ap.parse_args()
    if args.plot_only:
        rows = [{k: (float(v) if k != "case" else v) for k, v in r.items()}
                for r in csv.DictReader(open(os.path.join(RESULTS, "farm.csv")))]
        return plot(rows, os.path.join(RESULTS, "farm.png"))
    rows = []
    with tempfile.TemporaryDirectory() as work:
        for b in args.backends:
            steps = args.batch_steps if b == "batch" else args.steps
            backend = ["--backend", "persistent", "--trials", "restore"] if b == "persistent-restore" else ["--backend", b]
            rows.append(run_case(f"P32-{b}", ["--mesh", "2", "4", "--particles", "400", "--steps", str(steps),
                                              "--strain-per-step", "1e-3", *backend, "--workers", "2"], work))
        if args.paper_steps:
            rows.append(run_case("paper-persistent", ["--paper", "--steps", str(args.paper_steps), "--workers", "2"],
                                 work))
    os.makedirs(RESULTS, exist_ok=True)
    path = os.path.join(RESULTS, "farm.csv")
    if os.path.exists(path):  # keep the latest row of each case not run this time
        done = {r["case"] for r in rows}
        old = [dict(r) for r in csv.DictReader(open(path)) if r["case"] not in done]
        rows = [{k: (float(v) if k != "case" else v) for k, v in r.items()} for r in old] + rows
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    plot(rows, os.path.join(RESULTS, "farm.png"))
    print("wrote", os.path.join(RESULTS, "farm.csv"))


def plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    parts = [("dem_only_bound", "DEM stepping / workers"), ("restore_seconds", "RVE restore / workers"),
             ("other_farm_seconds", "farm overhead (start-up, files, pipes)"), ("fem_seconds", "FEM assembly + solve")]
    fig, ax = plt.subplots(figsize=(7, 3.5))
    names = [f"{r['case']}\n({int(r['steps'])} steps)" for r in rows]
    left = [0.0] * len(rows)
    for key, label in parts:
        vals = [r[key] / (r["workers"] if key == "restore_seconds" else 1) / r["steps"] for r in rows]
        ax.barh(names, vals, left=left, label=label)
        left = [a + b for a, b in zip(left, vals)]
    for i, r in enumerate(rows):
        ax.plot(r["seconds_per_step"], i, "k|", ms=20)
    ax.set_xlabel("seconds per load step (tick: measured wall; bars: split, incl. the set-up evaluation)")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=100)


if __name__ == "__main__":
    sys.exit(main())

"""Benchmark of the RVE farms on the P32 scenario, and the paper-scale time per load step.

P32: biaxial, 2 x 4 Q1 elements (32 Gauss points) of the default 400-disc RVE, 100 kPa, 10 load steps
of 1e-3 axial strain, with each backend (2 workers / 2 yade-batch jobs; the persistent one with its
trials forked, the default, and with scene-string restores).  For each: wall time, Newton iterations
and the split of the wall time into

* DEM stepping / workers (time inside YADE's ``O.step()``, summed over RVEs): **the DEM-only bound**;
* the RVEs' other computation / workers (deformation set-up, the cell spin on the discs, homogenised
  stress and tangent);
* RVE state restores / workers (``--trials restore``; yade-batch: loading the .xml.bz2 state);
* load imbalance (the slowest worker's RVE time per evaluation, summed, minus the mean);
* communication (evaluation wall minus the slowest worker: pipes, pickling, forks; yade-batch: its
  dispatch, process start-ups and state files);
* commits (micro states, taking the trials over; yade-batch: renaming state files);
* set-up (worker processes' start-up, YADE's import, reading the RVEs, the initial state; mesh and forms);
* FEM assembly and solve, and the rest (outputs: response.csv, fields.xdmf).

``wall`` is the run's own clock (from the solver's set-up to the last step); ``process wall`` is the
whole command as a user times it (interpreter start, imports of dolfinx, exit included).
Paper scale (--paper-steps K > 0): the 8 x 16 mesh (512 RVEs, ``--paper`` settings) for K steps.

Usage: scripts/py benchmarks/farm.py [--backends persistent persistent-restore batch] [--steps 10]
       [--paper-steps 3]
Writes benchmarks/results/farm.csv and farm.png.
"""
import argparse
import csv
import json
import os
import sys
import tempfile

from runner import RESULTS, ROOT, timed_command

PARTS = [("stepping_bound", "DEM stepping / workers (the bound)"),
         ("rve_other_seconds", "RVE deformation set-up + homogenisation / workers"),
         ("restore_seconds_per_worker", "RVE state restore / workers"),
         ("imbalance_seconds", "load imbalance"),
         ("communication_seconds", "communication (pipes, forks; batch: dispatch, start-ups, files)"),
         ("commit_seconds", "commits (micro states)"),
         ("setup_seconds", "set-up (worker start-up, YADE import, RVEs)"),
         ("fem_seconds", "FEM assembly + solve"),
         ("rest_seconds", "rest (outputs)")]


def run_case(name, opts, work):
    out = os.path.join(work, name)
    cmd = [os.path.join(ROOT, "scripts", "py"), os.path.join(ROOT, "demos", "biaxial.py"), "--out", out,
           "--overwrite", "--no-reference", "--no-micro", "--checkpoint-every", "0", *opts]
    print("running", name, " ".join(opts), flush=True)
    _, process_wall = timed_command(cmd, name)
    t = json.load(open(os.path.join(out, "timing.json")))
    w = max(t.get("farm_workers", 1), 1)
    dem, stepping, restore = t["farm_dem_seconds"], t["farm_stepping_seconds"], t["farm_restore_seconds"]
    slowest = t.get("farm_slowest_worker_seconds", (dem + restore) / w)  # batch: jobs are not workers
    row = dict(case=name, gauss_points=t["gauss_points"], steps=t["steps"], workers=w,
               wall_seconds=t["wall_seconds"], process_wall_seconds=process_wall,
               iterations=t["iterations"], iterations_per_step=t["iterations"] / t["steps"],
               stepping_bound=stepping / w, rve_other_seconds=(dem - stepping) / w,
               restore_seconds_per_worker=restore / w,
               imbalance_seconds=max(slowest - (dem + restore) / w, 0.0),
               communication_seconds=t["farm_evaluate_seconds"] - max(slowest, (dem + restore) / w),
               commit_seconds=t["farm_commit_seconds"], setup_seconds=t["setup_seconds"],
               fem_seconds=t["assemble_seconds"] + t["solve_seconds"],
               checkpoint_seconds=t["checkpoint_seconds"], worker_rss_mb=t.get("farm_worker_rss_mb", 0.0))
    row["rest_seconds"] = row["wall_seconds"] - sum(row[k] for k, _ in PARTS if k != "rest_seconds") \
        - row["checkpoint_seconds"]
    row["wall_over_bound"] = row["wall_seconds"] / row["stepping_bound"]
    row["wall_over_rve_bound"] = row["wall_seconds"] / (dem / w)  # the bound as earlier versions counted it
    row["steps_over_bound"] = (row["wall_seconds"] - row["setup_seconds"]) / row["stepping_bound"]
    row["process_wall_over_bound"] = process_wall / row["stepping_bound"]
    row["seconds_per_step"] = (row["wall_seconds"] - row["setup_seconds"] - row["checkpoint_seconds"]) / t["steps"]
    print("  " + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()),
          flush=True)
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--backends", nargs="*", default=["persistent", "persistent-restore", "batch"],
                    help="persistent (trials by fork), persistent-restore (scene-string restores), batch")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--batch-steps", type=int, default=3, help="steps for the (slow) batch backend")
    ap.add_argument("--paper-steps", type=int, default=3)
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
            backend = (["--backend", "persistent", "--trials", "restore"] if b == "persistent-restore"
                       else ["--backend", b])
            rows.append(run_case(f"P32-{b}", ["--mesh", "2", "4", "--particles", "400", "--steps", str(steps),
                                              "--strain-per-step", "1e-3", *backend, "--workers", "2"], work))
        if args.paper_steps:
            rows.append(run_case("paper-persistent", ["--paper", "--steps", str(args.paper_steps), "--workers", "2"],
                                 work))
    os.makedirs(RESULTS, exist_ok=True)
    path = os.path.join(RESULTS, "farm.csv")
    if os.path.exists(path):  # keep the latest row of each case not run this time (same columns only)
        done = {r["case"] for r in rows}
        old = [dict(r) for r in csv.DictReader(open(path)) if r["case"] not in done and set(r) == set(rows[0])]
        rows = [{k: (float(v) if k != "case" else v) for k, v in r.items()} for r in old] + rows
    from yade_rve.file_io import write_csv
    write_csv(path, rows)
    plot(rows, os.path.join(RESULTS, "farm.png"))
    print("wrote", os.path.join(RESULTS, "farm.csv"))


def plot(rows, path):
    """One bar per case: the split of its wall time, as shares of it; the label gives the seconds per step."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(10, 3.8))
    names = [f"{r['case']} ({int(r['steps'])} steps)\n{r['wall_seconds'] / r['steps']:.3g} s per step, "
             f"{r['wall_over_bound']:.2f} x bound" for r in rows]
    left = [0.0] * len(rows)
    for key, label in PARTS:
        vals = [max(r[key], 0.0) / r["wall_seconds"] for r in rows]
        ax.barh(names, vals, left=left, label=label)
        left = [a + b for a, b in zip(left, vals)]
    ax.set_xlim(0, 1)
    ax.set_xlabel("share of the run's wall time")
    ax.tick_params(axis="y", labelsize=7)
    ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=100)


if __name__ == "__main__":
    sys.exit(main())

"""What each way of holding the RVEs costs in time and memory: fork, restore and compact trials side by side.

For each case, the whole command a user runs (``scripts/py demos/<demo>.py`` with its quick defaults: the
checkpoints, micro output and pictures; the pure-DEM reference off, as it does not depend on the trials) with
``--trials fork`` (the default), ``restore`` and ``compact``, one after the other in one run: wall seconds, the
peak proportional set size of the command's process tree and of its workers (memory_per_rve.peak_of: sampled every
0.1 s), DEM work
per step, and the largest relative difference of the response from the fork run's (the three must agree).

Writes benchmarks/results/trials_cost.csv and trials_cost.png.
Usage: scripts/py benchmarks/trials_cost.py [CASE ...]   (cases: triaxial (the quick 3D demo, 128 RVEs of 500
       spheres, 20 steps), biaxial (the quick 2D demo, 32 RVEs of 100 discs, 40 steps); about 10 min)
"""
import os
import subprocess
import sys
import tempfile

import numpy as np

from memory_per_rve import peak_of
from runner import PY, ROOT, write_figure, write_rows

CASES = {"triaxial": "triaxial.py", "biaxial": "biaxial.py"}
TRIALS = ("fork", "restore", "compact")
COLUMNS = ("sxx", "syy", "q", "p", "volumetric_strain")


def largest_difference(a, b):
    """The largest |a - b| / max|a| over the response columns both have (COLUMNS)."""
    cols = [c for c in COLUMNS if c in a and c in b]
    return max(float(np.max(np.abs(a[c] - b[c])) / max(np.max(np.abs(a[c])), 1e-30)) for c in cols)


def main(cases):
    from yade_rve.file_io import read_csv
    rows = []
    for case in cases:
        with tempfile.TemporaryDirectory() as tmp:
            first = [PY, os.path.join(ROOT, "demos", CASES[case]), "--out", os.path.join(tmp, "warm"), "--steps", "1",
                     "--no-reference"]
            subprocess.run(first, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)  # RVE, forms
            responses = {}
            for how in TRIALS:
                out = os.path.join(tmp, how)
                peak, most, seconds, held = peak_of([PY, os.path.join(ROOT, "demos", CASES[case]), "--out", out,
                                                     "--no-reference", "--trials", how], workers=True)
                responses[how] = read_csv(os.path.join(out, "response.csv"))
                row = dict(case=case, trials=how, seconds=seconds, peak_pss_mb=peak, workers_peak_pss_mb=held,
                           processes=most,
                           dem_work_per_step=float(responses[how]["dem_work"][1:].mean()),
                           difference_from_fork=largest_difference(responses["fork"], responses[how]))
                base = next(r for r in rows if r["case"] == case and r["trials"] == "fork") if how != "fork" else row
                row.update(time_over_fork=seconds / base["seconds"], memory_over_fork=peak / base["peak_pss_mb"],
                           workers_memory_over_fork=held / base["workers_peak_pss_mb"])
                rows.append(row)
                print(", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()),
                      flush=True)
    write_rows("trials_cost.csv", rows)
    plot(rows, "trials_cost.png")


def plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    cases = list(dict.fromkeys(r["case"] for r in rows))
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.4))
    for ax, key, label in ((axes[0], "time_over_fork", "wall time / fork's"),
                           (axes[1], "workers_memory_over_fork", "workers' peak memory / fork's")):
        for i, case in enumerate(cases):
            mine = [r for r in rows if r["case"] == case]
            ax.bar(np.arange(len(mine)) + 0.4 * i, [r[key] for r in mine], width=0.38, label=case)
        ax.set_xticks(np.arange(len(TRIALS)) + 0.2 * (len(cases) - 1))
        ax.set_xticklabels(TRIALS)
        ax.axhline(1, color="k", lw=0.5)
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
    fig.suptitle("the quick demos' whole commands by --trials (one run)", fontsize=9)
    write_figure(fig, path)


if __name__ == "__main__":
    unknown = set(sys.argv[1:]) - set(CASES)
    if unknown:
        raise SystemExit(f"unknown case(s) {', '.join(sorted(unknown))}; known: {', '.join(CASES)}")
    main(sys.argv[1:] or list(CASES))

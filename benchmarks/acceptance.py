"""The Newton loop's acceptance test and its levers: DEM work against the error, on one chart (issue 20).

Case: biaxial compression, 4 x 8 Q1 elements, 128 RVEs of 400 discs (the paper's RVE), 40 steps of 0.1 % to
4 % axial strain, past the peak, 2 cores, no reference / micro output / checkpoints.  The error of each
variant is its global q/p against a tightly converged run of the same case (rtol 3e-3, utol 1e-2, no
floor), RMS over the steps up to 2 % strain (before the band) and up to 4 % (past the peak, where one run
of a single realisation is chaotic: read the second figure as a scatter, not a convergence).  DEM work:
``dem_work_mean`` of timing.json, the DEM steps run over those of one evaluation of every RVE per step.

Variants run here: the defaults (continued evaluations: the iterations after a step's first evaluation
re-run the last quarter of its DEM path towards the corrected increment; accepted when the residual is
below rtol and the *pending* correction below utol, or when the residual has stalled at its floor below
3 x rtol: coupling.newton.at_floor), ``restarts`` (``--continuation off``: every iteration restarts the
RVEs from their converged states, the default before), the floor off, utol 0.1, rtol 2e-2 with utol 0.1,
rtol 5e-3,
a tail of 0.1 and 0.5 of the DEM steps, two restarts before the continued evaluations, the extrapolated
predictor (0.5) and the carried relaxation (``--carry-relaxation 2``).  Rows carried
from earlier runs (``carried`` = the code they ran, not kept): the acceptance test before the floor (the
*last applied* correction below utol, no floor; commit 4c5e9fc), a Broyden secant update of each RVE's
tangent, a linearly extrapolated predictor, continuation with a check of the accepted iterate from the
converged states, and the paused continuation (the trial deformed on by the correction).

Usage: scripts/py benchmarks/acceptance.py [--only NAME ...]
Writes benchmarks/results/acceptance.csv and acceptance.png (rows of --only are re-run, the others kept).
"""
import argparse
import os
import tempfile

import numpy as np

from runner import RESULTS, qp_error, read_rows, run_demo, write_figure, write_rows

CASE = ["--mesh", 4, 8, "--particles", 400, "--steps", 40, "--strain-per-step", 1e-3]
VARIANTS = {
    "tight": ["--continuation", "off", "--rtol", 3e-3, "--utol", 1e-2, "--floor-factor", 0],
    "default": [],
    "restarts": ["--continuation", "off"],
    "no floor": ["--floor-factor", 0],
    "utol 0.1": ["--utol", 0.1],
    "rtol 2e-2, utol 0.1": ["--rtol", 2e-2, "--utol", 0.1],
    "rtol 5e-3": ["--rtol", 5e-3],
    "tail 0.1": ["--tail", 0.1],
    "tail 0.5": ["--tail", 0.5],
    "continuation 2": ["--continuation", 2],
    "branch 0.1": ["--branch-distance", 0.1],
    "utol 1e-2": ["--utol", 1e-2],
    "extrapolation 0.5": ["--extrapolation", 0.5],
    "carry relaxation 2": ["--carry-relaxation", 2],
}
# rows of earlier runs whose code is gone, renamed here (their error is against the same tight run: a restart
# run repeats bit for bit)
RENAMED = {"continuation on": ("paused continuation", "5509869: the trial deformed on by the correction, "
                                                      "which pauses it (benchmarks/relaxation.py)")}
LIMITS = (0.02, 0.04)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--only", nargs="*", default=None, help="variants to re-run (default: all)")
    args = ap.parse_args()
    old = {r["variant"]: r for r in read_rows("acceptance.csv")} if os.path.exists(
        os.path.join(RESULTS, "acceptance.csv")) else {}
    for was, (name, carried) in RENAMED.items():
        if was in old:
            old[name] = dict(old.pop(was), variant=name, carried=carried)
    old = {n: r for n, r in old.items() if n in VARIANTS or r.get("carried")}
    curves = {}
    rows = []
    with tempfile.TemporaryDirectory() as work:
        for name, opts in VARIANTS.items():
            if args.only is not None and name not in args.only and name in old and name != "tight":
                continue
            code, r, timing, _ = run_demo("biaxial", os.path.join(work, name.replace(" ", "_").replace(",", "")),
                                          CASE + opts)
            curves[name] = r
            rows.append(dict(variant=name, options=" ".join(map(str, opts)), carried="",
                             dem_work_mean=timing["dem_work_mean"], dem_work_max=timing["dem_work_max"],
                             evaluations=timing["iterations"], wall_seconds=timing["wall_seconds"],
                             cuts=float(np.sum(r["cuts"][1:])),
                             floors=int(np.isfinite(np.asarray(r.get("floor", [np.nan]), dtype=float)).sum())))
    ref = curves["tight"]
    for row in rows:
        for lim in LIMITS:
            row[f"qp_rms_to_{lim:g}"] = qp_error(curves[row["variant"]], ref, lim)
    for name, r in old.items():  # carried rows and the variants not re-run
        if name not in curves:
            rows.append(r)
    for row in rows:
        print(f"{row['variant']:>28}: DEM work {row['dem_work_mean']:.2f} (max {row['dem_work_max']:.1f}), "
              f"q/p RMS error {100 * row['qp_rms_to_0.02']:.2f} % to 2 %, {100 * row['qp_rms_to_0.04']:.2f} % to 4 %"
              + (f"  [carried: {row['carried']}]" if row.get("carried") else ""))
    write_rows("acceptance.csv", rows)
    chart(rows)


def chart(rows):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, lim in zip(axes, LIMITS):
        for r in rows:
            if r["variant"] == "tight":
                continue
            mark = "s" if r.get("carried") else "o"
            ax.plot(r["dem_work_mean"], 100 * r[f"qp_rms_to_{lim:g}"], mark, color="k" if r["variant"] == "default"
                    else ("0.6" if r.get("carried") else "tab:blue"))
            ax.annotate(r["variant"], (r["dem_work_mean"], 100 * r[f"qp_rms_to_{lim:g}"]), fontsize=7,
                        xytext=(4, 3), textcoords="offset points")
        ax.set_xlabel("DEM work per load step (evaluations of every RVE)")
        ax.set_ylabel(f"q/p RMS error to {100 * lim:g} % strain (%)")
        ax.set_title(("before the band" if lim < 0.03 else "past the peak (one realisation)"), fontsize=9)
        ax.grid(alpha=0.3)
    fig.suptitle("Biaxial 4 x 8, 128 RVEs of 400 discs, against a tightly converged run "
                 "(squares: earlier code, not kept)", fontsize=9)
    write_figure(fig, "acceptance.png", dpi=110)


if __name__ == "__main__":
    main()

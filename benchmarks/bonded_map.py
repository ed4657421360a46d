"""Where the method fails with bonds (issue 44): a stability map of the single element and the 2 x 4 biaxial
specimen over bond strength, load step and RVE size.

Each cell: ``demos/single_element.py`` (one Q1 element, its defaults: DEM rate 1e-5, rtol 1e-3, for bonded RVEs
1e-2: the ``rtol`` column; the committed single-element cells ran before that bonded default, at 1e-3) or
``demos/biaxial.py --mesh 2 4`` (smooth platens, its defaults: DEM rate 3e-5, rtol 1e-2), both with continued
evaluations, biaxial compression under 100 kPa to 4 % axial strain, with cohesive-rolling contacts bonded at the
strength S (normal and shear cohesion, Pa; S = 0: the default linear law, unbonded), load steps of H and RVEs of N
discs; against the pure-DEM biaxial test of the same RVE (run by the demo when it finishes).  Recorded
(bonded_runs.summary): exit status and, where the run stopped, its error line; steps cut; RVE evaluations and DEM
work per load step; the q/p RMS deviation from pure DEM to the pure-DEM peak + 1 % (issue 44's measure; its floor
for the single element, N = 400, S = 2e7: 3 %; the specimen's band takes it from the RVE's test past the peak).
Two cells run at once, one worker each.  Results are written after every cell, so an interrupted map keeps
its cells (``--resume`` skips those already in the CSV).

Writes benchmarks/results/bonded_map.csv and bonded_map.png (with the single element's bonded cells run at rtol
1e-3, bonded_map_rtol1e-3.csv, before the bonded default).
Usage: scripts/py benchmarks/bonded_map.py [--strengths 0 5e6 2e7 5e7] [--steps 1e-3 5e-4 2.5e-4]
       [--particles 100 400] [--demos single_element biaxial] [--resume] [--plot-only]
"""
import argparse
import os
import tempfile
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

import bonded_runs
from runner import RESULTS, read_rows, write_rows

STRAIN = 0.04
DEMOS = {"single_element": ("single_element.py", []), "biaxial": ("biaxial.py", ["--mesh", "2", "4"])}
# the single element's bonded cells run at rtol 1e-3, before the bonded default (drawn below the others)
EARLIER, EARLIER_CSV = "single_element_at_rtol_1e-3", "bonded_map_rtol1e-3.csv"


def cell(demo, strength, step, particles, work):
    """One cell of the map: a dict of its figures (bonded_runs.summary)."""
    script, opts = DEMOS[demo]
    out = os.path.join(work, f"{demo}_s{strength:g}_h{step:g}_n{particles}")
    row = dict(demo=demo, strength=strength, load_step=step, particles=particles)
    row.update(bonded_runs.run(script, out, [*opts, "--particles", str(particles), "--steps",
                                             str(int(round(STRAIN / step))), "--strain-per-step", str(step),
                                             "--workers", "1", *bonded_runs.material_options(strength, work)]))
    return row


def plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from yade_rve.file_io import save_figure
    demos = [d for d in [*DEMOS, EARLIER] if any(r["demo"] == d for r in rows)]
    sizes = sorted({int(r["particles"]) for r in rows})
    strengths = sorted({float(r["strength"]) for r in rows})
    steps = sorted({float(r["load_step"]) for r in rows}, reverse=True)
    fig, axes = plt.subplots(len(demos), len(sizes), figsize=(5.5 * len(sizes), 3.8 * len(demos)), squeeze=False)
    for row_axes, demo in zip(axes, demos):
        for ax, n in zip(row_axes, sizes):
            for i, s in enumerate(strengths):
                for j, h in enumerate(steps):
                    r = next((r for r in rows if r["demo"] == demo and int(r["particles"]) == n
                              and float(r["strength"]) == s and float(r["load_step"]) == h), None)
                    if r is None:
                        continue
                    ok = int(r["exit"]) == 0
                    dev = r.get("qp_rms_to_peak_plus_1")
                    text = (f"{100 * float(dev):.1f} %" if ok and dev not in (None, "") else
                            f"exit {int(r['exit'])}\nat {100 * float(r.get('last_strain') or 0):.1f} %")
                    text += f"\n{float(r.get('dem_work_per_step') or 0):.1f} DEM"
                    colour = "#b6e3b6" if ok and dev not in (None, "") and float(dev) <= 0.03 else (
                        "#f3e3a0" if ok else "#f0b0b0")
                    ax.add_patch(plt.Rectangle((j, i), 1, 1, color=colour))
                    ax.text(j + 0.5, i + 0.5, text, ha="center", va="center", fontsize=8)
            ax.set_xlim(0, len(steps))
            ax.set_ylim(0, len(strengths))
            ax.set_xticks(np.arange(len(steps)) + 0.5, [f"{h:g}" for h in steps])
            ax.set_yticks(np.arange(len(strengths)) + 0.5, [f"{s:g}" for s in strengths])
            ax.set_xlabel("load step (axial strain)")
            ax.set_ylabel("bond strength (Pa)")
            ax.set_title(f"{demo.replace('_', ' ')}, {n}-disc RVEs: q/p RMS to the peak + 1 %", fontsize=9)
    fig.suptitle("bonded RVEs: green within 3 %, yellow finished beyond, red stopped")
    save_figure(fig, path)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--strengths", type=float, nargs="+", default=[0, 5e6, 2e7, 5e7])
    ap.add_argument("--steps", type=float, nargs="+", default=[1e-3, 5e-4, 2.5e-4])
    ap.add_argument("--particles", type=int, nargs="+", default=[100, 400])
    ap.add_argument("--demos", nargs="+", default=list(DEMOS), choices=list(DEMOS))
    ap.add_argument("--resume", action="store_true", help="keep the cells already in bonded_map.csv")
    ap.add_argument("--plot-only", action="store_true")
    args = ap.parse_args()
    csv = os.path.join(RESULTS, "bonded_map.csv")
    rows = read_rows("bonded_map.csv") if (args.resume or args.plot_only) and os.path.exists(csv) else []
    for r in rows:  # (the map's first rows were the single element's alone)
        r["demo"] = r.get("demo") or "single_element"
    if not args.plot_only:
        done = {(r["demo"], float(r["strength"]), float(r["load_step"]), int(r["particles"])) for r in rows}
        todo = [(d, s, h, n) for d in args.demos for n in args.particles for s in args.strengths for h in args.steps
                if (d, s, h, n) not in done]
        lock = threading.Lock()
        with tempfile.TemporaryDirectory() as work, ThreadPoolExecutor(2) as pool:
            def one(key):
                row = cell(*key, work)
                with lock:
                    rows.append(row)
                    write_rows("bonded_map.csv", rows)
                    print(bonded_runs.line(row), flush=True)
            list(pool.map(one, todo))
    earlier = [dict(r, demo=EARLIER) for r in read_rows(EARLIER_CSV)] if os.path.exists(
        os.path.join(RESULTS, EARLIER_CSV)) else []
    plot(rows + earlier, os.path.join(RESULTS, "bonded_map.png"))


if __name__ == "__main__":
    main()

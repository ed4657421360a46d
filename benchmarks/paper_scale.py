"""The paper-scale biaxial run as a user runs it, against the committed earlier run (issue 20, floors 2 and 3).

Runs ``demos/biaxial.py --paper`` (8 x 16 Q1, 512 RVEs of 400 discs, 100 steps of 0.1 %) with its default
outputs (pure-DEM reference, micro output, pictures, checkpoints by wall time) for each variant named on
the command line: ``default`` (no extra option: continued evaluations, ``--continuation on``) and
``restarts`` (``--continuation off``: every iteration restarts the RVEs from their converged states, the
default before this change); ``default 2 ranks`` (under ``mpirun -n 2``), ``branch 0.1``
(``--branch-distance 0.1``, a candidate: continued evaluations restart sooner) and ``extrapolation 0.5``
(``--extrapolation 0.5``, a candidate: the predictor adds half the change between the last two steps),
``rtol 5e-3`` (``--rtol 5e-3``, a candidate: half the paper's residual tolerance) and ``carry relaxation 2``
(``--carry-relaxation 2``, a candidate: a steady step's first correction relaxed by the step before's first
Aitken factor).  Each run's
whole-command wall time, DEM work (mean and largest per step, timing.json) and its q/p against the earlier
run kept in benchmarks/results/paper_scale.csv (measured at commit 9d881ea), RMS relative to that run's q/p
up to 2 % axial strain and to the end, and how fast the machine ran it (microseconds per DEM step, the shares
of its CPU time: user, kernel, idle, taken by the host; and the machine's pace measured apart just before and
after the run, ``machine_pace.py``: microseconds per DEM step of one RVE alone) go to paper_scale_runs.csv;
the curves of all of them and each run's last accumulated deviatoric strain (the band, cell values in
paper_scale_<variant>_band.csv) to paper_scale_runs.png.  The runs' response.csv are kept as paper_scale_<variant>.csv.

Usage: scripts/py benchmarks/paper_scale.py default restarts      (about 10 to 20 minutes each)
"""
import os
import shutil
import sys
import tempfile

import numpy as np

from machine_pace import machine_pace
from runner import PY, RESULTS, ROOT, qp_error, read_rows, timed_command, write_figure, write_rows

VARIANTS = {"default": [], "restarts": ["--continuation", "off"], "default 2 ranks": [],
            "branch 0.1": ["--branch-distance", "0.1"],  # a candidate (benchmarks/README.md)
            "extrapolation 0.5": ["--extrapolation", "0.5"],  # a candidate: half the predictor's extrapolation
            "rtol 5e-3": ["--rtol", "5e-3"],  # a candidate: half the paper's residual tolerance
            "carry relaxation 2": ["--carry-relaxation", "2"]}  # a candidate: the first correction relaxed
RANKS = {"default 2 ranks": 2}  # run under mpirun -n 2 (one worker per rank): the same method, another realisation
# rows of runs.csv from code no longer in the project (kept with their commit; not re-run)
CARRIED = {"continuation": "paused continuation, removed (5509869: the trial deformed on by the correction)",
           # the default's runs before the latest (their curves and bands kept as paper_scale_default_previous*.csv
           # and paper_scale_default_rerun*.csv): the latest, on a new machine with a freshly prepared RVE, repeats
           # the f127a92 run to the last digit; the re-run in between, whose RVE came from that session's cache,
           # parts from both at the peak step
           "default, previous run": "the same command measured at f127a92 (2026-12-16), on the machine then 1.61 "
                                    "times faster: the latest run's result to the last digit",
           "default, re-run": "the same command measured at a5cac1f (2026-12-17) with that session's cached RVE: "
                              "another realisation from the peak step on (397 evaluations)"}


def result_stem(variant):
    """The variant's name in file names: paper_scale_<stem>.csv, paper_scale_<stem>_band.csv."""
    return variant.replace(" ", "_")


def machine(timing):
    """How fast the machine ran the run (timing.json): the workers' seconds inside O.step() per DEM step of
    one RVE (us), and the shares of the machine's CPU time spent in user code, the kernel, idle and taken by
    the host (coupling.cpu_time; absent from runs made before it was recorded)."""
    from coupling.cpu_time import SHARES
    out = dict(us_per_dem_step=1e6 * timing["farm_stepping_seconds"] / timing["dem_steps"])
    out.update({f"cpu_{k}_share": timing[f"cpu_{k}_share"] for k in SHARES if f"cpu_{k}_share" in timing})
    return out


def columns(rows):
    return {k: np.array([r[k] for r in rows], dtype=float) for k in ("axial_strain", "volumetric_strain", "p", "q")}


def main():
    import json
    import meshio
    names = sys.argv[1:] or list(VARIANTS)
    for n in names:
        if n not in VARIANTS:
            raise SystemExit(f"unknown variant {n!r}; choose from {', '.join(VARIANTS)}")
    ref = columns(read_rows("paper_scale.csv"))
    old = {r["variant"]: r for r in read_rows("paper_scale_runs.csv")} if os.path.exists(
        os.path.join(RESULTS, "paper_scale_runs.csv")) else {}
    for n, what in CARRIED.items():
        if n in old:
            old[n]["variant"] = n
            old[n]["carried"] = what
    old = {n: dict(r, carried=r.get("carried", "")) for n, r in old.items() if n in VARIANTS or n in CARRIED}
    with tempfile.TemporaryDirectory() as work:
        for n in names:
            stem = result_stem(n)
            out = os.path.join(work, stem)
            cmd = [PY, os.path.join(ROOT, "demos", "biaxial.py"), "--paper", "--out", out, *VARIANTS[n]]
            if n in RANKS:
                cmd = [shutil.which("mpirun"), "-n", str(RANKS[n]), "--oversubscribe", *cmd]
            pace_before = machine_pace()["median"]
            print("running", " ".join([os.path.basename(cmd[0]), *cmd[1:]]), f"(the machine's pace: "
                  f"{pace_before:.0f} us per DEM step of one RVE alone)", flush=True)
            _, wall = timed_command(cmd, n)
            pace_after = machine_pace()["median"]
            shutil.copyfile(os.path.join(out, "response.csv"), os.path.join(RESULTS, f"paper_scale_{stem}.csv"))
            timing = json.load(open(os.path.join(out, "timing.json")))
            resp = columns(read_rows(f"paper_scale_{stem}.csv"))
            mpi = ["mpirun -n", str(RANKS[n])] if n in RANKS else []
            old[n] = dict(variant=n, options=" ".join(mpi + VARIANTS[n]), carried="", command_seconds=wall,
                          run_seconds=timing["wall_seconds"], checkpoint_seconds=timing["checkpoint_seconds"],
                          evaluations=timing["iterations"], dem_work_mean=timing["dem_work_mean"],
                          dem_work_max=timing["dem_work_max"], qp_rms_to_2pc=qp_error(resp, ref, 0.02),
                          qp_rms_to_end=qp_error(resp, ref, 1.0), **machine(timing),
                          pace_us_before=pace_before, pace_us_after=pace_after)
            print(old[n], flush=True)
            with meshio.xdmf.TimeSeriesReader(os.path.join(out, "fields.xdmf")) as reader:
                points, cells = reader.read_points_cells()
                _, _, cd = reader.read_data(reader.num_steps - 1)
            centres = points[cells[0].data][:, :, :2].mean(axis=1)
            write_rows(f"paper_scale_{stem}_band.csv", [dict(x=x, y=y, deviatoric_strain=float(e)) for (x, y), e in
                                                     zip(centres, np.ravel(cd["deviatoric_strain"][0]))])
    write_rows("paper_scale_runs.csv", list(old.values()))
    chart(ref)


def chart(ref):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names = [n for n in VARIANTS if os.path.exists(os.path.join(RESULTS, f"paper_scale_{result_stem(n)}_band.csv"))]
    fig = plt.figure(figsize=(5.5 + 2.2 * len(names), 4.2))
    ax1, ax2 = fig.add_subplot(1, 2 + len(names), 1), fig.add_subplot(1, 2 + len(names), 2)
    curves = {"earlier run (9d881ea)": ref}
    for n in VARIANTS:
        path = os.path.join(RESULTS, f"paper_scale_{result_stem(n)}.csv")
        if os.path.exists(path):
            curves[n] = columns(read_rows(f"paper_scale_{result_stem(n)}.csv"))
    for label, c in curves.items():
        ax1.plot(-100 * c["axial_strain"], c["q"] / c["p"], label=label)
        ax2.plot(-100 * c["axial_strain"], 100 * c["volumetric_strain"], label=label)
    ax1.set_xlabel("axial strain (%)")
    ax1.set_ylabel("q/p")
    ax2.set_xlabel("axial strain (%)")
    ax2.set_ylabel("volumetric strain (%, dilation +)")
    ax1.legend(fontsize=7)
    for i, n in enumerate(names):
        ax = fig.add_subplot(1, 2 + len(names), 3 + i)
        band = read_rows(f"paper_scale_{result_stem(n)}_band.csv")
        c = np.array([[r["x"], r["y"]] for r in band])
        s = np.array([r["deviatoric_strain"] for r in band])
        ax.scatter(1e3 * c[:, 0], 1e3 * c[:, 1], c=s, s=22, marker="s", cmap="viridis")
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"{n}: deviatoric strain\nat the last step", fontsize=8)
    fig.suptitle("paper-scale biaxial (512 RVEs of 400 discs)", fontsize=9)
    write_figure(fig, "paper_scale_runs.png")


if __name__ == "__main__":
    main()
